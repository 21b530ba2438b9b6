"""Offline transitions as plain arrays in the flat order of the preference data (episodes by id, steps in order).

The flat index of (episode e, step t) is the sum of the lengths of earlier episodes plus t, the order in which
reward models return their per-transition ``mean`` and ``std``; a batch keeps the flat indices it was drawn at
so that rewards are looked up (or freshly sampled) per transition.
"""

from __future__ import annotations

from typing import NamedTuple

import numpy as np
import torch


class TransitionBatch(NamedTuple):
    """A batch of offline transitions as tensors."""

    observations: torch.Tensor  # (B, obs_dim) float32
    actions: torch.Tensor  # (B, act_dim) float32, or (B,) int64 for discrete actions
    rewards: torch.Tensor  # (B,) float32, from a RewardSource
    next_observations: torch.Tensor  # (B, obs_dim) float32
    terminals: torch.Tensor  # (B,) float32, 1.0 where the episode terminated (no bootstrap)
    indices: torch.Tensor  # (B,) int64 flat transition indices

    def to(self, device: str | torch.device) -> TransitionBatch:
        return TransitionBatch(*(t.to(device, non_blocking=True) for t in self))


def _as_2d(name: str, array, n: int | None) -> np.ndarray:
    array = np.asarray(array)
    if array.ndim == 1:
        array = array[:, None]
    if array.ndim != 2:
        raise ValueError(f"{name} must have shape (N, dim), got {array.shape}")
    if n is not None and array.shape[0] != n:
        raise ValueError(f"{name} has {array.shape[0]} rows, observations has {n}")
    if not np.all(np.isfinite(array)):
        raise ValueError(f"{name} contains non-finite values")
    return array.astype(np.float32)


class OfflineDataset:
    """N transitions ``(s, a, s', terminal)`` in flat order, without rewards (those come from a RewardSource).

    Args:
        observations: (N, obs_dim) observations ``s_t`` (flatten Dict observations first).
        actions: (N, act_dim) float actions, or (N,) integer actions for a discrete action space.
        next_observations: (N, obs_dim) observations ``s_{t+1}``.
        terminals: (N,) true where the episode terminated at this step (no bootstrapping).
        truncations: (N,) true where the episode was cut off (time limit) at this step; together with
            ``terminals`` it marks episode ends, used for returns-to-go. If omitted, the last transition ends an
            episode and so does every terminal one.
    """

    def __init__(self, observations, actions, next_observations, terminals, truncations=None):
        self.observations = _as_2d("observations", observations, None)
        n = self.observations.shape[0]
        if n == 0:
            raise ValueError("observations is empty")
        self.next_observations = _as_2d("next_observations", next_observations, n)
        if self.next_observations.shape[1] != self.observations.shape[1]:
            raise ValueError(
                f"next_observations has {self.next_observations.shape[1]} columns, observations has "
                f"{self.observations.shape[1]}"
            )
        actions = np.asarray(actions)
        self.discrete = np.issubdtype(actions.dtype, np.integer)
        if self.discrete:
            if actions.shape != (n,) or actions.min() < 0:
                raise ValueError(f"discrete actions must be non-negative integers of shape ({n},), got {actions.shape}")
            self.actions = actions.astype(np.int64)
        else:
            self.actions = _as_2d("actions", actions, n)
        self.terminals = self._flags("terminals", terminals, n)
        ends = (
            self.terminals.copy()
            if truncations is None
            else self.terminals | self._flags("truncations", truncations, n)
        )
        ends[-1] = True
        self.episode_ends = ends

    @staticmethod
    def _flags(name: str, flags, n: int) -> np.ndarray:
        flags = np.asarray(flags)
        if flags.shape != (n,):
            raise ValueError(f"{name} must have shape ({n},), got {flags.shape}")
        return flags.astype(bool)

    def __len__(self) -> int:
        return self.observations.shape[0]

    @property
    def obs_dim(self) -> int:
        return self.observations.shape[1]

    @property
    def action_dim(self) -> int:
        """Number of actions for a discrete dataset (max action + 1), else the action vector size."""
        return int(self.actions.max()) + 1 if self.discrete else self.actions.shape[1]

    def sample_indices(self, batch_size: int, rng: np.random.Generator) -> np.ndarray:
        """Uniform flat indices with replacement, (batch_size,)."""
        return rng.integers(len(self), size=batch_size)

    def batch(self, indices: np.ndarray, rewards: np.ndarray) -> TransitionBatch:
        """The transitions at flat ``indices`` (B,) with the given ``rewards`` (B,)."""
        rewards = np.asarray(rewards, dtype=np.float32)
        if rewards.shape != indices.shape:
            raise ValueError(f"rewards has shape {rewards.shape}, indices {indices.shape}")
        return TransitionBatch(
            observations=torch.from_numpy(self.observations[indices]),
            actions=torch.from_numpy(self.actions[indices]),
            rewards=torch.from_numpy(rewards),
            next_observations=torch.from_numpy(self.next_observations[indices]),
            terminals=torch.from_numpy(self.terminals[indices].astype(np.float32)),
            indices=torch.from_numpy(indices.astype(np.int64)),
        )

    def returns_to_go(self, rewards: np.ndarray, gamma: float) -> np.ndarray:
        """Discounted return from each transition to its episode's end for per-transition ``rewards`` (..., N):
        (N,) for one reward array, (D, N) for D draws of them at once."""
        rewards = np.asarray(rewards, dtype=np.float64)
        if rewards.ndim not in (1, 2) or rewards.shape[-1] != len(self):
            raise ValueError(f"rewards must have shape ({len(self)},) or (D, {len(self)}), got {rewards.shape}")
        out = np.empty(rewards.shape)
        running = np.zeros(rewards.shape[:-1])
        for i in range(len(self) - 1, -1, -1):  # one pass; N is at most a few million
            running = rewards[..., i] + (0.0 if self.episode_ends[i] else gamma * running)
            out[..., i] = running
        return out
