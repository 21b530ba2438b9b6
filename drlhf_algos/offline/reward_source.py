"""Where the offline learner's rewards come from: true rewards or a learned reward model's per-step mean and std.

A reward source maps flat transition indices (B,) to rewards (B,). The learned-reward sources take the arrays
``mean`` and ``std`` of shape (N,) that reward models produce, in the flat transition order of the dataset.

- ``FixedRewards``: given rewards (true rewards, or any fixed array).
- ``MeanRewards``: the model's mean (RLHF, CQL-HF, CODAC-HF baselines; E-RLHF's ensemble model already gives
  mean + k * std as its mean).
- ``GaussianRewards``: a fresh draw from ``N(mean, std)`` for every transition of every batch (D-RLHF).
"""

from __future__ import annotations

from collections.abc import Sequence
from typing import Protocol, runtime_checkable

import numpy as np


@runtime_checkable
class RewardSource(Protocol):
    """Rewards for flat transition indices; ``expected`` is the per-transition mean reward (N,)."""

    @property
    def expected(self) -> np.ndarray: ...

    def __call__(self, indices: np.ndarray, rng: np.random.Generator) -> np.ndarray: ...


def per_seed_sources(rewards, n_seeds: int) -> list:
    """A population's reward sources: one source shared by every seed, or a sequence of one per seed."""
    sources = list(rewards) if isinstance(rewards, Sequence) else [rewards] * n_seeds
    if len(sources) != n_seeds:
        raise ValueError(f"{len(sources)} reward sources for {n_seeds} seeds")
    return sources


def _per_transition(name: str, values) -> np.ndarray:
    values = np.asarray(values, dtype=np.float64)
    if values.ndim != 1 or values.size == 0:
        raise ValueError(f"{name} must have shape (N,), got {values.shape}")
    if not np.all(np.isfinite(values)):
        raise ValueError(f"{name} contains non-finite values")
    return values


def _mean_and_std(mean, std) -> tuple[np.ndarray, np.ndarray]:
    mean, std = _per_transition("mean", mean), _per_transition("std", std)
    if std.shape != mean.shape:
        raise ValueError(f"std has shape {std.shape}, mean {mean.shape}")
    if np.any(std < 0):
        raise ValueError("std must be non-negative")
    return mean, std


class FixedRewards:
    """The same reward for a transition every time it is drawn (true rewards, or the mean of a model)."""

    def __init__(self, rewards):
        self.rewards = _per_transition("rewards", rewards).astype(np.float32)

    @property
    def expected(self) -> np.ndarray:
        return self.rewards

    def __call__(self, indices: np.ndarray, rng: np.random.Generator) -> np.ndarray:
        return self.rewards[indices]


class MeanRewards(FixedRewards):
    """The learned mean reward; ``std`` is accepted (and ignored) so all model-based sources share a signature."""

    def __init__(self, mean, std=None):
        super().__init__(mean if std is None else _mean_and_std(mean, std)[0])


class GaussianRewards:
    """D-RLHF: an independent draw ``r ~ N(mean_i, std_i)`` for each transition i of each batch."""

    def __init__(self, mean, std):
        mean, std = _mean_and_std(mean, std)
        self.mean, self.std = mean.astype(np.float32), std.astype(np.float32)

    @property
    def expected(self) -> np.ndarray:
        return self.mean

    def __call__(self, indices: np.ndarray, rng: np.random.Generator) -> np.ndarray:
        noise = rng.standard_normal(indices.shape, dtype=np.float32)
        return self.mean[indices] + self.std[indices] * noise
