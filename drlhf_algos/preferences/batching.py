"""Segments and segment pairs as padded tensors, and a seeded pair sampler.

Discrete actions are one-hot encoded in batches (``act_dim = num_actions``) so that every reward network sees a
float ``(B, T, act_dim)`` input. Steps past the end of a short episode are zero and masked out (``mask`` False); they
only ever occur at the end of a segment, so a causal model's outputs on real steps never see them.
"""

from __future__ import annotations

import hashlib
from typing import NamedTuple

import numpy as np
import torch

from drlhf_algos.preferences.data import PreferenceData

__all__ = [
    "PairSampler",
    "SegmentBatch",
    "SegmentPairBatch",
    "gather_segments",
    "gather_windows",
    "identical_segment_classes",
]


class SegmentBatch(NamedTuple):
    """A batch of segments, padded to a common length."""

    observations: torch.Tensor  # (B, T, obs_dim) float32
    actions: torch.Tensor  # (B, T, act_dim) float32 (one-hot for discrete actions)
    mask: torch.Tensor  # (B, T) bool, False on padding past an episode's end


class SegmentPairBatch(NamedTuple):
    """A batch of labelled segment pairs."""

    first: SegmentBatch  # segment 1 of each pair
    second: SegmentBatch  # segment 2 of each pair
    labels: torch.Tensor  # (B,) float32 probability that segment 1 is preferred
    rows: np.ndarray  # (B,) int64 pair rows of the preference table


def gather_windows(data: PreferenceData, episodes: np.ndarray, starts: np.ndarray, length: int) -> SegmentBatch:
    """Steps ``starts .. starts + length - 1`` of ``episodes`` (episode positions), masked past each episode's end."""
    episodes = np.asarray(episodes, dtype=np.int64)
    steps = np.asarray(starts, dtype=np.int64)[:, None] + np.arange(length)  # (B, T)
    ep_lengths = data.episode_lengths[episodes][:, None]
    valid = steps < ep_lengths
    flat = data.episode_offsets[episodes][:, None] + np.minimum(steps, ep_lengths - 1)  # (B, T) clipped into episode
    obs = torch.from_numpy(data.observations[flat].astype(np.float32, copy=False))
    if data.num_actions is None:
        act = torch.from_numpy(data.actions[flat].astype(np.float32, copy=False))
    else:
        act = torch.nn.functional.one_hot(torch.from_numpy(data.actions[flat]), data.num_actions).float()
    mask = torch.from_numpy(valid)
    keep = mask.unsqueeze(-1)
    return SegmentBatch(obs * keep, act * keep, mask)


def gather_segments(data: PreferenceData, items: np.ndarray) -> SegmentBatch:
    """The unique segments ``items`` (indices into ``data.segments``) as a padded batch of ``segment_length``."""
    seg = data.segments
    items = np.asarray(items, dtype=np.int64)
    return gather_windows(data, seg.episodes[items], seg.starts[items], data.segment_length)


def identical_segment_classes(data: PreferenceData, batch_size: int = 1024) -> tuple[np.ndarray, int]:
    """``(classes, n)``: for each unique segment of ``data`` the index of its content class (equal observations,
    actions and mask; first-seen order), and the number of classes.

    Deterministic policies repeat segments bit for bit (a Gridworld trajectory that meets no noise); these are one
    trajectory compared many times, which is what the MAP update should see.
    """
    num_items = data.segments.episodes.shape[0]
    classes = np.empty(num_items, np.int64)
    seen: dict[bytes, int] = {}
    for begin in range(0, num_items, batch_size):
        seg = gather_segments(data, np.arange(begin, min(begin + batch_size, num_items)))
        rows = zip(seg.observations.numpy(), seg.actions.numpy(), seg.mask.numpy(), strict=True)
        for k, (obs, act, mask) in enumerate(rows):
            key = hashlib.blake2b(obs.tobytes() + act.tobytes() + mask.tobytes(), digest_size=16).digest()
            classes[begin + k] = seen.setdefault(key, len(seen))
    return classes, len(seen)


def _pair_batch(data: PreferenceData, rows: np.ndarray) -> SegmentPairBatch:
    t = data.segment_length
    first = gather_windows(data, data.pair_episodes[rows, 0], data.pair_starts[rows, 0], t)
    second = gather_windows(data, data.pair_episodes[rows, 1], data.pair_starts[rows, 1], t)
    labels = torch.from_numpy(data.labels[rows].astype(np.float32))
    return SegmentPairBatch(first, second, labels, rows)


class PairSampler:
    """Seeded mini-batches of pairs: each epoch a fresh permutation, batches drawn without replacement.

    Args:
        data: the preference data.
        batch_size: pairs per batch (capped at the number of pairs).
        seed: seed of the sampler's own ``numpy.random.Generator``.
        rows: restrict sampling to these pair rows (e.g. a training split); default all.
    """

    def __init__(self, data: PreferenceData, batch_size: int, seed: int, rows: np.ndarray | None = None):
        if data.num_pairs == 0:
            raise ValueError("data has no preference pairs to sample")
        if batch_size < 1:
            raise ValueError(f"batch_size must be >= 1, got {batch_size}")
        self.data = data
        self.rows = np.arange(data.num_pairs) if rows is None else np.asarray(rows, dtype=np.int64)
        self.batch_size = min(batch_size, self.rows.size)
        self._rng = np.random.default_rng(seed)
        self._order = np.zeros(0, dtype=np.int64)

    def sample_rows(self) -> np.ndarray:
        """(batch_size,) pair rows of the next batch."""
        if self._order.size < self.batch_size:
            self._order = np.concatenate([self._order, self._rng.permutation(self.rows)])
        rows, self._order = self._order[: self.batch_size], self._order[self.batch_size :]
        return rows

    def sample(self) -> SegmentPairBatch:
        """The next batch of pairs as tensors."""
        return _pair_batch(self.data, self.sample_rows())
