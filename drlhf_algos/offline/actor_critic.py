"""The SAC-style skeleton shared by continuous CQL and CODAC: one update = critic step, dual step, actor step.

Subclasses supply the critic loss and the actor's score. All sampled actions (uniform, policy at s, policy at s')
and the dataset actions go through the critic ensemble in one batched call. For static CVaR the "context" the
networks see is the observation with the scaled threshold appended (see ``static_cvar``).
"""

from __future__ import annotations

import copy
from typing import NamedTuple

import torch
from torch import nn

from .config import CQLConfig
from .data import TransitionBatch
from .losses import next_threshold
from .multipliers import EntropyTemperature, FixedTemperature, LagrangeMultiplier
from .networks import TanhGaussianActor, adam, compiled, soft_update_
from .static_cvar import ThresholdScaler

METRICS = ("critic_td_loss", "conservative_penalty", "actor_loss", "entropy_alpha", "lagrange_multiplier")


class Contexts(NamedTuple):
    """What the networks see at s and s' (observation, plus scaled threshold for static CVaR)."""

    now: torch.Tensor  # (B, ctx_dim)
    next: torch.Tensor  # (B, ctx_dim)
    threshold: torch.Tensor | None  # (B,) q carried by the tuples, static CVaR only


class PolicySamples(NamedTuple):
    """Actions for the conservative penalty (no gradient); importance offsets already computed."""

    ood_actions: torch.Tensor  # (B, 3K, act_dim): uniform, policy at s, policy at s'
    log_density: torch.Tensor  # (B, 3K) log-density of each sampled action under its proposal
    next_action: torch.Tensor  # (B, act_dim) target action a' ~ pi(s')
    next_log_prob: torch.Tensor  # (B,)


class ContinuousActorCritic:
    """Networks and optimisers in, ``update(batch) -> dict`` out; ``state_dict``/``load_state_dict``."""

    def __init__(
        self,
        critic: nn.Module,
        actor: TanhGaussianActor,
        config: CQLConfig,
        scaler: ThresholdScaler | None = None,
        device: str | torch.device = "cpu",
    ):
        self.device = torch.device(device)
        critic, actor = critic.to(self.device), actor.to(self.device)
        self.config, self.critic, self.actor = config, critic, actor
        self.scaler = scaler.to(self.device) if scaler is not None else None
        self.target_critic = copy.deepcopy(critic).requires_grad_(False)
        self.target_actor = copy.deepcopy(actor).requires_grad_(False) if config.target_actor else None
        self.critic_optimizer = adam(critic.parameters(), config.critic_lr)
        self.actor_optimizer = adam(actor.parameters(), config.actor_lr)
        act_dim = actor.spec["act_dim"]
        if config.entropy_alpha is None:
            self.temperature = EntropyTemperature(-float(act_dim), lr=config.alpha_lr, device=self.device)
        else:
            self.temperature = FixedTemperature(config.entropy_alpha, device=self.device)
        self.lagrange = (
            LagrangeMultiplier(config.lagrange_threshold, config.lagrange_lr, config.lagrange_max, device=self.device)
            if config.lagrange
            else None
        )
        self.uniform_log_density = -float(torch.log(2 * actor.scale).sum())
        self._critic_objective = compiled(self._critic_loss, config.compile)
        self._actor_objective = compiled(self._actor_loss, config.compile)

    # --- the update -----------------------------------------------------------------------------------------
    def update(self, batch: TransitionBatch) -> dict[str, float]:
        return dict(zip(METRICS, torch.stack(self._update(batch)).tolist(), strict=True))

    def _update(self, batch: TransitionBatch) -> list[torch.Tensor]:
        """One update; the metrics stay tensors (no host sync inside)."""
        weight = self.config.cql_weight * (self.lagrange.value if self.lagrange else 1.0)
        critic_loss, td_loss, penalty, ctx_now, threshold = self._critic_objective(batch, weight)
        self.critic_optimizer.zero_grad(set_to_none=True)
        critic_loss.backward()
        self.critic_optimizer.step()
        if self.lagrange:
            self.lagrange.update(self.config.cql_weight * penalty.mean())
        self.critic.requires_grad_(False)  # the actor's loss reaches the actor's weights only
        try:
            actor_loss, log_prob = self._actor_objective(ctx_now, threshold)
        finally:
            self.critic.requires_grad_(True)
        self.actor_optimizer.zero_grad(set_to_none=True)
        actor_loss.backward()
        self.actor_optimizer.step()
        self.temperature.update(log_prob)
        soft_update_(self.target_critic, self.critic, self.config.tau)
        if self.target_actor is not None:
            soft_update_(self.target_actor, self.actor, self.config.tau)
        multiplier = self.lagrange.value if self.lagrange else torch.ones((), device=self.device)
        return [td_loss.detach(), penalty.detach().mean(), actor_loss.detach(), self.temperature.value, multiplier]

    def _critic_loss(self, batch: TransitionBatch, weight):
        """Critic loss ``td + weight * sum_E penalty`` and its parts, with the contexts the actor step reuses."""
        ctx = self._contexts(batch)
        with torch.no_grad():
            samples = self._policy_samples(ctx)
        td_loss, penalty = self.critic_losses(batch, ctx, samples)  # scalar, (E,)
        return td_loss + weight * penalty.sum(), td_loss, penalty, ctx.now, ctx.threshold

    def _actor_loss(self, ctx_now: torch.Tensor, threshold) -> tuple[torch.Tensor, torch.Tensor]:
        actions, log_prob = self.actor(ctx_now)
        loss = (self.temperature.value * log_prob - self.actor_score(ctx_now, actions, threshold)).mean()
        return loss, log_prob.detach()

    def critic_losses(self, batch: TransitionBatch, ctx: Contexts, samples: PolicySamples):
        """TD loss (scalar, summed over members) and conservative penalty per member (E,)."""
        raise NotImplementedError

    def actor_score(self, ctx_now: torch.Tensor, actions: torch.Tensor, threshold) -> torch.Tensor:
        """The value the actor maximises at (context, action), (B,)."""
        raise NotImplementedError

    # --- pieces ---------------------------------------------------------------------------------------------
    def _contexts(self, batch: TransitionBatch) -> Contexts:
        if self.scaler is None:
            return Contexts(batch.observations, batch.next_observations, None)
        threshold = self.scaler.sample(batch.rewards.shape[0])
        following = next_threshold(threshold, batch.rewards, self.config.gamma)
        return Contexts(
            self.scaler.augment(batch.observations, threshold),
            self.scaler.augment(batch.next_observations, following),
            threshold,
        )

    def _policy_samples(self, ctx: Contexts) -> PolicySamples:
        batch, k = ctx.now.shape[0], self.config.n_sampled_actions
        actions, log_prob = self.actor(torch.cat([ctx.now, ctx.next]).repeat_interleave(k, dim=0))
        actions, log_prob = actions.view(2, batch, k, -1), log_prob.view(2, batch, k)
        scale, offset = self.actor.scale, self.actor.offset
        uniform = (2 * torch.rand(batch, k, actions.shape[-1], device=self.device) - 1) * scale + offset
        log_uniform = torch.full((batch, k), self.uniform_log_density, device=self.device)
        next_action, next_log_prob = actions[1, :, 0], log_prob[1, :, 0]
        if self.target_actor is not None:
            next_action, next_log_prob = self.target_actor(ctx.next)
        return PolicySamples(
            ood_actions=torch.cat([uniform, actions[0], actions[1]], dim=1),
            log_density=torch.cat([log_uniform, log_prob[0], log_prob[1]], dim=1),
            next_action=next_action,
            next_log_prob=next_log_prob,
        )

    @staticmethod
    def critic_inputs(ctx_now: torch.Tensor, actions: torch.Tensor) -> torch.Tensor:
        """Rows ``[context, action]`` for actions (B, act_dim) or (B, K, act_dim) -> (B or B*K, ctx + act)."""
        if actions.dim() == 3:
            ctx_now = ctx_now.unsqueeze(1).expand(-1, actions.shape[1], -1)
            return torch.cat([ctx_now, actions], dim=-1).flatten(0, 1)
        return torch.cat([ctx_now, actions], dim=-1)

    def _soft_target(self, values: torch.Tensor, samples: PolicySamples) -> torch.Tensor:
        """``values`` (E, B, ...) of the target critic -> min over members, minus the entropy backup if on."""
        value = values.amin(0)
        if self.config.backup_entropy:
            log_prob = samples.next_log_prob.view(-1, *([1] * (value.dim() - 1)))
            value = value - self.temperature.value * log_prob
        return value

    # --- checkpointing --------------------------------------------------------------------------------------
    def state_dict(self) -> dict:
        state = {
            "critic": self.critic.state_dict(),
            "target_critic": self.target_critic.state_dict(),
            "actor": self.actor.state_dict(),
            "critic_optimizer": self.critic_optimizer.state_dict(),
            "actor_optimizer": self.actor_optimizer.state_dict(),
            "temperature": self.temperature.state_dict(),
        }
        if self.lagrange:
            state["lagrange"] = self.lagrange.state_dict()
        if self.target_actor is not None:
            state["target_actor"] = self.target_actor.state_dict()
        return state

    def load_state_dict(self, state: dict) -> None:
        for name in ("critic", "target_critic", "actor", "critic_optimizer", "actor_optimizer", "temperature"):
            getattr(self, name).load_state_dict(state[name])
        if self.lagrange:
            self.lagrange.load_state_dict(state["lagrange"])
        if self.target_actor is not None:
            self.target_actor.load_state_dict(state["target_actor"])
