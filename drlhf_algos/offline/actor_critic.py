"""The SAC-style skeleton shared by continuous CQL and CODAC: one update = critic step, dual step, actor step.

Subclasses supply the critic loss and the actor's score. All sampled actions (uniform, policy at s, policy at s')
and the dataset actions go through the critic ensemble in one batched call. For static CVaR the "context" the
networks see is the observation with the scaled threshold appended (see ``static_cvar``).

**Populations.** Built with a sequence of seeds, a learner trains that many independent seeds as one batched
computation (``train_population``), laid out as in ``population``: seed s's critics are members s*E..s*E+E-1 of
one ensemble, its actor member s of a stacked actor, its batch row s of a (S, B, ...) batch; the seeds' losses are
summed (each seed's gradient is the one it gets alone; Adam and Polyak averaging are elementwise) and its random
numbers come from its own generator in the order a lone run draws them. ``member(s)`` is seed s as a lone learner.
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
from .population import draw, generators, stack, take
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
        seeds: tuple[int, ...] | None = None,
    ):
        """``seeds``: None for a lone learner (randomness from torch's global generator, seeded by ``train``), or a
        population's seeds, whose networks ``critic`` and ``actor`` hold stacked (see the module docstring)."""
        self.device = torch.device(device)
        if seeds is not None and config.compile:
            # The seeds' generators are drawn from inside the loss, which torch.compile(fullgraph=True) cannot trace.
            raise ValueError("compile=True is not supported for a population of seeds; train it eagerly")
        self.seeds = seeds
        self.generators = generators(seeds, self.device)
        self._members = 0 if seeds is None else 1  # the member axis of critic outputs: (E, ...) or (S, E, ...)
        shape = () if seeds is None else (len(seeds),)
        critic, actor = critic.to(self.device), actor.to(self.device)
        self.config, self.critic, self.actor = config, critic, actor
        self.scaler = scaler.to(self.device) if scaler is not None else None
        self.target_critic = copy.deepcopy(critic).requires_grad_(False)
        self.target_actor = copy.deepcopy(actor).requires_grad_(False) if config.target_actor else None
        self.critic_optimizer = adam(critic.parameters(), config.critic_lr)
        self.actor_optimizer = adam(actor.parameters(), config.actor_lr)
        act_dim = actor.spec["act_dim"]
        if config.entropy_alpha is None:
            self.temperature = EntropyTemperature(-float(act_dim), config.alpha_lr, device=self.device, shape=shape)
        else:
            self.temperature = FixedTemperature(config.entropy_alpha, device=self.device)
        self.lagrange = (
            LagrangeMultiplier(
                config.lagrange_threshold, config.lagrange_lr, config.lagrange_max, device=self.device, shape=shape
            )
            if config.lagrange
            else None
        )
        self.uniform_log_density = -float(torch.log(2 * actor.scale).sum())
        self._critic_objective = compiled(self._critic_loss, config.compile)
        self._actor_objective = compiled(self._actor_loss, config.compile)

    # --- the update -----------------------------------------------------------------------------------------
    @property
    def n_seeds(self) -> int:
        return 1 if self.seeds is None else len(self.seeds)

    def update(self, batch: TransitionBatch) -> dict[str, float] | dict[str, list[float]]:
        """One update on ``batch`` ((B, ...) tensors; (S, B, ...) for a population, whose metrics are per seed)."""
        metrics = [m.expand(self.n_seeds) for m in self._update(batch)]
        return dict(zip(METRICS, (v if self.seeds else v[0] for v in torch.stack(metrics).tolist()), strict=True))

    def _update(self, batch: TransitionBatch) -> list[torch.Tensor]:
        """One update; the metrics (one per seed) stay tensors (no host sync inside)."""
        weight = self.config.cql_weight * (self.lagrange.value if self.lagrange else 1.0)
        critic_loss, td_loss, penalty, ctx_now, threshold = self._critic_objective(batch, weight)
        self.critic_optimizer.zero_grad(set_to_none=True)
        critic_loss.backward()
        self.critic_optimizer.step()
        if self.lagrange:
            self.lagrange.update(self.config.cql_weight * penalty.mean(-1))
        self.critic.requires_grad_(False)  # the actor's loss reaches the actor's weights only
        try:
            actor_loss, per_seed, log_prob = self._actor_objective(ctx_now, threshold)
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
        return [td_loss.detach(), penalty.detach().mean(-1), per_seed, self.temperature.value, multiplier]

    def _critic_loss(self, batch: TransitionBatch, weight):
        """Critic loss ``td + weight * sum_E penalty`` and its parts, with the contexts the actor step reuses."""
        ctx = self._contexts(batch)
        with torch.no_grad():
            samples = self._policy_samples(ctx)
        td_loss, penalty = self.critic_losses(batch, ctx, samples)  # ([S,]), ([S,] E)
        loss = td_loss + weight * penalty.sum(-1)
        return (loss if self.seeds is None else loss.sum()), td_loss, penalty, ctx.now, ctx.threshold

    def _actor_loss(self, ctx_now: torch.Tensor, threshold) -> tuple[torch.Tensor, torch.Tensor, torch.Tensor]:
        actions, log_prob = self.actor(ctx_now, self._normal(*ctx_now.shape[-2:-1], self.actor.spec["act_dim"]))
        objective = self._seedwise(self.temperature.value, log_prob) * log_prob
        loss = (objective - self.actor_score(ctx_now, actions, threshold)).mean(-1)  # ([S,])
        return (loss if self.seeds is None else loss.sum()), loss.detach(), log_prob.detach()

    def critic_losses(self, batch: TransitionBatch, ctx: Contexts, samples: PolicySamples):
        """TD loss ([S,], summed over members) and conservative penalty per member ([S,] E)."""
        raise NotImplementedError

    def actor_score(self, ctx_now: torch.Tensor, actions: torch.Tensor, threshold) -> torch.Tensor:
        """The value the actor maximises at (context, action), (B,)."""
        raise NotImplementedError

    # --- pieces ---------------------------------------------------------------------------------------------
    def _uniform(self, *shape: int) -> torch.Tensor:
        """U(0, 1) draws: ``shape`` from the global generator alone, (S, *shape) from each seed's generator."""
        return draw(self.generators, torch.rand, shape, self.device)

    def _normal(self, *shape: int) -> torch.Tensor | None:
        """Standard-normal draws for the actor: None alone (the actor draws them), (S, *shape) per seed."""
        return None if self.generators is None else draw(self.generators, torch.randn, shape, self.device)

    def _per_member(self, x: torch.Tensor) -> torch.Tensor:
        """A population's per-seed input (S, R, ...) as per-member input (S*E, R, ...); a lone learner's (R, ...)
        stays shared by its members."""
        if self.seeds is None:
            return x
        members = self.config.n_critics
        return x.unsqueeze(1).expand(x.shape[0], members, *x.shape[1:]).reshape(-1, *x.shape[1:])

    def _by_seed(self, out: torch.Tensor) -> torch.Tensor:
        """Ensemble output (E, ...) alone, (S*E, ...) -> (S, E, ...) for a population."""
        return out if self.seeds is None else out.view(self.n_seeds, self.config.n_critics, *out.shape[1:])

    def _seedwise(self, value: torch.Tensor, like: torch.Tensor) -> torch.Tensor:
        """A per-seed value (S,) shaped to broadcast against ``like`` (S, ...); a scalar stays as it is."""
        return value if value.dim() == 0 else value.view(-1, *([1] * (like.dim() - 1)))

    def _contexts(self, batch: TransitionBatch) -> Contexts:
        if self.scaler is None:
            return Contexts(batch.observations, batch.next_observations, None)
        threshold = self.scaler.scale(self._uniform(batch.rewards.shape[-1]))
        following = next_threshold(threshold, batch.rewards, self.config.gamma)
        return Contexts(
            self.scaler.augment(batch.observations, threshold),
            self.scaler.augment(batch.next_observations, following),
            threshold,
        )

    def _policy_samples(self, ctx: Contexts) -> PolicySamples:
        batch, k, act_dim = ctx.now.shape[-2], self.config.n_sampled_actions, self.actor.spec["act_dim"]
        states = torch.cat([ctx.now, ctx.next], dim=-2)  # ([S,] 2*B, ctx); K samples each
        actions, log_prob = self.actor(states, self._normal(2 * batch * k, act_dim), repeats=k)
        actions, log_prob = actions.unflatten(-2, (2, batch, k)), log_prob.unflatten(-1, (2, batch, k))
        (now, nxt), (lp_now, lp_next) = actions.unbind(-4), log_prob.unbind(-3)
        scale, offset = self.actor.scale, self.actor.offset
        uniform = (2 * self._uniform(batch, k, act_dim) - 1) * scale + offset
        log_uniform = torch.full(lp_now.shape, self.uniform_log_density, device=self.device)
        next_action, next_log_prob = nxt[..., 0, :], lp_next[..., 0]
        if self.target_actor is not None:
            next_action, next_log_prob = self.target_actor(ctx.next, self._normal(batch, act_dim))
        return PolicySamples(
            ood_actions=torch.cat([uniform, now, nxt], dim=-2),
            log_density=torch.cat([log_uniform, lp_now, lp_next], dim=-1),
            next_action=next_action,
            next_log_prob=next_log_prob,
        )

    def critic_inputs(self, ctx_now: torch.Tensor, actions: torch.Tensor) -> torch.Tensor:
        """Rows ``[context, action]`` for actions ([S,] B, act_dim) or ([S,] B, K, act_dim), as the critic takes
        them: (B or B*K, ctx + act) shared by the members alone, (S*E, B or B*K, ctx + act) in a population."""
        if actions.dim() == ctx_now.dim() + 1:
            ctx_now = ctx_now.unsqueeze(-2).expand(*actions.shape[:-1], ctx_now.shape[-1])
            return self._per_member(torch.cat([ctx_now, actions], dim=-1).flatten(-3, -2))
        return self._per_member(torch.cat([ctx_now, actions], dim=-1))

    def _soft_target(self, values: torch.Tensor, samples: PolicySamples) -> torch.Tensor:
        """``values`` ([S,] E, B, ...) of the target critic -> min over members, minus the entropy backup if on."""
        value = values.amin(self._members)
        if self.config.backup_entropy:
            log_prob = samples.next_log_prob
            log_prob = log_prob.reshape(*log_prob.shape, *([1] * (value.dim() - log_prob.dim())))
            value = value - self._seedwise(self.temperature.value, value) * log_prob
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
        if self.generators is not None:
            state["generators"] = [g.get_state() for g in self.generators]
        return state

    def load_state_dict(self, state: dict) -> None:
        for name in ("critic", "target_critic", "actor", "critic_optimizer", "actor_optimizer", "temperature"):
            getattr(self, name).load_state_dict(state[name])
        if self.lagrange:
            self.lagrange.load_state_dict(state["lagrange"])
        if self.target_actor is not None:
            self.target_actor.load_state_dict(state["target_actor"])
        if self.generators is not None:
            for g, g_state in zip(self.generators, state["generators"], strict=True):
                g.set_state(g_state)

    # --- a population's seeds as lone learners ----------------------------------------------------------------
    def _slices(self, s: int) -> dict[str, object]:
        """Where seed s sits in each entry of the state: member rows of the critics, row s of the actors."""
        members = slice(s * self.config.n_critics, (s + 1) * self.config.n_critics)
        rows = {"critic": members, "target_critic": members, "critic_optimizer": members}
        rows.update(actor=slice(s, s + 1), target_actor=slice(s, s + 1), actor_optimizer=slice(s, s + 1))
        return {**rows, "lagrange": s, "temperature": s if isinstance(self.temperature, EntropyTemperature) else None}

    def member_state(self, s: int) -> tuple[dict, torch.Tensor]:
        """Seed s of a population as a lone learner's ``state_dict`` and its torch generator state."""
        if self.seeds is None:
            raise ValueError("member_state and member need a population (a learner built with a sequence of seeds)")
        state = self.state_dict()
        lone = {
            name: state[name] if index is None else take(state[name], index)
            for name, index in self._slices(s).items()
            if name in state
        }
        return lone, self.generators[s].get_state()

    def load_member_states(self, states, generator_states) -> None:
        """Set every seed of a population from lone learners' ``state_dict``s and torch generator states."""
        if len(states) != self.n_seeds or len(generator_states) != self.n_seeds:
            raise ValueError(
                f"{len(states)} states and {len(generator_states)} generator states for {self.n_seeds} seeds"
            )
        full = {
            name: states[0][name] if index is None else stack([state[name] for state in states])
            for name, index in self._slices(0).items()
            if name in states[0]
        }
        self.load_state_dict({**full, "generators": list(generator_states)})

    def member(self, s: int):
        """Seed s of a population as a lone learner (for its policy, evaluation or further lone training)."""
        lone = self._lone(self.seeds[s], s)
        lone.load_state_dict(self.member_state(s)[0])
        return lone

    def _lone(self, seed: int, s: int):
        raise NotImplementedError
