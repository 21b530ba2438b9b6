"""Continuous CQL (Kumar et al. 2020, SAC-based, CORL's variant with importance-sampled logsumexp)."""

from __future__ import annotations

from collections.abc import Sequence

import torch
import torch.nn.functional as F

from .actor_critic import Contexts, ContinuousActorCritic, PolicySamples
from .config import CQLConfig
from .data import TransitionBatch
from .losses import conservative_penalty
from .networks import EnsembleMLP, TanhGaussianActor
from .population import build_stacked


class CQL(ContinuousActorCritic):
    """Twin Q critics with the CQL(H) penalty; the actor maximises ``min_E Q(s, a) - alpha log pi(a|s)``.

    A sequence of seeds gives a population of that many seeds (see ``actor_critic``)."""

    def __init__(
        self,
        obs_dim: int,
        act_dim: int,
        action_low,
        action_high,
        config: CQLConfig,
        seed: int | Sequence[int] = 0,
        device="cpu",
    ):
        self._shape = (obs_dim, act_dim, list(action_low), list(action_high))

        def build(n_seeds: int):
            args = (config.hidden, config.layer_norm, config.bf16_matmuls)
            critic = EnsembleMLP(n_seeds * config.n_critics, obs_dim + act_dim, 1, *args)
            box = (list(action_low), list(action_high), config.bf16_matmuls)
            return critic, TanhGaussianActor(obs_dim, act_dim, config.hidden, *box, n_members=n_seeds)

        (critic, actor), seeds = build_stacked(seed, build)
        super().__init__(critic, actor, config, device=device, seeds=seeds)

    def _lone(self, seed: int, s: int):
        return CQL(*self._shape, self.config, seed, self.device)

    def _q(self, critic, rows: torch.Tensor) -> torch.Tensor:
        return self._by_seed(critic(rows).squeeze(-1))  # ([S,] E, rows)

    def critic_losses(self, batch: TransitionBatch, ctx: Contexts, samples: PolicySamples):
        members = self._members
        with torch.no_grad():
            next_q = self._q(self.target_critic, self.critic_inputs(ctx.next, samples.next_action))
            target = batch.rewards + self.config.gamma * (1 - batch.terminals) * self._soft_target(next_q, samples)
        n_data = batch.rewards.shape[-1]
        rows = [self.critic_inputs(ctx.now, batch.actions), self.critic_inputs(ctx.now, samples.ood_actions)]
        q = self._q(self.critic, torch.cat(rows, dim=-2))  # ([S,] E, B + B*3K), one batched pass over all members
        q_data, q_ood = q[..., :n_data], q[..., n_data:].unflatten(-1, (n_data, -1))
        target = target.unsqueeze(members).expand_as(q_data)
        td_loss = F.mse_loss(q_data, target, reduction="none").mean(-1).sum(-1)
        ood = q_ood - samples.log_density.unsqueeze(members)
        return td_loss, conservative_penalty(ood, q_data, self.config.temperature)

    def actor_score(self, ctx_now: torch.Tensor, actions: torch.Tensor, threshold) -> torch.Tensor:
        return self._q(self.critic, self.critic_inputs(ctx_now, actions)).amin(self._members)
