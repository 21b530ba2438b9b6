"""Relabelling: per-step reward mean and std for every transition of a dataset, in flat order.

Markovian models score every step independently. A transformer (``context_length = T``) is run over windows that
never cross an episode boundary and that are segments it was trained on: each starts in ``0 .. L - T`` of its
episode (length ``L >= T``; a shorter episode is one window, as the query sampler makes it one segment). Window
``k`` starts at ``min(k * stride, L - T)``: the last one ends at the episode's end instead of running past it into
padding, a start no training segment has. The first window supplies steps ``0 .. T - 1`` and each later window only
the steps after the previous one's end, so every step is scored exactly once, with between ``T - stride`` and
``T - 1`` earlier steps of context (and all available history near an episode's start). The default ``stride = T``
cuts episodes into consecutive segments (the last one overlapping its predecessor); ``stride = 1`` gives every
step full context at T times the cost.
"""

from __future__ import annotations

import dataclasses

import numpy as np
import torch

from drlhf_algos.preferences import PreferenceData, gather_windows
from drlhf_algos.reward.models import RewardModel

__all__ = ["RewardLabels", "relabel", "window_layout"]


@dataclasses.dataclass(frozen=True, eq=False)
class RewardLabels:
    """Per-transition learned rewards in flat order (what the offline RL learners consume)."""

    mean: np.ndarray  # (N,) float32 per-step reward mean
    std: np.ndarray  # (N,) float32 per-step reward std (0 for point models)

    def sample(self, rng: np.random.Generator, num_samples: int = 1) -> np.ndarray:
        """(num_samples, N) draws from the per-step Normal(mean, std)."""
        return self.mean + self.std * rng.standard_normal((num_samples, self.mean.shape[0]), dtype=np.float32)


def window_layout(episode_lengths: np.ndarray, length: int, stride: int) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """Windows over episodes: (episode, start, first output position) of each window, each (W,)."""
    if not 1 <= stride <= length:
        raise ValueError(f"stride must be in [1, {length}], got {stride}")
    lengths = np.asarray(episode_lengths, dtype=np.int64)
    counts = 1 + np.maximum(lengths - length + stride - 1, 0) // stride  # 1 + ceil(max(L - T, 0) / stride)
    episodes = np.repeat(np.arange(lengths.size), counts)
    k = np.arange(counts.sum()) - np.repeat(np.cumsum(counts) - counts, counts)  # window number within episode
    last_start = np.maximum(lengths - length, 0)[episodes]
    starts = np.minimum(k * stride, last_start)
    previous_end = (k - 1) * stride + length  # one past the previous window's last step
    return episodes, starts, np.where(k == 0, 0, previous_end - starts)


@torch.no_grad()
def relabel(model: RewardModel, data: PreferenceData, batch_size: int = 256, stride: int | None = None) -> RewardLabels:
    """Per-step reward ``mean``/``std`` arrays (N,) for every transition of ``data`` in flat order."""
    model.eval()
    n = data.num_transitions
    mean, std = np.zeros(n, dtype=np.float32), np.zeros(n, dtype=np.float32)
    length = model.context_length or 1
    if model.context_length is None:  # Markovian: one step per "window", many steps per batch
        batch_size *= 64
    episodes, starts, keep_from = window_layout(data.episode_lengths, length, stride or length)
    positions = np.arange(length)
    for begin in range(0, episodes.size, batch_size):
        sl = slice(begin, begin + batch_size)
        seg = gather_windows(data, episodes[sl], starts[sl], length)
        m, s = model.predict(seg.observations, seg.actions)
        keep = seg.mask.numpy() & (positions >= keep_from[sl, None])  # (B, T)
        flat = data.episode_offsets[episodes[sl], None] + starts[sl, None] + positions
        mean[flat[keep]] = m.numpy()[keep]
        std[flat[keep]] = s.numpy()[keep]
    return RewardLabels(mean, std)
