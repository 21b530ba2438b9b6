"""One affine normalisation of learned rewards, fitted on the dataset and applied before offline RL.

A Bradley-Terry reward model is identified only up to a scale and, for equal-length segments, a per-step offset:
``r + c`` explains every preference as well as ``r``. The sign of that offset is arbitrary, yet with goal termination
it decides the task. Every step positive rewards loitering (staying alive collects more), every step negative rewards
reaching the goal quickly (termination ends the costs). The normalisation fixes both, the same way for every
method that learns from a reward model:

    r' = (r - offset) / scale

fitted once on the reward source's expected per-step rewards over the dataset's transitions (``source.expected``:
the model's mean for RLHF and D-RLHF, ``mean + k std`` for E-RLHF), and applied to whatever the source yields:
fixed rewards, or each Gaussian sample, whose std is divided by the same scale. One global map keeps every
difference between transitions, risky against safe and the spread of D-RLHF's samples included.

Modes (``CQLConfig.reward_normalisation``):

- ``"cost"`` (default): ``offset = max`` and ``scale = std`` of the expected rewards. Every expected step reward is
  at most 0, so reaching the terminating goal is never worse than going on, as in the envs' own tasks (each step
  costs its distance to the goal, or earns nothing until the goal); the spread is one unit per step.
- ``"standardise"``: ``offset = mean``, ``scale = std`` (zero-mean rewards: steps above the dataset's mean are
  positive, so an agent may prefer loitering near the goal to reaching it).
- ``"none"``: the rewards as the model gives them.

A constant reward array (std 0) keeps scale 1. What was applied is a plain dict (``record()``) for ``result.json``.
Rewards the model gives after training must go through the same map: a static-CVaR policy moves its threshold by
the rewards its critic was trained on, so its ``reward_fn`` returns ``normaliser(model_reward)``.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from .reward_source import RewardSource

NORMALISATIONS = ("cost", "standardise", "none")


@dataclass(frozen=True)
class RewardNormaliser:
    """The fitted map ``r' = (r - offset) / scale``; call it on numpy arrays or torch tensors."""

    mode: str
    offset: float
    scale: float

    def __call__(self, rewards):
        return (rewards - self.offset) / self.scale

    def record(self) -> dict:
        return {
            "mode": self.mode,
            "offset": self.offset,
            "scale": self.scale,
            "formula": "(r - offset) / scale",
            "fitted_on": "expected per-step rewards of the dataset's transitions",
        }


def fit_normaliser(expected, mode: str = "cost") -> RewardNormaliser:
    """Fit ``mode`` (see the module docstring) on expected per-step rewards (N,)."""
    if mode not in NORMALISATIONS:
        raise ValueError(f"reward_normalisation must be one of {', '.join(NORMALISATIONS)}, got {mode!r}")
    expected = np.asarray(expected, dtype=np.float64)
    if expected.ndim != 1 or expected.size == 0 or not np.all(np.isfinite(expected)):
        raise ValueError(f"expected rewards must be a finite (N,) array, got shape {expected.shape}")
    if mode == "none":
        return RewardNormaliser(mode, 0.0, 1.0)
    std = float(expected.std())
    scale = std if std > 1e-8 else 1.0
    offset = float(expected.max()) if mode == "cost" else float(expected.mean())
    return RewardNormaliser(mode, offset, scale)


class NormalisedRewards:
    """A reward source seen through a normaliser: the same draws (same generator calls), mapped affinely."""

    def __init__(self, source: RewardSource, normaliser: RewardNormaliser):
        self.source, self.normaliser = source, normaliser
        self._expected = normaliser(np.asarray(source.expected, dtype=np.float64)).astype(np.float32)

    @property
    def expected(self) -> np.ndarray:
        return self._expected

    def __call__(self, indices: np.ndarray, rng: np.random.Generator) -> np.ndarray:
        rewards = np.asarray(self.source(indices, rng), dtype=np.float64)
        return self.normaliser(rewards).astype(np.float32)


def normalise_rewards(source: RewardSource, mode: str = "cost") -> tuple[RewardSource, RewardNormaliser]:
    """The source with ``mode`` fitted on its expected rewards, and the fitted normaliser: ``record()`` for
    ``result.json``, and a callable for rewards computed later (a static-CVaR policy's online threshold updates)."""
    normaliser = fit_normaliser(source.expected, mode)
    return (source if mode == "none" else NormalisedRewards(source, normaliser)), normaliser
