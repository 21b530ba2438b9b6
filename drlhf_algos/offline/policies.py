"""Learned policies with SB3's ``predict(obs, state, episode_start, deterministic) -> (action, state)``.

Policies take flat Box observations of ``obs_dim`` numbers, flattened as ``from_minari`` flattens the dataset's
(``drlhf_algos.dataset_env`` builds the env that gives them; other observations raise a ``ValueError`` that says
which flattening to use), one observation or a batch of them (one per env of a vector env), and save to / load
from one ``.pt`` file of plain tensors and numbers (``torch.load(weights_only=True)``).

``StaticCVaRPolicy`` is stateful: it carries the threshold q of every env and needs each step's reward for
``q <- (q - r) / gamma``. Two ways to give it: call ``observe_reward(r)`` after each ``env.step`` (``evaluate``
does; with SB3 pass ``callback=policy.sb3_callback`` to ``evaluate_policy``), or build it with
``reward_fn(obs, actions) -> rewards`` (e.g. a learned reward model's mean), which it then applies itself and
``observe_reward`` is ignored. Use ``reward_fn`` whenever the critic was trained on learned rewards: q must move
by rewards on the scale Z was learned on, not by the env's true rewards. It raises if no reward arrived between
two steps.
"""

from __future__ import annotations

import os
from collections.abc import Callable

import numpy as np
import torch

from drlhf_algos._atomic import atomic_path
from drlhf_algos.dataset_env import observation_mismatch

from .networks import network_from_record, network_record
from .static_cvar import ThresholdScaler, best_initial_threshold, discrete_static_cvar_actions

FORMAT = "drlhf_algos.offline.policy/1"


def _batch(obs, device: torch.device, obs_dim: int) -> tuple[torch.Tensor, bool]:
    if (reason := observation_mismatch(obs, obs_dim)) is not None:
        raise ValueError(reason)
    array = np.asarray(obs, dtype=np.float32)
    single = array.ndim == 1
    return torch.from_numpy(np.atleast_2d(array)).to(device), single


def midpoint_fractions(n: int, alpha: float = 1.0) -> torch.Tensor:
    """Deterministic fractions ``alpha * (i + 0.5) / n`` used when acting, (n,)."""
    return alpha * (torch.arange(n, dtype=torch.float32) + 0.5) / n


class _Policy:
    _networks: tuple[str, ...] = ()

    def __init__(self, **kwargs):
        self._kwargs = kwargs

    @property
    def device(self) -> torch.device:
        return next(getattr(self, self._networks[0]).parameters()).device

    @property
    def obs_dim(self) -> int:
        """Flat observation size the policy was trained on."""
        raise NotImplementedError

    def reset(self) -> None:
        """Called at each episode start by collectors; stateless policies ignore it."""

    def save(self, path: str | os.PathLike) -> None:
        """Write atomically (a crash leaves the old file or the new one)."""
        record = {
            "format": FORMAT,
            "class": type(self).__name__,
            "kwargs": self._kwargs,
            "networks": {
                name: network_record(getattr(self, name)) for name in self._networks if getattr(self, name) is not None
            },
        }
        with atomic_path(path) as tmp:
            torch.save(record, tmp)


class ActorPolicy(_Policy):
    """A tanh-Gaussian actor: its mean action when deterministic, else a sample."""

    _networks = ("actor",)

    def __init__(self, actor):
        super().__init__()
        self.actor = actor.eval()

    @property
    def obs_dim(self) -> int:
        return int(self.actor.spec["obs_dim"])

    @torch.no_grad()
    def predict(self, observation, state=None, episode_start=None, deterministic=True):
        obs, single = _batch(observation, self.device, self.obs_dim)
        actions = self.actor.deterministic(obs) if deterministic else self.actor(obs)[0]
        actions = actions.cpu().numpy()
        return (actions[0] if single else actions), state


class DiscreteGreedyPolicy(_Policy):
    """Greedy in ``min_E Q`` (``objective='q'``) or in the mean / CVaR_alpha of quantile critics."""

    _networks = ("critic",)

    def __init__(self, critic, objective: str = "q", cvar_alpha: float = 1.0, n_quantiles: int = 32):
        if objective not in ("q", "expectation", "cvar"):
            raise ValueError(f"objective must be q, expectation or cvar, got {objective!r}")
        super().__init__(objective=objective, cvar_alpha=cvar_alpha, n_quantiles=n_quantiles)
        self.critic = critic.eval()
        alpha = cvar_alpha if objective == "cvar" else 1.0
        self._fractions = midpoint_fractions(n_quantiles, alpha).to(self.device)

    @property
    def obs_dim(self) -> int:
        return int(self.critic.spec["in_dim"])

    @torch.no_grad()
    def predict(self, observation, state=None, episode_start=None, deterministic=True):
        obs, single = _batch(observation, self.device, self.obs_dim)
        if self._kwargs["objective"] == "q":
            scores = self.critic(obs).amin(0)  # (B, A)
        else:
            scores = self.critic(obs, self._fractions.expand(obs.shape[0], -1)).amin(0).mean(1)  # (B, N, A) -> (B, A)
        actions = scores.argmax(-1).cpu().numpy()
        return (int(actions[0]) if single else actions), state


class StaticCVaRPolicy(_Policy):
    """Acts on ``(x, q)`` by ``argmax_a W(x, q, a)``; q0 maximises the Rockafellar-Uryasev objective at x0.

    ``critic`` is a quantile critic on ``[x, scaled q]`` (discrete: all actions) or ``[x, scaled q, a]``
    (continuous, with ``actor`` on ``[x, scaled q]``). The state returned by ``predict`` is q, (n_envs,).
    """

    _networks = ("critic", "actor")

    def __init__(
        self,
        critic,
        threshold_range: tuple[float, float],
        gamma: float,
        cvar_alpha: float,
        actor=None,
        n_quantiles: int = 32,
        n_threshold_candidates: int = 64,
        reward_fn: Callable[[np.ndarray, np.ndarray], np.ndarray] | None = None,
    ):
        super().__init__(
            threshold_range=list(threshold_range),
            gamma=gamma,
            cvar_alpha=cvar_alpha,
            n_quantiles=n_quantiles,
            n_threshold_candidates=n_threshold_candidates,
        )
        self.critic, self.actor = critic.eval(), actor.eval() if actor is not None else None
        self.scaler, self.reward_fn = ThresholdScaler(*threshold_range).to(self.device), reward_fn
        self._fractions = midpoint_fractions(n_quantiles).to(self.device)
        self.reset()

    @property
    def obs_dim(self) -> int:
        """Flat observation size; the networks also take the scaled threshold (and the critic the action)."""
        return int(self.critic.spec["in_dim"] if self.actor is None else self.actor.spec["obs_dim"]) - 1

    def reset(self) -> None:
        """Forget the thresholds (and the episode context of ``reward_fn``, if it has a ``reset``)."""
        if hasattr(self.reward_fn, "reset"):
            self.reward_fn.reset()
        self.threshold: np.ndarray | None = None  # (n_envs,) current q
        self._awaiting = None  # (n_envs,) bool: acted, reward not yet seen
        self._last: tuple[np.ndarray, np.ndarray] | None = None

    def observe_reward(self, reward, env_index: int | None = None) -> None:
        """Apply ``q <- (q - r) / gamma`` for the reward of the last step (all envs, or one).

        Ignored when the policy has a ``reward_fn``: q then follows the rewards the critic was trained on.
        """
        if self.reward_fn is not None:
            return
        self._update_threshold(reward, env_index)

    def _update_threshold(self, reward, env_index) -> None:
        if self.threshold is None:
            raise RuntimeError("observe_reward called before the first predict")
        where = slice(None) if env_index is None else env_index
        self.threshold[where] = (self.threshold[where] - np.asarray(reward, dtype=np.float64)) / self._kwargs["gamma"]
        self._awaiting[where] = False

    def sb3_callback(self, locals_: dict, globals_: dict) -> None:
        """``callback`` for SB3's ``evaluate_policy``: forwards each env's reward to ``observe_reward``."""
        self.observe_reward(locals_["reward"], env_index=locals_["i"])

    def _quantiles(self, obs: torch.Tensor, q: torch.Tensor, actions: torch.Tensor | None = None) -> torch.Tensor:
        ctx = self.scaler.augment(obs, q)
        rows = ctx if self.actor is None else torch.cat([ctx, actions], dim=-1)
        return self.critic(rows, self._fractions.expand(obs.shape[0], -1)).amin(0)  # (B, N[, A])

    def _act(self, obs: torch.Tensor, q: torch.Tensor, deterministic: bool = True) -> torch.Tensor:
        if self.actor is None:
            return discrete_static_cvar_actions(self._quantiles(obs, q), q)
        ctx = self.scaler.augment(obs, q)
        return self.actor.deterministic(ctx) if deterministic else self.actor(ctx)[0]

    def initial_threshold(self, obs: torch.Tensor) -> torch.Tensor:
        """q0 (B,) for start observations (B, obs_dim)."""
        grid = self.scaler.grid(self._kwargs["n_threshold_candidates"])

        def values_at(grid: torch.Tensor) -> torch.Tensor:
            rows, qs = obs.repeat_interleave(len(grid), 0), grid.repeat(obs.shape[0])
            actions = None if self.actor is None else self._act(rows, qs)
            z = self._quantiles(rows, qs, actions)
            return z.view(obs.shape[0], len(grid), *z.shape[1:])

        return best_initial_threshold(values_at, grid, self._kwargs["cvar_alpha"])

    @torch.no_grad()
    def predict(self, observation, state=None, episode_start=None, deterministic=True):
        obs, single = _batch(observation, self.device, self.obs_dim)
        n = obs.shape[0]
        if self.threshold is None or len(self.threshold) != n:
            self.threshold, self._awaiting = np.zeros(n), np.zeros(n, dtype=bool)
            starts = np.ones(n, dtype=bool)
        else:
            starts = np.zeros(n, dtype=bool) if episode_start is None else np.asarray(episode_start, bool).reshape(n)
        self._apply_reward_fn(~starts)
        if np.any(self._awaiting & ~starts):
            raise RuntimeError(
                "StaticCVaRPolicy needs each step's reward: call observe_reward(r) after env.step, pass "
                "callback=policy.sb3_callback to SB3's evaluate_policy, or build it with reward_fn"
            )
        if starts.any():
            rows = torch.from_numpy(starts).to(self.device)
            self.threshold[starts] = self.initial_threshold(obs[rows]).double().cpu().numpy()
        threshold = torch.from_numpy(self.threshold).float().to(self.device)
        actions = self._act(obs, threshold, deterministic).cpu().numpy()
        self._awaiting[:] = True
        self._last = (obs.cpu().numpy(), actions)
        out = (int(actions[0]) if single else actions) if self.actor is None else (actions[0] if single else actions)
        return out, self.threshold.copy()

    def _apply_reward_fn(self, continuing: np.ndarray) -> None:
        if self.reward_fn is None or self._last is None:
            return
        pending = continuing & self._awaiting
        if pending.any():
            obs, actions = self._last
            self._update_threshold(np.asarray(self.reward_fn(obs, actions))[pending], np.flatnonzero(pending))


def load_policy(path: str | os.PathLike, device: str = "cpu", reward_fn=None):
    """Rebuild a policy saved with ``save`` (``torch.load(weights_only=True)``) on ``device``.

    ``reward_fn`` (static-CVaR policies only) is not saved with the policy: pass it again to move the threshold by
    the learned rewards the critic was trained on."""
    record = torch.load(path, weights_only=True, map_location=device)
    if not isinstance(record, dict) or record.get("format") != FORMAT:
        raise ValueError(f"{path} is not a saved drlhf_algos policy ({FORMAT})")
    classes = {cls.__name__: cls for cls in (ActorPolicy, DiscreteGreedyPolicy, StaticCVaRPolicy)}
    networks = {name: network_from_record(net).to(device) for name, net in record["networks"].items()}
    kwargs = dict(record["kwargs"])
    if "threshold_range" in kwargs:
        kwargs["threshold_range"] = tuple(kwargs["threshold_range"])
    if reward_fn is not None:
        if record["class"] != StaticCVaRPolicy.__name__:
            raise ValueError(f"reward_fn: only static-CVaR policies take one, {path} holds a {record['class']}")
        kwargs["reward_fn"] = reward_fn
    return classes[record["class"]](**networks, **kwargs)
