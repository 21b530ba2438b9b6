"""Continuous CQL (Kumar et al. 2020, SAC-based, CORL's variant with importance-sampled logsumexp)."""

from __future__ import annotations

import torch
import torch.nn.functional as F

from .actor_critic import Contexts, ContinuousActorCritic, PolicySamples
from .config import CQLConfig
from .data import TransitionBatch
from .losses import conservative_penalty
from .networks import EnsembleMLP, TanhGaussianActor


class CQL(ContinuousActorCritic):
    """Twin Q critics with the CQL(H) penalty; the actor maximises ``min_E Q(s, a) - alpha log pi(a|s)``."""

    def __init__(
        self, obs_dim: int, act_dim: int, action_low, action_high, config: CQLConfig, seed: int = 0, device="cpu"
    ):
        with torch.random.fork_rng():
            torch.manual_seed(seed)
            critic = EnsembleMLP(
                config.n_critics, obs_dim + act_dim, 1, config.hidden, config.layer_norm, config.bf16_matmuls
            )
            actor = TanhGaussianActor(
                obs_dim, act_dim, config.hidden, list(action_low), list(action_high), config.bf16_matmuls
            )
        super().__init__(critic, actor, config, device=device)

    def _q(self, critic, rows: torch.Tensor) -> torch.Tensor:
        return critic(rows).squeeze(-1)  # (E, rows)

    def critic_losses(self, batch: TransitionBatch, ctx: Contexts, samples: PolicySamples):
        with torch.no_grad():
            next_q = self._q(self.target_critic, self.critic_inputs(ctx.next, samples.next_action))
            target = batch.rewards + self.config.gamma * (1 - batch.terminals) * self._soft_target(next_q, samples)
        n_data = batch.rewards.shape[0]
        rows = torch.cat([self.critic_inputs(ctx.now, batch.actions), self.critic_inputs(ctx.now, samples.ood_actions)])
        q = self._q(self.critic, rows)  # (E, B + B*3K), one batched pass over all members
        q_data, q_ood = q[:, :n_data], q[:, n_data:].view(q.shape[0], n_data, -1)
        td_loss = F.mse_loss(q_data, target.expand_as(q_data), reduction="none").mean(-1).sum()
        penalty = conservative_penalty(q_ood - samples.log_density, q_data, self.config.temperature)
        return td_loss, penalty

    def actor_score(self, ctx_now: torch.Tensor, actions: torch.Tensor, threshold) -> torch.Tensor:
        return self._q(self.critic, self.critic_inputs(ctx_now, actions)).amin(0)
