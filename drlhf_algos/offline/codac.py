"""CODAC (Ma et al. 2021): conservative quantile critics (paper Eqs. 11-12) with a risk-aware actor.

The critics are IQN networks: fractions are sampled per state (U(0, 1)), TD targets use freshly sampled target
fractions, and the conservative penalty of Eq. 11 is taken at one sampled fraction xi per state, shared by the
dataset action and the 3K sampled actions of that state. Objectives of the actor:

- ``expectation``: the mean of ``min_E Z`` over uniform fractions (risk-neutral; D-RLHF-Neutral).
- ``cvar``: the mean over fractions ``alpha * u`` (unbiased CVaR_alpha; CODAC's risk-averse actor).
- ``static_cvar``: Lim & Malik's ``W(x, q, a)`` on the threshold-augmented state (D-RLHF, see ``static_cvar``).

Twin critics enter every objective as ``min_E Z`` taken at each fraction, so each objective sees one quantile
vector (static CVaR's ``W`` needs one). CODAC's reference code instead takes each critic's (distorted) mean over
the fractions and then the min over critics.
"""

from __future__ import annotations

from collections.abc import Sequence

import torch

from .actor_critic import Contexts, ContinuousActorCritic, PolicySamples
from .config import CODACConfig
from .data import TransitionBatch
from .losses import conservative_penalty, quantile_huber_loss
from .networks import QuantileEnsemble, TanhGaussianActor
from .population import build_stacked, per_seed_ranges
from .static_cvar import ThresholdScaler, tie_broken_score


class CODAC(ContinuousActorCritic):
    """Quantile twin critics + tanh-Gaussian actor; ``threshold_range`` is required for ``static_cvar``.

    A sequence of seeds gives a population of that many seeds (see ``actor_critic``); ``threshold_range`` is then
    one (low, high) for all or one per seed."""

    def __init__(
        self,
        obs_dim: int,
        act_dim: int,
        action_low,
        action_high,
        config: CODACConfig,
        seed: int | Sequence[int] = 0,
        threshold_range=None,
        device: str | torch.device = "cpu",
    ):
        static = config.objective == "static_cvar"
        threshold_range = threshold_range or config.threshold_range
        if static and threshold_range is None:
            raise ValueError("threshold_range is required for objective='static_cvar' (see threshold_range_from_data)")
        ctx_dim = obs_dim + int(static)
        self._shape = (obs_dim, act_dim, list(action_low), list(action_high))

        def build(n_seeds: int):
            args = (config.hidden, config.layer_norm, config.bf16_matmuls)
            critic = QuantileEnsemble(n_seeds * config.n_critics, ctx_dim + act_dim, 1, *args)
            box = (list(action_low), list(action_high), config.bf16_matmuls)
            return critic, TanhGaussianActor(ctx_dim, act_dim, config.hidden, *box, n_members=n_seeds)

        (critic, actor), seeds = build_stacked(seed, build)
        self._ranges, scaler = None, None
        if static:
            self._ranges = [tuple(threshold_range)] if seeds is None else per_seed_ranges(threshold_range, len(seeds))
            low, high = zip(*self._ranges, strict=True)
            scaler = ThresholdScaler(low[0], high[0]) if seeds is None else ThresholdScaler(low, high)
        super().__init__(critic, actor, config, scaler, device, seeds)

    def _lone(self, seed: int, s: int):
        return CODAC(*self._shape, self.config, seed, self._ranges[s] if self._ranges else None, self.device)

    def _z(self, critic, rows: torch.Tensor, taus: torch.Tensor, repeats: int = 1) -> torch.Tensor:
        return self._by_seed(critic(rows, taus, repeats))  # ([S,] E, rows, N); a seed's taus serve its members

    def critic_losses(self, batch: TransitionBatch, ctx: Contexts, samples: PolicySamples):
        cfg, n_data, members = self.config, batch.rewards.shape[-1], self._members
        with torch.no_grad():
            target_taus = self._uniform(n_data, cfg.n_target_quantiles)
            next_z = self._z(self.target_critic, self.critic_inputs(ctx.next, samples.next_action), target_taus)
            not_done = (1 - batch.terminals).unsqueeze(-1)
            target = batch.rewards.unsqueeze(-1) + cfg.gamma * not_done * self._soft_target(next_z, samples)
        taus = self._uniform(n_data, cfg.n_quantiles)
        xi = self._uniform(n_data, 1)  # the fraction of the conservative penalty, one per state
        n_ood = samples.ood_actions.shape[-2]
        # Two calls, not one on concatenated rows: activations stay under 32 MB, glibc's largest mmap threshold,
        # above which every update page-faults its buffers in afresh (measured several times slower per element).
        z_data = self._z(self.critic, self.critic_inputs(ctx.now, batch.actions), torch.cat([taus, xi], dim=-1))
        z_ood = self._z(self.critic, self.critic_inputs(ctx.now, samples.ood_actions), xi, repeats=n_ood)
        shape = z_data[..., :-1].shape  # ([S,] E, B, N)
        n_members = shape[members]
        td_loss = n_members * quantile_huber_loss(
            z_data[..., :-1],
            target.unsqueeze(members).expand(*shape[:-1], -1),
            taus.unsqueeze(members).expand(shape),
            cfg.kappa,
            keep=members,
        )
        ood = z_ood[..., 0].unflatten(-1, (n_data, n_ood)) - samples.log_density.unsqueeze(members)
        return td_loss, conservative_penalty(ood, z_data[..., -1], cfg.temperature)

    def actor_score(self, ctx_now: torch.Tensor, actions: torch.Tensor, threshold) -> torch.Tensor:
        taus = self._uniform(actions.shape[-2], self.config.n_quantiles)
        if self.config.objective == "cvar":
            taus = self.config.cvar_alpha * taus  # IQN's CVaR fractions (losses.cvar_fractions)
        z = self._z(self.critic, self.critic_inputs(ctx_now, actions), taus)  # ([S,] E, B, N)
        if self.config.score_order == "mean_then_min":
            return z.mean(-1).amin(self._members)
        z = z.amin(self._members)  # ([S,] B, N)
        return tie_broken_score(z, threshold) if threshold is not None else z.mean(-1)
