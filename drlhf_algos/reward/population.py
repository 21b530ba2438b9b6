"""Seed populations of the reward learners: the reward models of S seeds fitted as one batched computation.

Each seed's networks are built as in its lone fit (``torch.manual_seed(seed)`` first), their parameters stacked along
a leading axis (``torch.func.stack_module_state``) and run together (:mod:`drlhf_algos.reward.grouped`).
Each seed keeps its own samplers, numpy generators and torch random stream (:class:`SeedStreams`), and the loss is the
sum of the seeds' own losses, so each seed's gradient, its gradient clipping (by its own norm) and its AdamW step are
those of its lone fit: a seed's fitted model equals its lone fit up to float rounding (the grouped kernels add in
another order). Dropout draws cannot be split per seed, so a network with dropout is fitted seed by seed.
"""

from __future__ import annotations

from collections.abc import Callable, Iterator
from contextlib import contextmanager

import numpy as np
import torch
from torch.func import stack_module_state
from torch.nn import functional as F

from drlhf_algos._device import resolve_device
from drlhf_algos.preferences import PairSampler, PreferenceData, gather_windows
from drlhf_algos.reward._training import child_seeds
from drlhf_algos.reward.bradley_terry import BradleyTerryConfig, fit_bradley_terry
from drlhf_algos.reward.ensemble import EnsembleConfig, EnsembleRewardModel, fit_ensemble
from drlhf_algos.reward.grouped import grouped_forward
from drlhf_algos.reward.models import PointRewardModel, segment_returns
from drlhf_algos.reward.networks import MLPConfig

__all__ = [
    "SeedStreams",
    "batchable",
    "fit_bradley_terry_population",
    "fit_ensemble_population",
    "population_steps",
    "stack_networks",
    "stacked_segments",
    "unstack_into",
]


def batchable(network_config) -> bool:
    """Whether a population of this network can train as one computation: no dropout draws in training."""
    return isinstance(network_config, MLPConfig) or network_config.dropout == 0.0


class SeedStreams:
    """One torch global random stream per seed: inside ``with streams.of(s)`` the global generator of ``device``
    continues seed ``s``'s stream where it left off, as in that seed's lone fit."""

    def __init__(self, device: torch.device | str = "cpu"):
        self._states: list[torch.Tensor] = []
        cuda = torch.device(device).type == "cuda"
        self._get = torch.cuda.get_rng_state if cuda else torch.get_rng_state
        self._set = torch.cuda.set_rng_state if cuda else torch.set_rng_state

    def start(self) -> int:
        """Record the current global state as a new seed's stream; returns its index."""
        self._states.append(self._get())
        return len(self._states) - 1

    @contextmanager
    def of(self, s: int) -> Iterator[None]:
        self._set(self._states[s])
        try:
            yield
        finally:
            self._states[s] = self._get()


def stack_networks(networks: list[torch.nn.Module]) -> dict[str, torch.Tensor]:
    """The networks' parameters stacked along a leading axis, as leaf tensors that require grad."""
    params, _ = stack_module_state(networks)  # the reward networks have no buffers
    return params


@torch.no_grad()
def unstack_into(params: dict[str, torch.Tensor], networks: list[torch.nn.Module], group: int = 1) -> None:
    """Copy rows ``[s * group, (s + 1) * group)`` of the stacked parameters back into network ``s``; with
    ``group > 1`` network ``s`` holds stacked parameters itself (an ensemble's)."""
    for s, network in enumerate(networks):
        for name, param in network.named_parameters():
            rows = params[name][s * group : (s + 1) * group]
            param.copy_(rows if group > 1 else rows[0])


def stacked_segments(batches, device: torch.device) -> tuple[torch.Tensor, torch.Tensor, torch.Tensor]:
    """(observations, actions, mask) of one segment batch per seed, stacked to (S, B, T, ·) on ``device``."""
    names = ("observations", "actions", "mask")
    return tuple(torch.stack([getattr(b, name) for b in batches]).to(device) for name in names)


def _clip_per_seed(params: list[torch.Tensor], seeds: int, max_norm: float) -> None:
    """``clip_grad_norm_`` applied to each seed's rows on their own (its lone fit's clipping)."""
    grads = [p.grad.reshape(seeds, -1) for p in params]
    norms = torch.linalg.vector_norm(torch.stack([torch.linalg.vector_norm(g, 2, dim=1) for g in grads]), 2, dim=0)
    coef = torch.clamp(max_norm / (norms + 1e-6), max=1.0)
    for g in grads:
        g.mul_(coef.unsqueeze(1))


def population_steps(
    params: dict[str, torch.Tensor],
    seeds: int,
    loss_fn: Callable[[int], torch.Tensor],
    steps: int,
    learning_rate: float,
    weight_decay: float = 0.0,
    max_grad_norm: float | None = 10.0,
) -> list[list[float]]:
    """:func:`~drlhf_algos.reward._training.run_steps` for ``seeds`` stacked fits: ``loss_fn(step)`` gives the (S,)
    per-seed losses; returns each seed's loss at every step."""
    tensors = list(params.values())
    optimiser = torch.optim.AdamW(tensors, lr=learning_rate, weight_decay=weight_decay)
    losses = []
    for step in range(steps):
        loss = loss_fn(step)
        optimiser.zero_grad(set_to_none=True)
        loss.sum().backward()
        if max_grad_norm is not None:
            _clip_per_seed(tensors, seeds, max_norm=max_grad_norm)
        optimiser.step()
        losses.append(loss.detach().tolist())
    return [list(row) for row in zip(*losses, strict=True)]


def fit_bradley_terry_population(data: PreferenceData, config: BradleyTerryConfig, seeds: list[int]):
    """:func:`~drlhf_algos.reward.bradley_terry.fit_bradley_terry` of every seed, fitted as one population."""
    if not batchable(config.network):
        return [fit_bradley_terry(data, config, seed) for seed in seeds]
    models, device = [], resolve_device(config.device, "reward.device")
    for seed in seeds:
        torch.manual_seed(seed)
        models.append(PointRewardModel(config, data.obs_dim, data.act_dim, data.segment_length).to(device))
    samplers = [PairSampler(data, config.batch_size, seed) for seed in seeds]
    params = stack_networks([m.network for m in models])

    def loss_fn(_step):
        batches = [s.sample() for s in samplers]
        obs, act, mask = (
            torch.stack([torch.cat([getattr(b.first, n), getattr(b.second, n)]) for b in batches]).to(device)
            for n in ("observations", "actions", "mask")
        )
        rewards = grouped_forward(params, config.network, obs, act, training=True).squeeze(-1)  # (S, 2B, T)
        returns = segment_returns(rewards, mask, config.discount)
        half = returns.shape[1] // 2
        labels = torch.stack([b.labels for b in batches]).to(device)
        diff = returns[:, :half] - returns[:, half:]
        return F.binary_cross_entropy_with_logits(diff, labels, reduction="none").mean(1)

    losses = population_steps(params, len(seeds), loss_fn, config.steps, config.learning_rate, config.weight_decay)
    unstack_into(params, [m.network for m in models])
    for model, seed_losses in zip(models, losses, strict=True):
        model.losses = seed_losses
    return [m.cpu().eval() for m in models]


def fit_ensemble_population(data: PreferenceData, config: EnsembleConfig, seeds: list[int]):
    """:func:`~drlhf_algos.reward.ensemble.fit_ensemble` of every seed, as one population of ``S * E`` members."""
    member, e = config.member, config.num_members
    if not batchable(member.network):
        return [fit_ensemble(data, config, seed) for seed in seeds]
    models, samplers, device = [], [], resolve_device(member.device, "reward.member.device")
    for seed in seeds:
        torch.manual_seed(seed)
        models.append(EnsembleRewardModel(config, data.obs_dim, data.act_dim, data.segment_length).to(device))
        samplers += [PairSampler(data, member.batch_size, s) for s in child_seeds(seed, e)]
    names = list(models[0].stacked.keys())
    params = {k.replace("__", "."): torch.cat([m.stacked[k].detach() for m in models]).requires_grad_() for k in names}
    t = data.segment_length

    def loss_fn(_step):
        rows = np.stack([s.sample_rows() for s in samplers])  # (S * E, B)
        episodes = np.concatenate([data.pair_episodes[rows, 0], data.pair_episodes[rows, 1]], axis=1)
        starts = np.concatenate([data.pair_starts[rows, 0], data.pair_starts[rows, 1]], axis=1)
        seg = gather_windows(data, episodes.reshape(-1), starts.reshape(-1), t)
        shape = (rows.shape[0], episodes.shape[1], t)
        obs, act = seg.observations.reshape(*shape, -1).to(device), seg.actions.reshape(*shape, -1).to(device)
        rewards = grouped_forward(params, member.network, obs, act, training=True).squeeze(-1)
        returns = segment_returns(rewards, seg.mask.reshape(shape).to(device), member.discount)  # (S * E, 2B)
        labels = torch.from_numpy(data.labels[rows].astype(np.float32)).to(device)
        half = rows.shape[1]
        diff = returns[:, :half] - returns[:, half:]
        per_member = F.binary_cross_entropy_with_logits(diff, labels, reduction="none")
        return per_member.reshape(len(seeds), -1).mean(1) * e

    losses = population_steps(params, len(seeds), loss_fn, member.steps, member.learning_rate, member.weight_decay)
    with torch.no_grad():
        for s, model in enumerate(models):
            for k in names:
                model.stacked[k].copy_(params[k.replace("__", ".")][s * e : (s + 1) * e])
    for model, seed_losses in zip(models, losses, strict=True):
        model.losses = seed_losses
    return [m.cpu().eval() for m in models]
