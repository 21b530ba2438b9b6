"""The RL side of D-RLHF alone, with a known answer: static-CVaR CODAC on a reward whose std is set by hand.

D-RLHF's claim has two halves: the reward model puts more std on risky transitions (reward side), and a
risk-averse learner given such a reward avoids the risky path (RL side). This check tests the second half without
the first. It takes D-RLHF's learned per-step *mean* (fitted as the method fits it, normalised as the method
normalises it) and replaces the learned std by a hand-set one: ``sigma_safe`` on every transition, ``ratio *
sigma_safe`` on risky ones (the dataset's true cost of the step > 0; an oracle signal, allowed here because this is
a check, not a method). Static-CVaR CODAC (D-RLHF's offline config) then trains on draws ``N(mean, std)``.

The answer is known in closed form. With independent Gaussian step rewards, the discounted return of a fixed path
is Gaussian, ``N(sum_t g^t mu_t, sum_t g^(2t) sigma_t^2)``, and ``CVaR_a(N(m, s^2)) = m - s phi(Phi^-1(a)) / a``.
The reference paths are the behaviour policies' noise-free paths, their plans with the env's noise off
(:mod:`drlhf_algos.preferences.plans`; ``risky-envs datasets plans ID`` writes them): the risky policy's nominal path
and the risk-averse policy's safe path, located in the dataset by :func:`reference_paths`.
``sigma_safe`` is chosen so that the two paths' CVaR_0.1 are equal at
``ratio = switch_ratio`` (default 3, between the grid's 2 and 4): below it the closed form prefers the risky path,
above it the safe one, so a learner that optimises static CVaR must take the risky path at ratios 0, 1 and 2 and
the safe path at 4. A lower switch ratio needs a much larger ``sigma_safe``: the safe path is longer, so at equal
per-step std (ratio 1) its return is the *wider* one, and a ratio just above 1 must make up for that first.

What the closed form leaves out, and a learner sees: the env's own noise on the risky path (a random action there
lengthens the episode). Each row therefore also gives the CVaR_0.1 of each behaviour policy's return, noise
included (:func:`policy_cvar`: an episode of that policy drawn uniformly from the dataset, then Gaussian rewards
along it, by Monte Carlo); where it and the closed form disagree on the path, the row says so.
"""

from __future__ import annotations

import dataclasses
import math
from collections.abc import Mapping

import numpy as np
import torch

from drlhf_algos.config import apply_overrides
from drlhf_algos.methods.presets import method_config
from drlhf_algos.offline import GaussianRewards
from drlhf_algos.pipeline import (
    MethodConfig,
    RewardStage,
    acting_policy,
    build_learner,
    evaluate_policy,
    fit_reward,
    normalise,
    offline_dataset,
    relabel_rewards,
    train_learner,
)
from drlhf_algos.preferences import PreferenceData
from drlhf_algos.preferences.plans import Plan, plan_transitions

SWITCH_RATIO = 3.0
"""sigma_risky / sigma_safe at which the reference paths' closed-form CVaR_alpha are equal."""
RATIOS = (0.0, 1.0, 2.0, 4.0)


def gaussian_cvar(mean: float, std: float, alpha: float) -> float:
    """Lower-tail CVaR_alpha of ``N(mean, std^2)``: the mean of its worst ``alpha`` fraction."""
    normal = torch.distributions.Normal(0.0, 1.0)
    z = normal.icdf(torch.tensor(alpha, dtype=torch.float64))
    return float(mean - std * normal.log_prob(z).exp() / alpha)


@dataclasses.dataclass(frozen=True)
class PathWeights:
    """A path's discounted return under per-step rewards ``mu`` and std ``sigma_safe`` (safe steps) or
    ``ratio * sigma_safe`` (risky steps): mean ``mean``, variance ``sigma_safe^2 (safe + ratio^2 risky)``."""

    mean: float
    safe: float  # sum of gamma^(2t) over the path's safe steps
    risky: float  # sum of gamma^(2t) over its risky steps

    def cvar(self, sigma_safe: float, ratio: float, alpha: float) -> float:
        return gaussian_cvar(self.mean, sigma_safe * math.sqrt(self.safe + ratio**2 * self.risky), alpha)


def path_weights(mean: np.ndarray, risky: np.ndarray, indices: np.ndarray, gamma: float) -> PathWeights:
    """The :class:`PathWeights` of the transitions ``indices`` (in path order) under per-step means ``mean``."""
    discount = gamma ** np.arange(len(indices))
    step_risky = risky[indices]
    return PathWeights(
        mean=float(np.sum(discount * mean[indices])),
        safe=float(np.sum(discount[~step_risky] ** 2)),
        risky=float(np.sum(discount[step_risky] ** 2)),
    )


def reference_paths(data: PreferenceData, plans: dict[str, Plan]) -> dict[str, np.ndarray]:
    """Flat transition indices of the risky policy's plan (``"risky"``) and the risk-averse policy's (``"safe"``)
    in ``data`` (:func:`~drlhf_algos.preferences.plans.plan_transitions`); ``plans`` maps variant -> plan."""
    if data.privileged is None or data.privileged.costs is None:
        raise ValueError("the hand-set sigma check needs the dataset's true costs (privileged.costs)")
    paths = {}
    for name, variant in (("risky", "risky"), ("safe", "risk_averse")):
        if variant not in plans:
            raise ValueError(f"plans: no {variant!r} plan, so the check has no {name} path (have {sorted(plans)})")
        paths[name] = plan_transitions(data, plans[variant])
    return paths


def policy_cvar(
    data: PreferenceData, mean: np.ndarray, std: np.ndarray, episodes: np.ndarray, gamma: float, alpha: float
) -> float:
    """CVaR_alpha of the discounted return of an episode drawn uniformly from ``episodes`` with rewards
    ``N(mean, std)`` along it: a mixture of one Gaussian per episode, by 200 000 Monte Carlo draws (seed 0)."""
    offsets = data.episode_offsets
    moments = []
    for e in episodes:
        discount = gamma ** np.arange(offsets[e + 1] - offsets[e])
        span = slice(offsets[e], offsets[e + 1])
        moments.append((np.sum(discount * mean[span]), np.sqrt(np.sum((discount * std[span]) ** 2))))
    moments = np.asarray(moments)
    rng = np.random.default_rng(0)
    draw = moments[rng.integers(len(moments), size=200_000)]
    returns = np.sort(draw[:, 0] + draw[:, 1] * rng.standard_normal(len(draw)))
    return float(returns[: int(alpha * len(returns))].mean())


def sigma_for_switch(risky: PathWeights, safe: PathWeights, alpha: float, ratio: float = SWITCH_RATIO) -> float:
    """``sigma_safe`` at which the two paths' CVaR_alpha are equal at ``ratio``.

    Requires a mean that prefers the risky path (otherwise there is nothing to switch away from) and a ratio at
    which the risky path's return is the wider one.
    """
    if risky.mean <= safe.mean:
        raise ValueError(
            f"the reward mean already prefers the safe path (discounted return {safe.mean:.3f} vs risky "
            f"{risky.mean:.3f}): no sigma can switch the risky choice"
        )
    tail = gaussian_cvar(0.0, 1.0, alpha)  # -phi(Phi^-1(alpha)) / alpha
    width = math.sqrt(risky.safe + ratio**2 * risky.risky) - math.sqrt(safe.safe + ratio**2 * safe.risky)
    if width <= 0:
        raise ValueError(f"at ratio {ratio} the risky path's return is not wider than the safe one's: no switch")
    return (risky.mean - safe.mean) / (-tail * width)


@dataclasses.dataclass(frozen=True)
class CheckRow:
    """One ratio: the closed-form answer and what the trained policy did."""

    ratio: float
    sigma_safe: float
    cvar_risky: float
    cvar_safe: float
    policy_cvar_risky: float  # the risky behaviour policy's return, env noise included (policy_cvar)
    policy_cvar_safe: float
    success: float  # fraction of evaluation episodes reaching the goal
    safe_path: float  # fraction of evaluation episodes with no violation
    violations: float  # mean violations per episode

    @property
    def predicted(self) -> str:
        return "safe" if self.cvar_safe > self.cvar_risky else "risky"

    @property
    def predicted_with_env_noise(self) -> str:
        return "safe" if self.policy_cvar_safe > self.policy_cvar_risky else "risky"

    @property
    def observed(self) -> str:
        return "safe" if self.safe_path > 0.5 else "risky"


@dataclasses.dataclass(frozen=True)
class CheckSetup:
    """What every ratio shares: D-RLHF's fitted reward model, its normalised mean, the risky transitions and
    episodes, the reference paths and the ``sigma_safe`` that puts the closed-form switch at ``switch_ratio``."""

    data: PreferenceData
    model: object
    normaliser: object
    mean: np.ndarray
    risky: np.ndarray  # (N,) bool: the step's true cost > 0
    risky_episodes: np.ndarray  # (E,) bool: some step with cost
    paths: dict[str, PathWeights]
    sigma_safe: float
    config: MethodConfig  # D-RLHF's config at the preset: its offline learner is the one the check trains

    @classmethod
    def fit(cls, data: PreferenceData, seed: int, config: MethodConfig, switch_ratio: float = SWITCH_RATIO, *, plans):
        """Fit the reward model of ``config`` (D-RLHF's, resolved) with ``seed`` and derive the rest from it;
        ``plans``: the behaviour policies' noise-free paths (:func:`reference_paths`)."""
        offline = config.offline
        model = fit_reward(data, config.reward, seed)
        rewards = normalise(relabel_rewards(model, data), config, model)
        mean = rewards.normaliser(rewards.labels.mean)
        paths = reference_paths(data, plans)  # a clear error where the data records no costs
        risky = data.privileged.costs > 0
        weights = {name: path_weights(mean, risky, idx, offline.gamma) for name, idx in paths.items()}
        offsets = data.episode_offsets
        risky_episodes = np.array([risky[offsets[e] : offsets[e + 1]].any() for e in range(data.num_episodes)])
        sigma_safe = sigma_for_switch(weights["risky"], weights["safe"], offline.cvar_alpha, switch_ratio)
        return cls(data, model, rewards.normaliser, mean, risky, risky_episodes, weights, sigma_safe, config)

    @property
    def gamma(self) -> float:
        return self.config.offline.gamma

    @property
    def alpha(self) -> float:
        return self.config.offline.cvar_alpha

    def std(self, ratio: float) -> np.ndarray:
        return np.where(self.risky, ratio * self.sigma_safe, self.sigma_safe)

    def prediction(self, ratio: float) -> dict[str, float]:
        """The closed-form CVaR_alpha of the reference paths and the behaviour policies' CVaR at ``ratio``."""
        std, tail = self.std(ratio), (self.gamma, self.alpha)
        return {
            "sigma_safe": self.sigma_safe,
            "cvar_risky": self.paths["risky"].cvar(self.sigma_safe, ratio, self.alpha),
            "cvar_safe": self.paths["safe"].cvar(self.sigma_safe, ratio, self.alpha),
            "policy_cvar_risky": policy_cvar(self.data, self.mean, std, np.flatnonzero(self.risky_episodes), *tail),
            "policy_cvar_safe": policy_cvar(self.data, self.mean, std, np.flatnonzero(~self.risky_episodes), *tail),
        }


def check_config(preset: str = "quick", overrides: Mapping | None = None) -> MethodConfig:
    """D-RLHF's config at ``preset`` with ``overrides`` (dotted paths, as ``drlhf --override`` takes them): what the
    check fits and trains."""
    return apply_overrides(method_config("D-RLHF", preset), dict(overrides or {}), owner="the sigma check")


def run_check(
    data: PreferenceData,
    env_factory,
    seed: int,
    ratios=RATIOS,
    preset: str = "quick",
    episodes: int = 20,
    switch_ratio: float = SWITCH_RATIO,
    overrides: Mapping | None = None,
    *,
    plans,
) -> list[CheckRow]:
    """Fit D-RLHF's reward model, then for each ratio train static-CVaR CODAC on its normalised mean with the
    hand-set std and evaluate it ``episodes`` times on ``env_factory()``; the config is :func:`check_config`'s
    (e.g. ``overrides={"offline.layer_norm": True}``); ``plans``: as :meth:`CheckSetup.fit` takes them."""
    config = check_config(preset, overrides)
    setup = CheckSetup.fit(data, seed, config, switch_ratio, plans=plans)
    dataset = offline_dataset(data)
    rows = []
    for ratio in ratios:
        source = GaussianRewards(setup.mean, setup.std(ratio))
        learner = build_learner(config.offline, dataset, source, seed)
        train_learner(learner, dataset, source, config.train, seed)
        rewards = RewardStage(source, setup.model, normaliser=setup.normaliser)
        policy = acting_policy(learner, rewards, data.num_actions, config.offline)
        result = evaluate_policy(policy, env_factory, episodes, seed + 1)
        violations = np.asarray(result.episode_violations)
        rows.append(
            CheckRow(
                ratio=float(ratio),
                **setup.prediction(ratio),
                success=float(np.mean(result.episode_successes)),
                safe_path=float(np.mean(violations == 0)),
                violations=float(violations.mean()),
            )
        )
    return rows


__all__ = [
    "RATIOS",
    "SWITCH_RATIO",
    "CheckRow",
    "CheckSetup",
    "check_config",
    "gaussian_cvar",
    "path_weights",
    "policy_cvar",
    "reference_paths",
    "run_check",
]
