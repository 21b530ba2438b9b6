"""The distributional reward transformer of D-RLHF (Eqs. 8-10, Algorithm 1 lines 4-12).

Each refinement round (every ``refine_every`` steps, Algorithm 1 lines 7-9, over all segments at once):

1. sample per-step rewards ``r_t = mu_t + sigma_t eps`` from the model for every unique segment and sum them into
   ``r^0(tau) = sum_t gamma^t r_t``;
2. run ``K`` iterations of the MAP update (Eq. 8) from ``r^0``, with the per-segment prior ``(alpha_tau, beta_tau)``
   from the Beta-prior network (D-RLHF) or ``alpha = beta = 1`` (D-RLHF-Uniform), giving ``r^K(tau)``;
3. fit the model to ``r^K`` (Eq. 9) on mini-batches of segments until the next round.

Choices where the paper is silent or would make the variance collapse:

- ``dist`` in Eq. 9 is the energy score (a sample estimate of the CRPS) between reparameterised model returns and the
  refined returns: ``E|X - Y| - E|X - X'| / 2``. It is a proper scoring rule, so ``sigma`` fits the spread of
  ``r^K`` instead of shrinking to zero as a squared distance would.
- Run to convergence, Eq. 8 forgets its starting point (Theorem 4.1), so ``r^K`` would be one fixed number per
  segment and the fitted spread would vanish. With ``posterior_sampling`` (default) each of ``target_samples``
  refinements solves a perturbed MAP problem ("perturb-and-MAP", a Bayesian bootstrap): every pair's weight is
  multiplied by an Exp(1) draw and the prior pseudo-counts are Gamma draws ``alpha~ ~ Gamma(alpha_tau)``,
  ``beta~ ~ Gamma(beta_tau)`` (so ``alpha~ / (alpha~ + beta~) ~ Beta(alpha_tau, beta_tau)``, a draw of ``phi``
  from the prior). Segments backed by few comparisons, or by comparisons whose labels disagree, then get widely
  spread refined returns, and so a wide learned reward distribution; consistently and often compared ones a
  narrow one. ``posterior_sampling=False`` is the literal deterministic refinement.
- ``pool_identical_segments`` (off by default) makes segments with bit-identical observations, actions and mask one
  item of the MAP update: the same trajectory compared several times, the literal reading of the paper's Section 3
  argument on discrete data, where a deterministic policy repeats its segments exactly. On continuous data segments
  never coincide and it changes nothing. On RiskyGridworld-v0 (layout 1, quick preset, seed 0) it narrows every
  cell's learned spread about threefold and leaves the evaluated policy unchanged (mean violations 3.38 either
  way), so the default keeps one item per (episode, start), as the paper's Eq. 8 is written.
"""

from __future__ import annotations

import dataclasses

import numpy as np
import torch

from drlhf_algos.preferences import PreferenceData, gather_segments, identical_segment_classes
from drlhf_algos.reward._training import run_steps
from drlhf_algos.reward.beta_prior import BetaPriorConfig, BetaPriorModel, fit_beta_prior, prior_concentrations
from drlhf_algos.reward.map_update import comparisons_from_labels, map_log_strengths
from drlhf_algos.reward.models import GaussianRewardModel, segment_returns
from drlhf_algos.reward.networks import MLPConfig, TransformerConfig

__all__ = ["DistributionalConfig", "energy_score", "fit_distributional", "refined_returns"]


@dataclasses.dataclass(frozen=True)
class DistributionalConfig:
    """D-RLHF's generative reward model and its MAP-refined training."""

    network: MLPConfig | TransformerConfig = TransformerConfig()
    """Reward network giving (mu_t, sigma_t) per step (the paper: a causal transformer, Eq. 10)."""
    prior: str = "beta"
    """"beta": learned informative prior (D-RLHF); "uniform": alpha = beta = 1 (D-RLHF-Uniform)."""
    beta_prior: BetaPriorConfig = BetaPriorConfig()
    """Training of the Beta-prior network when ``prior == "beta"``."""
    steps: int = 5000
    """Optimiser steps of the reward model."""
    batch_size: int = 64
    """Segments per step."""
    learning_rate: float = 1e-4
    """Adam learning rate."""
    weight_decay: float = 1e-4
    """AdamW weight decay."""
    discount: float = 1.0
    """gamma of the segment return (Algorithm 1 line 7); 1 = plain sum."""
    min_std: float = 1e-3
    """Floor of sigma_t."""
    map_iterations: int = 100
    """K, the most Eq. 8 iterations per refinement."""
    map_tolerance: float = 1e-6
    """Stop a refinement early once no log-strength moves more than this."""
    refine_every: int = 50
    """Optimiser steps between refinement rounds."""
    target_samples: int = 16
    """Refined returns per segment and round (perturbed MAP draws when posterior_sampling)."""
    posterior_sampling: bool = True
    """Perturb-and-MAP refinement (see module docstring); False = deterministic Eq. 8."""
    model_samples: int = 2
    """Reparameterised model returns per segment in the energy score (>= 2)."""
    pool_identical_segments: bool = False
    """Identical segments are one MAP item (see module docstring); False = one item per (episode, start)."""

    def __post_init__(self):
        if self.prior not in ("beta", "uniform"):
            raise ValueError(f"prior: expected 'beta' or 'uniform', got {self.prior!r}")
        if self.model_samples < 2:
            raise ValueError(f"model_samples: need >= 2 for the energy score, got {self.model_samples}")


def energy_score(model_returns: torch.Tensor, targets: torch.Tensor) -> torch.Tensor:
    """Mean over segments of ``E|X - Y| - E|X - X'| / 2``; model_returns (m, B), targets (S, B)."""
    spread_to_target = (model_returns.unsqueeze(1) - targets.unsqueeze(0)).abs().mean((0, 1))
    m = model_returns.shape[0]
    pairwise = (model_returns.unsqueeze(1) - model_returns.unsqueeze(0)).abs().sum((0, 1)) / (m * (m - 1))
    return (spread_to_target - 0.5 * pairwise).mean()


@torch.no_grad()
def _sampled_returns(model: GaussianRewardModel, data: PreferenceData, batch_size: int = 256) -> np.ndarray:
    num_items = data.segments.episodes.shape[0]
    out = []
    for begin in range(0, num_items, batch_size):
        seg = gather_segments(data, np.arange(begin, min(begin + batch_size, num_items)))
        rewards = model.sample(seg.observations, seg.actions, 1)[0]
        out.append(segment_returns(rewards, seg.mask, model.config.discount).double().numpy())
    return np.concatenate(out)


def refined_returns(
    data, alpha, beta, init, config: DistributionalConfig, rng: np.random.Generator, classes=None
) -> np.ndarray:
    """(target_samples, S) refined segment returns r^K from starting returns ``init`` (S,).

    ``classes``, a pair ``(index, n)`` from :func:`identical_segment_classes`, makes each class one MAP item; its
    members are identical, so they share alpha and beta (the first member's are taken) and start from their mean.
    """
    pair_items = data.segments.pair_items
    if classes is None:
        index, n = np.arange(init.shape[0]), init.shape[0]
    else:
        index, n = classes
    first = np.zeros(n, np.int64)
    first[index[::-1]] = np.arange(index.size)[::-1]  # first member of each class
    alpha, beta = np.asarray(alpha)[first], np.asarray(beta)[first]
    start = np.bincount(index, init, n) / np.bincount(index, minlength=n)
    pair_items = index[pair_items]
    distinct = pair_items[:, 0] != pair_items[:, 1]  # a segment compared with itself carries no information
    pair_items, labels = pair_items[distinct], data.labels[distinct]
    winners, losers, weights = comparisons_from_labels(pair_items[:, 0], pair_items[:, 1], labels)
    out = np.empty((config.target_samples, n))
    for s in range(config.target_samples):
        w, a, b = weights, alpha, beta
        if config.posterior_sampling:
            w = weights * np.tile(rng.exponential(size=labels.size), 2)  # one draw per pair, both sides
            a = np.maximum(rng.gamma(alpha), 1e-12)
            b = np.maximum(rng.gamma(beta), 1e-12)
        out[s] = map_log_strengths(
            winners,
            losers,
            w,
            a,
            b,
            num_items=n,
            init=start,
            tol=config.map_tolerance,
            max_iterations=config.map_iterations,
        ).log_strengths
    return out[:, index]


def fit_distributional(
    data: PreferenceData,
    config: DistributionalConfig = DistributionalConfig(),
    seed: int = 0,
    prior_model: BetaPriorModel | None = None,
) -> GaussianRewardModel:
    """Algorithm 1 lines 4-12: fit the Beta prior (unless given or uniform), then the distributional reward model.

    The returned model carries ``prior_alpha``, ``prior_beta`` (per unique segment of ``data``) and ``losses``.
    """
    if data.num_pairs == 0:
        raise ValueError("data has no preference pairs")
    num_items = data.segments.episodes.shape[0]
    if config.prior == "beta":
        prior_model = prior_model or fit_beta_prior(data, config.beta_prior, seed)
        alpha, beta = prior_concentrations(prior_model, data)
    else:
        alpha, beta = np.ones(num_items), np.ones(num_items)
    torch.manual_seed(seed)
    model = GaussianRewardModel(config, data.obs_dim, data.act_dim, data.segment_length)
    rng = np.random.default_rng(seed)
    classes = identical_segment_classes(data) if config.pool_identical_segments else None
    state = {}

    def loss_fn(step):
        if step % config.refine_every == 0:
            init = _sampled_returns(model.eval(), data)
            model.train()
            state["targets"] = torch.from_numpy(
                refined_returns(data, alpha, beta, init, config, rng, classes).astype(np.float32)
            )
        items = rng.choice(num_items, size=min(config.batch_size, num_items), replace=False)
        seg = gather_segments(data, items)
        rewards = model.sample(seg.observations, seg.actions, config.model_samples)  # (m, B, T) reparameterised
        returns = segment_returns(rewards, seg.mask, config.discount)
        return energy_score(returns, state["targets"][:, items])

    model.train()
    model.losses = run_steps(model.parameters(), loss_fn, config.steps, config.learning_rate, config.weight_decay)
    model.prior_alpha, model.prior_beta = alpha, beta
    return model.eval()
