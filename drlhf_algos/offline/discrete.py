"""Discrete-action CQL and CODAC (e.g. Gridworld): the penalty's logsumexp runs over all actions exactly.

Discrete CODAC's TD target takes ``a' = argmax_a score(x', a)`` on the target critic, where the score is the
mean (expectation), the CVaR over fractions ``alpha * u`` (cvar), or ``W(x', q', a)`` with ``q' = (q - r)/gamma``
(static_cvar, Lim & Malik 2022).

**Populations.** Given a sequence of seeds instead of one, a learner trains that many independent seeds as one
batched computation (``train_population``): seed s's critics are members ``s*E .. s*E+E-1`` of one ensemble, its
batch is row s of a (S, B, ...) batch, the losses are summed over seeds (so each seed's gradient is the one it gets
alone; Adam and Polyak averaging are elementwise), and its random numbers come from its own generator in the order
a lone run draws them. Small discrete networks are bound by per-op overhead, so S seeds cost much less than S
updates (``bench/offline_update_rate.py``). ``member(s)`` returns seed s as a lone learner. The continuous learners
have populations of the same layout (``actor_critic``); the state helpers are in ``population``.
"""

from __future__ import annotations

import copy
import numbers
from collections.abc import Sequence

import torch
import torch.nn.functional as F

from .config import CODACConfig, CQLConfig
from .data import TransitionBatch
from .losses import conservative_penalty, next_threshold, quantile_huber_loss
from .multipliers import LagrangeMultiplier
from .networks import EnsembleMLP, QuantileEnsemble, adam, compiled, soft_update_
from .population import SHARED as _SHARED
from .population import per_seed_ranges as _per_seed_ranges
from .population import stack as _stack
from .population import take as _take
from .static_cvar import ThresholdScaler, tie_broken_score


class _DiscreteLearner:
    def __init__(self, critic: torch.nn.Module, config: CQLConfig, seeds, device: str | torch.device = "cpu"):
        self.device = torch.device(device)
        if seeds is not None and config.compile:
            # The seeds' generators are drawn from inside the loss, which torch.compile(fullgraph=True) cannot trace.
            raise ValueError("compile=True is not supported for a population of seeds; train it eagerly")
        self.config, self.critic = config, critic.to(self.device)
        # seeds: None for a lone learner (randomness from torch's global generator, seeded by ``train``), or the
        # population's seeds (one generator each, seeded as ``train`` seeds the global one).
        self.seeds = None if seeds is None else tuple(int(s) for s in seeds)
        self.generators = (
            None if self.seeds is None else [torch.Generator(self.device).manual_seed(s) for s in self.seeds]
        )
        self.target_critic = copy.deepcopy(self.critic).requires_grad_(False)
        self.critic_optimizer = adam(self.critic.parameters(), config.critic_lr)
        shape = () if self.seeds is None else (len(self.seeds),)
        self.lagrange = (
            LagrangeMultiplier(
                config.lagrange_threshold, config.lagrange_lr, config.lagrange_max, device=self.device, shape=shape
            )
            if config.lagrange
            else None
        )
        self._objective = compiled(self._loss, config.compile)

    @property
    def n_seeds(self) -> int:
        return 1 if self.seeds is None else len(self.seeds)

    def update(self, batch: TransitionBatch) -> dict[str, float] | dict[str, list[float]]:
        """One update on ``batch`` ((B, ...) tensors; (S, B, ...) for a population, whose metrics are per seed)."""
        td, pen, mult = torch.stack(self._update(batch)).tolist()
        if self.seeds is None:
            td, pen, mult = td[0], pen[0], mult[0]
        return {"critic_td_loss": td, "conservative_penalty": pen, "lagrange_multiplier": mult}

    def _update(self, batch: TransitionBatch) -> list[torch.Tensor]:
        """One update; the metrics, one per seed, stay tensors (no host sync inside)."""
        weight = self.config.cql_weight * (self.lagrange.value if self.lagrange else 1.0)
        loss, td_loss, penalty = self._objective(batch, weight)
        self.critic_optimizer.zero_grad(set_to_none=True)
        loss.backward()
        self.critic_optimizer.step()
        if self.lagrange:
            self.lagrange.update(self.config.cql_weight * penalty.mean(-1).view(self.lagrange.log_value.shape))
        soft_update_(self.target_critic, self.critic, self.config.tau)
        ones = torch.ones(self.n_seeds, device=self.device)
        multiplier = self.lagrange.value.expand_as(ones) if self.lagrange else ones
        return [td_loss.detach(), penalty.detach().mean(-1), multiplier]

    def _loss(self, batch: TransitionBatch, weight):
        td_loss, penalty = self.critic_losses(batch)  # (S,), (S, E)
        return td_loss.sum() + (weight * penalty.sum(-1)).sum(), td_loss, penalty

    def critic_losses(self, batch: TransitionBatch) -> tuple[torch.Tensor, torch.Tensor]:
        """TD loss per seed (S,) summed over members, conservative gap per seed and member (S, E); S = 1 alone."""
        raise NotImplementedError

    # -- the population's layout: seed s owns members s*E .. s*E+E-1 --------------------------------------------
    def _per_member(self, x: torch.Tensor) -> torch.Tensor:
        """A population's per-seed input (S, B, ...) as per-member input (S*E, B, ...); a lone learner's (B, ...)
        stays shared by its members."""
        if self.seeds is None:
            return x
        members = self.config.n_critics
        return x.unsqueeze(1).expand(x.shape[0], members, *x.shape[1:]).reshape(-1, *x.shape[1:])

    def _by_seed(self, out: torch.Tensor) -> torch.Tensor:
        """Ensemble output (S*E, ...) as (S, E, ...)."""
        return out.view(self.n_seeds, self.config.n_critics, *out.shape[1:])

    def _uniform(self, *shape: int) -> torch.Tensor:
        """U(0, 1) draws: ``shape`` from the global generator alone, (S, *shape) from each seed's generator."""
        if self.generators is None:
            return torch.rand(shape, device=self.device)
        return torch.stack([torch.rand(shape, generator=g, device=self.device) for g in self.generators])

    # -- state ----------------------------------------------------------------------------------------------
    def state_dict(self) -> dict:
        state = {
            "critic": self.critic.state_dict(),
            "target_critic": self.target_critic.state_dict(),
            "critic_optimizer": self.critic_optimizer.state_dict(),
        }
        if self.lagrange:
            state["lagrange"] = self.lagrange.state_dict()
        if self.generators is not None:
            state["generators"] = [g.get_state() for g in self.generators]
        return state

    def load_state_dict(self, state: dict) -> None:
        for name in ("critic", "target_critic", "critic_optimizer"):
            getattr(self, name).load_state_dict(state[name])
        if self.lagrange:
            self.lagrange.load_state_dict(state["lagrange"])
        if self.generators is not None:
            for g, g_state in zip(self.generators, state["generators"], strict=True):
                g.set_state(g_state)

    def member_state(self, s: int) -> tuple[dict, torch.Tensor]:
        """Seed s of a population as a lone learner's ``state_dict`` and its torch generator state."""
        if self.seeds is None:
            raise ValueError("member_state and member need a population (a learner built with a sequence of seeds)")
        members = slice(s * self.config.n_critics, (s + 1) * self.config.n_critics)
        state = self.state_dict()
        lone = {name: _take(state[name], members) for name in ("critic", "target_critic", "critic_optimizer")}
        if self.lagrange:
            lone["lagrange"] = _take(state["lagrange"], s)
        return lone, self.generators[s].get_state()

    def load_member_states(self, states: Sequence[dict], generator_states: Sequence[torch.Tensor]) -> None:
        """Set every seed of a population from lone learners' ``state_dict``s and torch generator states."""
        if len(states) != self.n_seeds or len(generator_states) != self.n_seeds:
            raise ValueError(
                f"{len(states)} states and {len(generator_states)} generator states for {self.n_seeds} seeds"
            )
        names = ["critic", "target_critic", "critic_optimizer"] + (["lagrange"] if self.lagrange else [])
        full = {name: _stack([state[name] for state in states]) for name in names}
        self.load_state_dict({**full, "generators": list(generator_states)})

    def member(self, s: int):
        """Seed s of a population as a lone learner (for its policy, evaluation or further lone training)."""
        state = self.member_state(s)[0]
        lone = self._lone(self.seeds[s], s)
        lone.load_state_dict(state)
        return lone

    def _lone(self, seed: int, s: int):
        raise NotImplementedError


def _seeds_and_init(seed, build) -> tuple[torch.nn.Module, tuple[int, ...] | None]:
    """One critic built under ``torch.manual_seed(seed)``; for several seeds, their critics stacked member-wise, so
    that each seed starts from exactly the weights it would start from alone."""
    lone = isinstance(seed, numbers.Integral)
    seeds = [int(seed)] if lone else [int(s) for s in seed]
    if not seeds:
        raise ValueError("a population needs at least one seed")
    nets = []
    for s in seeds:
        with torch.random.fork_rng():
            torch.manual_seed(s)
            nets.append(build(1))
    if lone:
        return nets[0], None
    with torch.random.fork_rng():  # its initial weights are overwritten; the global stream stays untouched
        stacked = build(len(seeds))
    with torch.no_grad():
        for name, tensor in stacked.state_dict().items():
            if name not in _SHARED:
                tensor.copy_(torch.cat([net.state_dict()[name] for net in nets]))
    return stacked, tuple(seeds)


class DiscreteCQL(_DiscreteLearner):
    """CQL(H) on an ensemble of Q networks ``obs -> Q(obs, .)``; targets ``max_a' min_E Q_target(s', a')``."""

    def __init__(self, obs_dim: int, n_actions: int, config: CQLConfig, seed: int | Sequence[int] = 0, device="cpu"):
        self._shape = (obs_dim, n_actions)

        def build(n_seeds: int):
            args = (config.hidden, config.layer_norm, config.bf16_matmuls)
            return EnsembleMLP(n_seeds * config.n_critics, obs_dim, n_actions, *args)

        critic, seeds = _seeds_and_init(seed, build)
        super().__init__(critic, config, seeds, device)

    def _lone(self, seed: int, s: int):
        return DiscreteCQL(*self._shape, self.config, seed, self.device)

    def critic_losses(self, batch: TransitionBatch) -> tuple[torch.Tensor, torch.Tensor]:
        with torch.no_grad():
            next_q = self._by_seed(self.target_critic(self._per_member(batch.next_observations)))
            next_q = next_q.amin(1).amax(-1)  # ([S,] B)
            target = batch.rewards + self.config.gamma * (1 - batch.terminals) * next_q
        q = self._by_seed(self.critic(self._per_member(batch.observations)))  # (S, E, B, A)
        n_seeds, members, n_data = q.shape[:3]
        index = batch.actions.reshape(-1, 1, n_data, 1).expand(n_seeds, members, n_data, 1)
        q_data = q.gather(-1, index).squeeze(-1)  # (S, E, B)
        target = target.view(-1, 1, n_data).expand_as(q_data)
        td_loss = F.mse_loss(q_data, target, reduction="none").mean(-1).sum(-1)  # (S,)
        return td_loss, conservative_penalty(q, q_data, self.config.temperature)


class DiscreteCODAC(_DiscreteLearner):
    """Conservative quantile critics ``(obs[, q]) -> Z_tau(obs, .)`` for a discrete action space."""

    def __init__(
        self,
        obs_dim: int,
        n_actions: int,
        config: CODACConfig,
        seed: int | Sequence[int] = 0,
        threshold_range: tuple[float, float] | Sequence[tuple[float, float]] | None = None,
        device: str | torch.device = "cpu",
    ):
        """``threshold_range``: static CVaR's (low, high), or one per seed of a population."""
        static = config.objective == "static_cvar"
        threshold_range = threshold_range or config.threshold_range
        if static and threshold_range is None:
            raise ValueError("threshold_range is required for objective='static_cvar' (see threshold_range_from_data)")
        self._shape = (obs_dim, n_actions)

        def build(n_seeds: int):
            args = (config.hidden, config.layer_norm, config.bf16_matmuls)
            return QuantileEnsemble(n_seeds * config.n_critics, obs_dim + int(static), n_actions, *args)

        critic, seeds = _seeds_and_init(seed, build)
        super().__init__(critic, config, seeds, device)
        self.scaler, self._ranges = None, None
        if static:
            ranges = [tuple(threshold_range)] if seeds is None else _per_seed_ranges(threshold_range, len(seeds))
            self._ranges = ranges
            low, high = zip(*ranges, strict=True)
            if seeds is None:
                low, high = low[0], high[0]
            self.scaler = ThresholdScaler(low, high).to(self.device)

    def _lone(self, seed: int, s: int):
        threshold_range = self._ranges[s] if self._ranges else None
        return DiscreteCODAC(*self._shape, self.config, seed, threshold_range, self.device)

    def _target_actions(self, z: torch.Tensor, threshold) -> torch.Tensor:
        """Greedy actions ([S,] B) of the objective from target quantiles z ([S,] B, N, A)."""
        if threshold is None:
            return z.mean(-2).argmax(-1)
        return tie_broken_score(z.transpose(-2, -1), threshold.unsqueeze(-1)).argmax(-1)

    def critic_losses(self, batch: TransitionBatch) -> tuple[torch.Tensor, torch.Tensor]:
        cfg, n_data = self.config, batch.rewards.shape[-1]
        now, nxt, next_q = batch.observations, batch.next_observations, None
        if self.scaler is not None:
            q = self.scaler.scale(self._uniform(n_data))
            next_q = next_threshold(q, batch.rewards, cfg.gamma)
            now, nxt = self.scaler.augment(now, q), self.scaler.augment(nxt, next_q)
        now, nxt = self._per_member(now), self._per_member(nxt)
        with torch.no_grad():
            select_taus = self._uniform(n_data, cfg.n_quantiles)
            if cfg.objective == "cvar":
                select_taus = cfg.cvar_alpha * select_taus  # IQN's CVaR fractions (losses.cvar_fractions)
            z_select = self._by_seed(self.target_critic(nxt, select_taus))  # (S, E, B, N, A)
            target_taus = self._uniform(n_data, cfg.n_target_quantiles)
            z_next = self._by_seed(self.target_critic(nxt, target_taus)).amin(1)  # (S, B, M, A)
            best = self._target_actions(z_select.amin(1), next_q)  # ([S,] B)
            index = best.reshape(-1, n_data, 1, 1).expand(*z_next.shape[:-1], 1)
            z_next = z_next.gather(-1, index).squeeze(-1)  # (S, B, M)
            target = batch.rewards.unsqueeze(-1) + cfg.gamma * (1 - batch.terminals).unsqueeze(-1) * z_next
        taus = self._uniform(n_data, cfg.n_quantiles)
        ood_taus = self._uniform(n_data, 1)
        z = self._by_seed(self.critic(now, torch.cat([taus, ood_taus], dim=-1)))  # (S,E,B,N+1,A)
        n_seeds, members = z.shape[:2]
        index = batch.actions.reshape(-1, 1, n_data, 1, 1).expand(n_seeds, members, n_data, z.shape[3], 1)
        z_data = z.gather(-1, index).squeeze(-1)  # (S, E, B, N + 1)
        shape = (n_seeds, members, n_data)
        td_loss = (
            members
            * quantile_huber_loss(  # per seed: Eq. 12's mean over batch and fractions, x members
                z_data[..., :-1],
                target.view(-1, 1, n_data, target.shape[-1]).expand(*shape, -1),
                taus.view(-1, 1, n_data, cfg.n_quantiles).expand(*shape, -1),
                cfg.kappa,
                keep=1,
            )
        )
        return td_loss, conservative_penalty(z[..., -1, :], z_data[..., -1], cfg.temperature)
