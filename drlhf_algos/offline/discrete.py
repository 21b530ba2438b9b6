"""Discrete-action CQL and CODAC (e.g. Gridworld): the penalty's logsumexp runs over all actions exactly.

Discrete CODAC's TD target takes ``a' = argmax_a score(x', a)`` on the target critic, where the score is the
mean (expectation), the CVaR over fractions ``alpha * u`` (cvar), or ``W(x', q', a)`` with ``q' = (q - r)/gamma``
(static_cvar, Lim & Malik 2022).
"""

from __future__ import annotations

import copy

import torch
import torch.nn.functional as F

from .config import CODACConfig, CQLConfig
from .data import TransitionBatch
from .losses import conservative_penalty, cvar_fractions, next_threshold, quantile_huber_loss
from .multipliers import LagrangeMultiplier
from .networks import EnsembleMLP, QuantileEnsemble, adam, compiled, soft_update_
from .static_cvar import ThresholdScaler, tie_broken_score


class _DiscreteLearner:
    def __init__(self, critic: torch.nn.Module, config: CQLConfig, device: str | torch.device = "cpu"):
        self.device = torch.device(device)
        self.config, self.critic = config, critic.to(self.device)
        self.target_critic = copy.deepcopy(critic).requires_grad_(False)
        self.critic_optimizer = adam(critic.parameters(), config.critic_lr)
        self.lagrange = (
            LagrangeMultiplier(config.lagrange_threshold, config.lagrange_lr, config.lagrange_max, device=self.device)
            if config.lagrange
            else None
        )
        self._objective = compiled(self._loss, config.compile)

    def update(self, batch: TransitionBatch) -> dict[str, float]:
        td, pen, mult = torch.stack(self._update(batch)).tolist()
        return {"critic_td_loss": td, "conservative_penalty": pen, "lagrange_multiplier": mult}

    def _update(self, batch: TransitionBatch) -> list[torch.Tensor]:
        """One update; the metrics stay tensors (no host sync inside)."""
        weight = self.config.cql_weight * (self.lagrange.value if self.lagrange else 1.0)
        loss, td_loss, penalty = self._objective(batch, weight)
        self.critic_optimizer.zero_grad(set_to_none=True)
        loss.backward()
        self.critic_optimizer.step()
        if self.lagrange:
            self.lagrange.update(self.config.cql_weight * penalty.mean())
        soft_update_(self.target_critic, self.critic, self.config.tau)
        multiplier = self.lagrange.value if self.lagrange else torch.ones((), device=self.device)
        return [td_loss.detach(), penalty.detach().mean(), multiplier]

    def _loss(self, batch: TransitionBatch, weight):
        td_loss, penalty = self.critic_losses(batch)
        return td_loss + weight * penalty.sum(), td_loss, penalty

    def critic_losses(self, batch: TransitionBatch) -> tuple[torch.Tensor, torch.Tensor]:
        raise NotImplementedError

    def state_dict(self) -> dict:
        state = {
            "critic": self.critic.state_dict(),
            "target_critic": self.target_critic.state_dict(),
            "critic_optimizer": self.critic_optimizer.state_dict(),
        }
        if self.lagrange:
            state["lagrange"] = self.lagrange.state_dict()
        return state

    def load_state_dict(self, state: dict) -> None:
        for name in ("critic", "target_critic", "critic_optimizer"):
            getattr(self, name).load_state_dict(state[name])
        if self.lagrange:
            self.lagrange.load_state_dict(state["lagrange"])


class DiscreteCQL(_DiscreteLearner):
    """CQL(H) on an ensemble of Q networks ``obs -> Q(obs, .)``; targets ``max_a' min_E Q_target(s', a')``."""

    def __init__(self, obs_dim: int, n_actions: int, config: CQLConfig, seed: int = 0, device="cpu"):
        with torch.random.fork_rng():
            torch.manual_seed(seed)
            critic = EnsembleMLP(
                config.n_critics, obs_dim, n_actions, config.hidden, config.layer_norm, config.bf16_matmuls
            )
        super().__init__(critic, config, device)

    def critic_losses(self, batch: TransitionBatch) -> tuple[torch.Tensor, torch.Tensor]:
        with torch.no_grad():
            next_q = self.target_critic(batch.next_observations).amin(0).amax(-1)  # (B,)
            target = batch.rewards + self.config.gamma * (1 - batch.terminals) * next_q
        q = self.critic(batch.observations)  # (E, B, A)
        q_data = q.gather(-1, batch.actions.view(1, -1, 1).expand(q.shape[0], -1, 1)).squeeze(-1)  # (E, B)
        td_loss = F.mse_loss(q_data, target.expand_as(q_data), reduction="none").mean(-1).sum()
        return td_loss, conservative_penalty(q, q_data, self.config.temperature)


class DiscreteCODAC(_DiscreteLearner):
    """Conservative quantile critics ``(obs[, q]) -> Z_tau(obs, .)`` for a discrete action space."""

    def __init__(
        self,
        obs_dim: int,
        n_actions: int,
        config: CODACConfig,
        seed: int = 0,
        threshold_range: tuple[float, float] | None = None,
        device: str | torch.device = "cpu",
    ):
        static = config.objective == "static_cvar"
        threshold_range = threshold_range or config.threshold_range
        if static and threshold_range is None:
            raise ValueError("threshold_range is required for objective='static_cvar' (see threshold_range_from_data)")
        with torch.random.fork_rng():
            torch.manual_seed(seed)
            critic = QuantileEnsemble(
                config.n_critics,
                obs_dim + int(static),
                n_actions,
                config.hidden,
                config.layer_norm,
                config.bf16_matmuls,
            )
        super().__init__(critic, config, device)
        self.scaler = ThresholdScaler(*threshold_range).to(self.device) if static else None

    def _target_actions(self, z: torch.Tensor, threshold) -> torch.Tensor:
        """Greedy actions (B,) of the objective from target quantiles z (B, N, A)."""
        if threshold is None:
            return z.mean(1).argmax(-1)
        return tie_broken_score(z.transpose(1, 2), threshold.unsqueeze(-1)).argmax(-1)

    def critic_losses(self, batch: TransitionBatch) -> tuple[torch.Tensor, torch.Tensor]:
        cfg, n_data = self.config, batch.rewards.shape[0]
        now, nxt, next_q = batch.observations, batch.next_observations, None
        if self.scaler is not None:
            q = self.scaler.sample(n_data)
            next_q = next_threshold(q, batch.rewards, cfg.gamma)
            now, nxt = self.scaler.augment(now, q), self.scaler.augment(nxt, next_q)
        with torch.no_grad():
            shape = (n_data, cfg.n_quantiles)
            if cfg.objective == "cvar":
                select_taus = cvar_fractions(shape, cfg.cvar_alpha, self.device)
            else:
                select_taus = torch.rand(shape, device=self.device)
            z_select = self.target_critic(nxt, select_taus)  # (E, B, N, A)
            z_next = self.target_critic(
                nxt, torch.rand(n_data, cfg.n_target_quantiles, device=self.device)
            )  # (E, B, M, A)
            best = self._target_actions(z_select.amin(0), next_q)  # (B,)
            z_next = z_next.amin(0).gather(-1, best.view(-1, 1, 1).expand(-1, z_next.shape[2], 1)).squeeze(-1)
            target = batch.rewards.unsqueeze(-1) + cfg.gamma * (1 - batch.terminals).unsqueeze(-1) * z_next  # (B, M)
        taus = torch.rand(n_data, cfg.n_quantiles, device=self.device)
        z = self.critic(now, torch.cat([taus, torch.rand(n_data, 1, device=self.device)], dim=1))  # (E, B, N + 1, A)
        members = z.shape[0]
        index = batch.actions.view(1, -1, 1, 1).expand(members, -1, z.shape[2], 1)
        z_data = z.gather(-1, index).squeeze(-1)  # (E, B, N + 1)
        td_loss = members * quantile_huber_loss(
            z_data[..., :-1], target.expand(members, -1, -1), taus.expand(members, -1, -1), cfg.kappa
        )
        return td_loss, conservative_penalty(z[:, :, -1], z_data[..., -1], cfg.temperature)
