"""The distributional reward transformer of D-RLHF (Eqs. 8-10, Algorithm 1 lines 4-12).

Each refinement round (every ``refine_every`` steps, Algorithm 1 lines 7-9, over all segments at once):

1. sample per-step rewards ``r_t = mu_t + sigma_t eps`` from the model for every unique segment and sum them into
   ``r^0(tau) = sum_t gamma^t r_t``;
2. run ``K`` iterations of the MAP update (Eq. 8) from ``r^0``, with the per-segment prior ``(alpha_tau, beta_tau)``
   from the Beta-prior network (D-RLHF) or ``alpha = beta = 1`` (D-RLHF-Uniform), giving ``r^K(tau)``;
3. fit the model to ``r^K`` (Eq. 9) on mini-batches of segments until the next round.

Choices where the paper is silent or would make the variance collapse:

- ``dist`` in Eq. 9 is a proper scoring rule (``loss``), so ``sigma`` fits the spread of ``r^K`` instead of shrinking
  to zero as a squared distance would. ``"energy"`` is the paper's reading: the energy score between ``model_samples``
  reparameterised model returns and the refined returns, ``E|X - Y| - E|X - X'| / 2``, a noisy sample estimate of the
  CRPS, with ``sigma_t = softplus(raw) + min_std``. ``"crps"`` and ``"nll"`` score the model's Gaussian segment return
  in closed form (:mod:`drlhf_algos.reward.scoring`); they start ``sigma_t`` at ``sigma_init`` (by default the
  median spread of the first refinement's draws, per step) and precondition its gradient
  (:func:`~drlhf_algos.reward.scoring.precondition_spread`). With the energy score sigma starts far above the
  posterior's spread, its gradient is small and noisy, and at a few hundred steps it has learnt one constant; the
  closed forms follow the evidence (``results/reward-sigma/``). ``loss="energy"`` reproduces the earlier fits exactly.
- **Perturb-and-MAP is a re-interpretation of Algorithm 1's refinement, not the algorithm as printed.** Printed,
  line 9 runs ``K`` deterministic Eq. 8 iterations from one model sample ``r^0``; Eq. 8 is a contraction towards the
  unique MAP (Theorem 4.1), so ``r^K`` forgets ``r^0`` and the fitted spread vanishes (measured on
  ``risky/gridworld/layout1-v1``: the spread across starts falls below 0.02 within 5 iterations, see
  ``results/reward-mechanism/``). With ``posterior_sampling`` (default) each of ``target_samples`` refinements instead
  solves a perturbed MAP problem ("perturb-and-MAP", a Bayesian bootstrap): every pair's weight is
  multiplied by an Exp(1) draw and the prior pseudo-counts are Gamma draws ``alpha~ ~ Gamma(alpha_tau)``,
  ``beta~ ~ Gamma(beta_tau)`` (so ``alpha~ / (alpha~ + beta~) ~ Beta(alpha_tau, beta_tau)``, a draw of ``phi``
  from the prior). Items backed by few comparisons, or by comparisons whose labels disagree, then get widely
  spread refined returns, and so a wide learned reward distribution; consistently and often compared ones a
  narrow one. ``posterior_sampling=False`` solves the unperturbed MAP (one number per item);
  ``literal_refinement=True`` is the printed line 9: ``map_iterations`` plain Eq. 8 steps
  (:func:`~drlhf_algos.reward.map_update.eq8_iterations`) from each of ``target_samples`` fresh model samples.
- **Items** (``itemisation``, :mod:`drlhf_algos.reward.items`): by default identical segments are one MAP item on
  discrete data (``"content"``: one trajectory compared many times, the paper's Section 3 argument) and segments
  within ``item_radius`` (standardised RMS distance) are one item on continuous data (``"radius"``);
  ``"segment"`` is one item per (episode, start). An item's members share the prior of its first member.
- **Centring** (``centre_draws``, default on): each refined draw is shifted to ``sum_items r = 0``, Theorem 4.1's
  normalisation (geometric-mean strength 1). The likelihood is blind to a common shift of a connected set of items
  and the perturbed priors pin it at a random level each draw; without centring that common shift adds to every
  item's spread alike. (At the quick budget it changes the learned reward little: ``results/reward-mechanism/``.)
"""

from __future__ import annotations

import dataclasses

import numpy as np
import torch

from drlhf_algos._device import check_device, resolve_device
from drlhf_algos.config import added_field
from drlhf_algos.preferences import PreferenceData, gather_segments
from drlhf_algos.reward._training import run_steps
from drlhf_algos.reward.beta_prior import BetaPriorConfig, BetaPriorModel, fit_beta_prior, prior_concentrations
from drlhf_algos.reward.items import ITEMISATIONS, map_items
from drlhf_algos.reward.map_update import comparisons_from_labels, eq8_iterations, map_log_strengths
from drlhf_algos.reward.models import GaussianRewardModel, model_device, segment_returns
from drlhf_algos.reward.networks import MLPConfig, TransformerConfig
from drlhf_algos.reward.scoring import gaussian_crps, gaussian_nll, precondition_spread, return_moments

__all__ = [
    "LOSSES",
    "DistributionalConfig",
    "energy_score",
    "fit_distributional",
    "item_problem",
    "refined_returns",
    "sampled_returns",
]

LOSSES = ("energy", "crps", "nll")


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
    literal_refinement: bool = False
    """Algorithm 1 line 9 as printed: ``map_iterations`` plain Eq. 8 steps from each model sample, no perturbation."""
    itemisation: str = "auto"
    """MAP items: "auto", "content", "radius" or "segment" (:mod:`drlhf_algos.reward.items`)."""
    item_radius: float = 0.1
    """Standardised RMS distance within which segments are one item (``itemisation == "radius"``)."""
    centre_draws: bool = True
    """Shift each refined draw to sum 0 over the items (Theorem 4.1's normalisation)."""
    loss: str = "energy"
    """Eq. 9's scoring rule: "energy" (the paper's sampled energy score), "crps" or "nll" (closed form on the segment
    return). The presets use "crps": at 2000 steps its sigma follows the posterior's spread, while the energy score's
    stays near one constant (``results/reward-sigma/``)."""
    sigma_init: float | None = None
    """Per-step sigma at the start ("crps"/"nll"); None: the median std of the first refinement's draws per segment,
    divided by sqrt(sum_t gamma^(2t)) (the posterior's own spread)."""
    precondition_sigma: bool = True
    """Divide the gradient of log sigma by sigma ("crps"/"nll"), so mean and spread learn at one pace."""
    item_fraction: float = 0.0
    """Share of each batch drawn item by item (items uniformly, then one member), so a trajectory compared once
    weighs as much as one compared a hundred times; the rest are segments drawn uniformly (Eq. 9's sum)."""
    device: str = added_field("cpu")
    """Where the model and its Beta prior are fitted: ``"cpu"``, ``"cuda"`` or ``"auto"`` (CUDA where torch sees a
    device); the fitted models are returned on the CPU. Another device rounds and draws differently, so fits are
    reproducible per device."""

    def __post_init__(self):
        if self.prior not in ("beta", "uniform"):
            raise ValueError(f"prior: expected 'beta' or 'uniform', got {self.prior!r}")
        if self.itemisation not in ITEMISATIONS:
            raise ValueError(f"itemisation: expected one of {ITEMISATIONS}, got {self.itemisation!r}")
        if self.model_samples < 2:
            raise ValueError(f"model_samples: need >= 2 for the energy score, got {self.model_samples}")
        if self.loss not in LOSSES:
            raise ValueError(f"loss: expected one of {LOSSES}, got {self.loss!r}")
        if not 0.0 <= self.item_fraction <= 1.0:
            raise ValueError(f"item_fraction: expected a number in [0, 1], got {self.item_fraction!r}")
        check_device(self.device, "reward.device")
        if self.sigma_init is not None and not self.sigma_init > 0:
            raise ValueError(f"sigma_init: expected a positive number or None, got {self.sigma_init!r}")


def energy_score(model_returns: torch.Tensor, targets: torch.Tensor) -> torch.Tensor:
    """Mean over segments of ``E|X - Y| - E|X - X'| / 2``; model_returns (m, B), targets (S, B)."""
    spread_to_target = (model_returns.unsqueeze(1) - targets.unsqueeze(0)).abs().mean((0, 1))
    m = model_returns.shape[0]
    pairwise = (model_returns.unsqueeze(1) - model_returns.unsqueeze(0)).abs().sum((0, 1)) / (m * (m - 1))
    return (spread_to_target - 0.5 * pairwise).mean()


@torch.no_grad()
def sampled_returns(model: GaussianRewardModel, data: PreferenceData, batch_size: int = 256) -> np.ndarray:
    """One draw of every segment's discounted return under ``model`` (the MAP refinement's starting point)."""
    num_items, device = data.segments.episodes.shape[0], model_device(model)
    out = []
    for begin in range(0, num_items, batch_size):
        seg = gather_segments(data, np.arange(begin, min(begin + batch_size, num_items)))
        rewards = model.sample(seg.observations.to(device), seg.actions.to(device), 1)[0]
        out.append(segment_returns(rewards, seg.mask.to(device), model.config.discount).double().cpu().numpy())
    return np.concatenate(out)


def _batch_sampler(items, num_items: int, config: DistributionalConfig, rng: np.random.Generator):
    """A function drawing one batch of unique-segment indices: ``item_fraction`` of it item by item (items
    uniformly, then one member uniformly), the rest segments uniformly without replacement."""
    index, n = items
    members, first_member = np.argsort(index, kind="stable"), np.searchsorted(np.sort(index), np.arange(n))
    sizes = np.diff(np.append(first_member, num_items))

    def draw() -> np.ndarray:
        by_item = min(round(config.item_fraction * config.batch_size), n)
        if by_item == 0:
            return rng.choice(num_items, size=min(config.batch_size, num_items), replace=False)
        picked = rng.choice(n, size=by_item, replace=False)
        picked = members[first_member[picked] + (rng.random(by_item) * sizes[picked]).astype(np.int64)]
        rest = rng.choice(num_items, size=min(config.batch_size - by_item, num_items), replace=False)
        return np.concatenate([picked, rest])

    return draw


def _posterior_step_spread(targets: torch.Tensor, data: PreferenceData, discount: float) -> float:
    """Median over segments of the std of their refined draws (S, num_segments), per step: the spread divided by
    sqrt(sum_t gamma^(2t)) over the segment's steps (its return's std if every step had that std)."""
    lengths = np.minimum(data.episode_lengths[data.segments.episodes] - data.segments.starts, data.segment_length)
    steps = np.array([np.sum(discount ** (2 * np.arange(n))) for n in range(data.segment_length + 1)])[lengths]
    return float(np.median(targets.double().std(0).numpy() / np.sqrt(steps)))


def item_problem(data, alpha, beta, index, n):
    """Per-item prior (first member's) and the weighted comparisons between distinct items."""
    first = np.zeros(n, np.int64)
    first[index[::-1]] = np.arange(index.size)[::-1]  # first member of each item
    pair_items = index[data.segments.pair_items]
    distinct = pair_items[:, 0] != pair_items[:, 1]  # an item compared with itself carries no information
    comparisons = comparisons_from_labels(pair_items[distinct, 0], pair_items[distinct, 1], data.labels[distinct])
    return np.asarray(alpha)[first], np.asarray(beta)[first], comparisons, int(distinct.sum())


def refined_returns(
    data, alpha, beta, init, config: DistributionalConfig, rng: np.random.Generator, items=None
) -> np.ndarray:
    """(target_samples, S) refined segment returns r^K from starting returns ``init``, (S,) or (target_samples, S).

    ``items``, a pair ``(index, n)`` from :func:`~drlhf_algos.reward.items.map_items`, makes each item one unknown of
    the MAP update; its members share alpha and beta (the first member's) and start from their mean. Default: one
    item per unique segment.
    """
    init = np.asarray(init, dtype=np.float64)
    index, n = (np.arange(init.shape[-1]), init.shape[-1]) if items is None else items
    alpha, beta, (winners, losers, weights), num_pairs = item_problem(data, alpha, beta, index, n)
    starts = np.broadcast_to(init, (config.target_samples, init.shape[-1]))
    starts = np.stack([np.bincount(index, row, n) / np.bincount(index, minlength=n) for row in starts])
    if config.literal_refinement:
        out = eq8_iterations(winners, losers, weights, alpha, beta, starts, config.map_iterations, num_items=n)
    else:
        out = np.empty((config.target_samples, n))
        for s in range(config.target_samples):
            w, a, b = weights, alpha, beta
            if config.posterior_sampling:
                w = weights * np.tile(rng.exponential(size=num_pairs), 2)  # one draw per pair, both sides
                a = np.maximum(rng.gamma(alpha), 1e-12)
                b = np.maximum(rng.gamma(beta), 1e-12)
            solve = dict(num_items=n, init=starts[s], tol=config.map_tolerance, max_iterations=config.map_iterations)
            out[s] = map_log_strengths(winners, losers, w, a, b, **solve).log_strengths
    if config.centre_draws:
        out -= out.mean(axis=1, keepdims=True)
    return out[:, index]


def fit_distributional(
    data: PreferenceData,
    config: DistributionalConfig = DistributionalConfig(),
    seed: int = 0,
    prior_model: BetaPriorModel | None = None,
) -> GaussianRewardModel:
    """Algorithm 1 lines 4-12: fit the Beta prior (unless given or uniform), then the distributional reward model.

    The returned model carries ``prior_alpha``, ``prior_beta`` (per unique segment of ``data``), ``items`` (the
    ``(index, n)`` itemisation used) and ``losses``.
    """
    if data.num_pairs == 0:
        raise ValueError("data has no preference pairs")
    device = resolve_device(config.device, "reward.device")
    num_items = data.segments.episodes.shape[0]
    items = map_items(data, config.itemisation, config.item_radius)
    if config.prior == "beta":
        prior_model = prior_model or fit_beta_prior(data, config.beta_prior, seed, items, device)
        alpha, beta = prior_concentrations(prior_model, data)
    else:
        alpha, beta = np.ones(num_items), np.ones(num_items)
    torch.manual_seed(seed)
    model = GaussianRewardModel(config, data.obs_dim, data.act_dim, data.segment_length).to(device)
    rng = np.random.default_rng(seed)
    state = {}

    draw_batch = _batch_sampler(items, num_items, config, rng)

    def refine():
        draws = config.target_samples if config.literal_refinement else 1
        init = np.stack([sampled_returns(model.eval(), data) for _ in range(draws)])
        model.train()
        state["targets"] = torch.from_numpy(
            refined_returns(data, alpha, beta, init, config, rng, items).astype(np.float32)
        ).to(device)

    if config.loss != "energy":
        refine()
        model.sigma_scale.fill_(config.sigma_init or _posterior_step_spread(state["targets"], data, config.discount))

    def loss_fn(step):
        if step % config.refine_every == 0 and (step > 0 or config.loss == "energy"):
            refine()
        batch = draw_batch()
        seg = gather_segments(data, batch)
        obs, act, mask = seg.observations.to(device), seg.actions.to(device), seg.mask.to(device)
        targets = state["targets"][:, batch]
        if config.loss == "energy":
            rewards = model.sample(obs, act, config.model_samples)  # (m, B, T) reparameterised
            return energy_score(segment_returns(rewards, mask, config.discount), targets)
        mean, std = return_moments(*model.predict(obs, act), mask, config.discount)
        std = precondition_spread(std) if config.precondition_sigma else std
        return (gaussian_crps if config.loss == "crps" else gaussian_nll)(mean, std, targets)

    model.train()
    model.losses = run_steps(model.parameters(), loss_fn, config.steps, config.learning_rate, config.weight_decay)
    model.prior_alpha, model.prior_beta, model.items = alpha, beta, items
    return model.cpu().eval()
