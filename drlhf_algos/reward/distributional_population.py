"""Seed populations of D-RLHF's reward learners: the Beta prior (Eq. 6) and the distributional model with its MAP
refinement (Algorithm 1), S seeds fitted as one batched computation (:mod:`drlhf_algos.reward.population`).

The networks of all seeds run together; what is per seed stays per seed and in its lone order: the pair and segment
samplers, the numpy generator of the batches and of the perturb-and-MAP draws, the torch stream of the model's reward
draws, the per-step ``rsample`` seeds of the ELBo. The MAP refinements themselves (numpy) run seed after seed.
"""

from __future__ import annotations

import math

import numpy as np
import torch
from torch.nn import functional as F

from drlhf_algos._device import resolve_device
from drlhf_algos.preferences import PairSampler, PreferenceData, gather_segments
from drlhf_algos.reward._training import reseed
from drlhf_algos.reward.beta_prior import (
    LOG_CONCENTRATION_RANGE,
    BetaPriorConfig,
    BetaPriorModel,
    beta_elbo,
    prior_concentrations,
)
from drlhf_algos.reward.distributional import (
    DistributionalConfig,
    _batch_sampler,
    _posterior_step_spread,
    energy_score,
    fit_distributional,
    refined_returns,
)
from drlhf_algos.reward.grouped import grouped_forward
from drlhf_algos.reward.items import map_items
from drlhf_algos.reward.models import GaussianRewardModel, segment_returns
from drlhf_algos.reward.population import (
    SeedStreams,
    batchable,
    population_steps,
    stack_networks,
    stacked_segments,
    unstack_into,
)
from drlhf_algos.reward.scoring import gaussian_crps, gaussian_nll, precondition_spread, return_moments

__all__ = ["fit_beta_prior_population", "fit_distributional_population"]


def _appearances(data: PreferenceData, items) -> np.ndarray:
    index, n = items
    return np.bincount(index[data.segments.pair_items.reshape(-1)], minlength=n)[index]


def fit_beta_prior_population(data: PreferenceData, config: BetaPriorConfig, seeds: list[int], items, device="cpu"):
    """:func:`~drlhf_algos.reward.beta_prior.fit_beta_prior` of every seed (with ``items``), as one population."""
    models, device = [], torch.device(device)
    for seed in seeds:
        torch.manual_seed(seed)
        models.append(BetaPriorModel(config, data.obs_dim, data.act_dim, data.segment_length).to(device))
    samplers = [PairSampler(data, config.batch_size, seed) for seed in seeds]
    params = stack_networks([m.network for m in models])
    pair_items, appearances = data.segments.pair_items, _appearances(data, items)

    def loss_fn(step):
        rows = [s.sample_rows() for s in samplers]
        segments = [pair_items[r].T.reshape(-1) for r in rows]  # first segments, then second segments
        obs, act, mask = stacked_segments([gather_segments(data, s) for s in segments], device)
        out = grouped_forward(params, config.network, obs, act, training=True)  # (S, 2B, T, 2)
        weights = mask.unsqueeze(-1).to(out.dtype)
        pooled = (out * weights).sum(2) / weights.sum(2).clamp_min(1.0)
        conc = torch.exp(pooled.clamp(*LOG_CONCENTRATION_RANGE)) + config.min_concentration
        losses = []
        for s, seed in enumerate(seeds):
            label = torch.from_numpy(data.labels[rows[s]].astype(np.float32)).to(device)
            wins = torch.cat([label, 1 - label])
            kl_weight = torch.from_numpy(1.0 / appearances[segments[s]].astype(np.float32)).to(device)
            reseed(seed + step, device)  # the lone fit's rsample noise of this step
            elbo = beta_elbo(conc[s, :, 0], conc[s, :, 1], wins, 1 - wins, kl_weight, config.alpha0, config.beta0,
                             config.elbo_samples)  # fmt: skip
            losses.append(-elbo.sum() / len(rows[s]))
        return torch.stack(losses)

    losses = population_steps(params, len(seeds), loss_fn, config.steps, config.learning_rate, config.weight_decay)
    unstack_into(params, [m.network for m in models])
    for model, seed_losses in zip(models, losses, strict=True):
        model.losses = seed_losses
    return [m.cpu().eval() for m in models]


def _moments(out: torch.Tensor, scales: torch.Tensor, config: DistributionalConfig):
    """Per-step (mean, std) (S, B, T) of :class:`GaussianRewardModel` from the stacked outputs (S, B, T, 2)."""
    if config.loss != "energy":
        std = scales.view(-1, 1, 1) * F.softplus(out[..., 1]) / math.log(2.0) + config.min_std
    else:
        std = F.softplus(out[..., 1]) + config.min_std
    return out[..., 0], std


class _Population:
    """The per-seed state of the distributional fits (models, generators, streams, targets) and their refinement."""

    def __init__(self, data, config: DistributionalConfig, seeds, priors, items, device: torch.device):
        self.data, self.config, self.priors, self.items, self.device = data, config, priors, items, device
        self.models, self.streams = [], SeedStreams(device)
        for seed in seeds:
            torch.manual_seed(seed)
            model = GaussianRewardModel(config, data.obs_dim, data.act_dim, data.segment_length)
            self.models.append(model.to(device))
            self.streams.start()
        self.params = stack_networks([m.network for m in self.models])
        self.scales = torch.ones(len(seeds), device=device)
        self.rngs = [np.random.default_rng(seed) for seed in seeds]
        num_segments = data.segments.episodes.shape[0]
        self.draws = [_batch_sampler(items, num_segments, config, rng) for rng in self.rngs]
        self.targets: list[torch.Tensor | None] = [None] * len(seeds)

    @torch.no_grad()
    def _sampled_returns(self, batch_size: int = 256) -> list[np.ndarray]:
        """One draw per seed of every segment's return (:func:`~drlhf_algos.reward.distributional.sampled_returns`)."""
        data, n = self.data, len(self.models)
        chunks = [[] for _ in range(n)]
        num_segments = data.segments.episodes.shape[0]
        for begin in range(0, num_segments, batch_size):
            seg = gather_segments(data, np.arange(begin, min(begin + batch_size, num_segments)))
            obs, act = (x.to(self.device).expand(n, *x.shape) for x in (seg.observations, seg.actions))
            mean, std = _moments(grouped_forward(self.params, self.config.network, obs, act, False), self.scales,
                                 self.config)  # fmt: skip
            for s in range(n):
                with self.streams.of(s):
                    eps = torch.randn((1, *mean[s].shape), dtype=mean.dtype, device=self.device)
                rewards = (mean[s] + std[s] * eps)[0]
                returns = segment_returns(rewards, seg.mask.to(self.device), self.config.discount)
                chunks[s].append(returns.double().cpu().numpy())
        return [np.concatenate(c) for c in chunks]

    def refine(self) -> None:
        config = self.config
        draws = config.target_samples if config.literal_refinement else 1
        inits = [self._sampled_returns() for _ in range(draws)]
        for s, (alpha, beta) in enumerate(self.priors):
            init = np.stack([inits[d][s] for d in range(draws)])
            refined = refined_returns(self.data, alpha, beta, init, config, self.rngs[s], self.items)
            self.targets[s] = torch.from_numpy(refined.astype(np.float32)).to(self.device)

    def loss(self, step: int) -> torch.Tensor:
        config = self.config
        if step % config.refine_every == 0 and (step > 0 or config.loss == "energy"):
            self.refine()
        batches = [draw() for draw in self.draws]
        segs = [gather_segments(self.data, b) for b in batches]
        obs, act, mask = stacked_segments(segs, self.device)
        mean, std = _moments(grouped_forward(self.params, config.network, obs, act, True), self.scales, config)
        losses = []
        for s, batch in enumerate(batches):
            targets = self.targets[s][:, batch]
            if config.loss == "energy":
                with self.streams.of(s):
                    eps = torch.randn((config.model_samples, *mean[s].shape), dtype=mean.dtype, device=self.device)
                returns = segment_returns(mean[s] + std[s] * eps, mask[s], config.discount)
                losses.append(energy_score(returns, targets))
                continue
            m, sd = return_moments(mean[s], std[s], mask[s], config.discount)
            sd = precondition_spread(sd) if config.precondition_sigma else sd
            losses.append((gaussian_crps if config.loss == "crps" else gaussian_nll)(m, sd, targets))
        return torch.stack(losses)


def fit_distributional_population(data: PreferenceData, config: DistributionalConfig, seeds: list[int]):
    """:func:`~drlhf_algos.reward.distributional.fit_distributional` of every seed, as one population: the Beta
    priors of all seeds first, then the distributional models."""
    if data.num_pairs == 0:
        raise ValueError("data has no preference pairs")
    if not (batchable(config.network) and (config.prior == "uniform" or batchable(config.beta_prior.network))):
        return [fit_distributional(data, config, seed) for seed in seeds]
    device = resolve_device(config.device, "reward.device")
    num_segments = data.segments.episodes.shape[0]
    items = map_items(data, config.itemisation, config.item_radius)
    if config.prior == "beta":
        prior_models = fit_beta_prior_population(data, config.beta_prior, seeds, items, device)
        priors = [prior_concentrations(m, data) for m in prior_models]
    else:
        priors = [(np.ones(num_segments), np.ones(num_segments)) for _ in seeds]
    population = _Population(data, config, seeds, priors, items, device)
    if config.loss != "energy":
        population.refine()
        for s, targets in enumerate(population.targets):
            population.scales[s] = config.sigma_init or _posterior_step_spread(targets, data, config.discount)
    losses = population_steps(
        population.params, len(seeds), population.loss, config.steps, config.learning_rate, config.weight_decay
    )
    unstack_into(population.params, [m.network for m in population.models])
    for s, model in enumerate(population.models):
        if config.loss != "energy":
            model.sigma_scale.fill_(float(population.scales[s]))
        model.losses = losses[s]
        model.prior_alpha, model.prior_beta, model.items = *priors[s], items
    return [m.cpu().eval() for m in population.models]
