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

import torch

from .actor_critic import Contexts, ContinuousActorCritic, PolicySamples
from .config import CODACConfig
from .data import TransitionBatch
from .losses import conservative_penalty, cvar_fractions, quantile_huber_loss
from .networks import QuantileEnsemble, TanhGaussianActor
from .static_cvar import ThresholdScaler, tie_broken_score


class CODAC(ContinuousActorCritic):
    """Quantile twin critics + tanh-Gaussian actor; ``threshold_range`` is required for ``static_cvar``."""

    def __init__(
        self,
        obs_dim: int,
        act_dim: int,
        action_low,
        action_high,
        config: CODACConfig,
        seed: int = 0,
        threshold_range: tuple[float, float] | None = None,
        device: str | torch.device = "cpu",
    ):
        static = config.objective == "static_cvar"
        threshold_range = threshold_range or config.threshold_range
        if static and threshold_range is None:
            raise ValueError("threshold_range is required for objective='static_cvar' (see threshold_range_from_data)")
        ctx_dim = obs_dim + int(static)
        with torch.random.fork_rng():
            torch.manual_seed(seed)
            critic = QuantileEnsemble(
                config.n_critics, ctx_dim + act_dim, 1, config.hidden, config.layer_norm, config.bf16_matmuls
            )
            actor = TanhGaussianActor(
                ctx_dim, act_dim, config.hidden, list(action_low), list(action_high), config.bf16_matmuls
            )
        super().__init__(critic, actor, config, ThresholdScaler(*threshold_range) if static else None, device)

    def critic_losses(self, batch: TransitionBatch, ctx: Contexts, samples: PolicySamples):
        cfg, n_data = self.config, batch.rewards.shape[0]
        with torch.no_grad():
            target_taus = torch.rand(n_data, cfg.n_target_quantiles, device=self.device)
            next_z = self.target_critic(self.critic_inputs(ctx.next, samples.next_action), target_taus)  # (E, B, M)
            not_done = (1 - batch.terminals).unsqueeze(-1)
            target = batch.rewards.unsqueeze(-1) + cfg.gamma * not_done * self._soft_target(next_z, samples)
        taus = torch.rand(n_data, cfg.n_quantiles, device=self.device)
        xi = torch.rand(n_data, 1, device=self.device)  # the fraction of the conservative penalty, one per state
        n_ood = samples.ood_actions.shape[1]
        # Two calls, not one on concatenated rows: activations stay under 32 MB, glibc's largest mmap threshold,
        # above which every update page-faults its buffers in afresh (measured several times slower per element).
        z_data = self.critic(self.critic_inputs(ctx.now, batch.actions), torch.cat([taus, xi], dim=1))  # (E, B, N+1)
        z_ood = self.critic(self.critic_inputs(ctx.now, samples.ood_actions), xi.repeat_interleave(n_ood, dim=0))
        members = z_data.shape[0]
        td_loss = members * quantile_huber_loss(
            z_data[..., :-1], target.expand(members, -1, -1), taus.expand(members, -1, -1), cfg.kappa
        )
        ood = z_ood.view(members, n_data, n_ood) - samples.log_density
        return td_loss, conservative_penalty(ood, z_data[..., -1], cfg.temperature)

    def actor_score(self, ctx_now: torch.Tensor, actions: torch.Tensor, threshold) -> torch.Tensor:
        shape = (actions.shape[0], self.config.n_quantiles)
        if self.config.objective == "cvar":
            taus = cvar_fractions(shape, self.config.cvar_alpha, self.device)
        else:
            taus = torch.rand(shape, device=self.device)
        z = self.critic(self.critic_inputs(ctx_now, actions), taus)  # (E, B, N)
        if self.config.score_order == "mean_then_min":
            return z.mean(-1).amin(0)
        z = z.amin(0)  # (B, N)
        return tie_broken_score(z, threshold) if threshold is not None else z.mean(-1)
