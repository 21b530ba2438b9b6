"""Confidence intervals for benchmark results, and rliable's aggregates across seeds and envs.

Every interval is a **percentile bootstrap** interval (95% by default, :data:`REPS` replicates) drawn from
``numpy.random.default_rng(seed)``, so the same inputs and seed give the same interval. What is resampled:

- **One table cell** (:func:`seed_episode_interval`): the cell's figure is the mean over seeds of a per-run
  statistic of its evaluation episodes (mean, or CVaR_0.1 as :func:`drlhf_algos.evaluation.worst_fraction_mean`
  defines it). A replicate draws the seeds with replacement and then, independently for each drawn seed, that
  seed's episodes with replacement: a two-level (nested) bootstrap, seeds outer, episodes inner (Davison & Hinkley
  1997, section 3.8). With few seeds a plain percentile interval is too narrow (it covers a normal mean 82% of the
  time at 4 seeds for a nominal 95%: the bootstrap variance is ``(n-1)/n`` of the sample variance and ignores the
  t distribution's tails), so the seed level uses Hesterberg's *expanded percentile* interval (Hesterberg 2015,
  "What teachers should know about the bootstrap", section 4.3): the percentiles taken are those of level
  ``2 Phi(sqrt(n / (n - 1)) t_{n-1, (1+c)/2}) - 1`` for ``n`` seeds, which widens the interval to a t interval's
  width. No bootstrap interval reaches past the range of the seeds' figures, which misses the mean with
  probability ``2^(1-n)`` for a symmetric distribution: at 4 seeds coverage is at most about 88% (measured: 89%
  of 200 normal replications with 30 episodes per seed; 97% at 5 seeds, 96% at 6, 94% at 10), so a 95% claim
  needs 5 or more seeds. Resampling episodes as well over-covers a little when episodes vary much more than
  seeds. With one seed only episodes are resampled (plain percentile), and the interval then says nothing about
  seed-to-seed variation; with two seeds the expanded level rounds to 1 and the interval spans the extreme replicates.
- **Aggregates over envs** (:func:`iqm`, :func:`probability_of_improvement` and their ``*_interval``): runs
  (one per seed) resampled with replacement within each env, independently per method and per env: rliable's
  stratified bootstrap (``StratifiedBootstrap`` with ``task_bootstrap=False``), which keeps every env in every
  replicate. Envs may have different numbers of runs (rliable needs a full runs x tasks matrix).
- **Learning-curve bands** (:func:`curve_band`): seeds resampled with replacement, one draw per replicate for the
  whole curve, so a band is the pointwise interval of the bootstrapped mean curve, expanded for the number of
  seeds as a cell's interval is. The aggregates above keep rliable's plain percentile interval, so that they
  compare with published rliable figures.

rliable's definitions, followed here: IQM is ``scipy.stats.trim_mean(scores, 0.25)`` over every run of every
env pooled; the probability of improvement of X over Y is, per env, P(X > Y) + 0.5 P(X = Y) over all pairs of
runs (the Mann-Whitney U statistic over ``n_x n_y``), averaged over envs. Both assume comparable scales across
envs, so pass normalised scores when envs differ.
"""

from __future__ import annotations

import math
from collections.abc import Callable, Sequence
from dataclasses import dataclass

import numpy as np
from scipy.stats import trim_mean

CONFIDENCE = 0.95
REPS = 10_000
"""Default bootstrap replicates (rliable uses 50 000 for its headline intervals, 2 000 for profiles)."""

Statistic = Callable[[np.ndarray], np.ndarray]
"""A per-run statistic, vectorised over the last axis: ``(..., n_episodes) -> (...)``."""


@dataclass(frozen=True)
class Interval:
    """A point estimate and its confidence interval."""

    estimate: float
    low: float
    high: float


def mean_statistic(values: np.ndarray) -> np.ndarray:
    """The mean over the last axis."""
    return np.mean(values, axis=-1)


def cvar_statistic(fraction: float = 0.1, worst: str = "low") -> Statistic:
    """Mean of the ``ceil(fraction * n)`` worst values over the last axis (``worst``: ``"low"`` or ``"high"``)."""
    if not 0 < fraction <= 1:
        raise ValueError(f"fraction must be in (0, 1], got {fraction}")
    if worst not in ("low", "high"):
        raise ValueError(f"worst must be 'low' or 'high', got {worst!r}")

    def statistic(values: np.ndarray) -> np.ndarray:
        ordered = np.sort(values, axis=-1)
        k = max(1, math.ceil(fraction * ordered.shape[-1] - 1e-9))
        return (ordered[..., :k] if worst == "low" else ordered[..., -k:]).mean(axis=-1)

    return statistic


def _arrays(groups: Sequence, what: str) -> list[np.ndarray]:
    arrays = [np.asarray(g, dtype=float).ravel() for g in groups]
    if not arrays:
        raise ValueError(f"{what}: expected at least one group, got none")
    for i, a in enumerate(arrays):
        if a.size == 0 or not np.isfinite(a).all():
            raise ValueError(f"{what}[{i}]: expected a non-empty array of finite numbers")
    return arrays


def _check(confidence: float, reps: int) -> None:
    if not 0 < confidence < 1:
        raise ValueError(f"confidence must be in (0, 1), got {confidence}")
    if reps < 1:
        raise ValueError(f"reps must be >= 1, got {reps}")


def expanded_confidence(confidence: float, n: int) -> float:
    """The percentile level that widens a bootstrap interval over ``n`` units to a t interval's width."""
    if n < 2:
        return confidence
    from scipy.stats import norm, t

    return float(1 - 2 * norm.sf(math.sqrt(n / (n - 1)) * t.ppf((1 + confidence) / 2, n - 1)))


def _percentiles(replicates: np.ndarray, confidence: float) -> tuple[np.ndarray, np.ndarray]:
    tail = (1 - confidence) / 2
    low, high = np.quantile(replicates, [tail, 1 - tail], axis=0)
    return low, high


def seed_episode_interval(
    per_seed: Sequence[Sequence[float]],
    statistic: Statistic = mean_statistic,
    *,
    confidence: float = CONFIDENCE,
    reps: int = REPS,
    seed: int = 0,
) -> Interval:
    """Mean over seeds of ``statistic(episodes of the seed)``, with a two-level bootstrap interval (expanded at
    the seed level, see the module docstring).

    ``per_seed[s]`` holds seed s's per-episode values (reward, violations or success); seeds may have different
    numbers of episodes.
    """
    _check(confidence, reps)
    groups = _arrays(per_seed, "per_seed")
    rng = np.random.default_rng(seed)
    n_seeds = len(groups)
    picks = rng.integers(n_seeds, size=(reps, n_seeds))  # outer level: which seeds
    inner = np.empty((reps, n_seeds))
    for k, episodes in enumerate(groups):  # inner level: fresh episodes for every drawn copy of seed k
        chosen = picks == k
        draws = rng.integers(episodes.size, size=(int(chosen.sum()), episodes.size))
        inner[chosen] = statistic(episodes[draws])
    low, high = _percentiles(inner.mean(axis=1), expanded_confidence(confidence, n_seeds))
    estimate = float(np.mean([statistic(g) for g in groups]))
    return Interval(estimate, float(low), float(high))


def _resample(tasks: list[np.ndarray], reps: int, rng: np.random.Generator) -> list[np.ndarray]:
    """Each task's runs drawn with replacement: a list of ``(reps, n_runs_of_task)`` arrays."""
    return [runs[rng.integers(runs.size, size=(reps, runs.size))] for runs in tasks]


def _iqm(tasks: list[np.ndarray]) -> np.ndarray:
    """IQM of the pooled runs, per replicate: ``(reps, n_t)`` per task -> ``(reps,)``."""
    return trim_mean(np.concatenate(tasks, axis=-1), 0.25, axis=-1)


def _improvement(x_tasks: list[np.ndarray], y_tasks: list[np.ndarray]) -> np.ndarray:
    """P(X > Y) + 0.5 P(X = Y) per task over all run pairs, averaged over tasks: ``(reps,)``."""
    per_task = []
    for x, y in zip(x_tasks, y_tasks, strict=True):
        x, y = x[..., :, None], y[..., None, :]  # (reps, n_x, 1), (reps, 1, n_y)
        per_task.append(((x > y) + 0.5 * (x == y)).mean(axis=(-2, -1)))
    return np.mean(per_task, axis=0)


def iqm(tasks: Sequence[Sequence[float]]) -> float:
    """Interquartile mean (25% trimmed mean) of every run of every task, pooled; ``tasks[t]`` = runs of task t."""
    return float(_iqm([a[None, :] for a in _arrays(tasks, "tasks")])[0])


def probability_of_improvement(x_tasks: Sequence[Sequence[float]], y_tasks: Sequence[Sequence[float]]) -> float:
    """Probability that a run of X beats a run of Y on the same task (ties count half), averaged over tasks."""
    x, y = _arrays(x_tasks, "x_tasks"), _arrays(y_tasks, "y_tasks")
    if len(x) != len(y):
        raise ValueError(f"x_tasks has {len(x)} tasks, y_tasks {len(y)}: expected the same tasks")
    return float(_improvement([a[None, :] for a in x], [a[None, :] for a in y])[0])


def iqm_interval(
    tasks: Sequence[Sequence[float]], *, confidence: float = CONFIDENCE, reps: int = REPS, seed: int = 0
) -> Interval:
    """:func:`iqm` with a stratified-bootstrap interval (runs resampled within each task)."""
    _check(confidence, reps)
    arrays = _arrays(tasks, "tasks")
    low, high = _percentiles(_iqm(_resample(arrays, reps, np.random.default_rng(seed))), confidence)
    return Interval(iqm(arrays), float(low), float(high))


def probability_of_improvement_interval(
    x_tasks: Sequence[Sequence[float]],
    y_tasks: Sequence[Sequence[float]],
    *,
    confidence: float = CONFIDENCE,
    reps: int = REPS,
    seed: int = 0,
) -> Interval:
    """:func:`probability_of_improvement` with a stratified bootstrap, X's and Y's runs resampled independently."""
    _check(confidence, reps)
    estimate = probability_of_improvement(x_tasks, y_tasks)
    rng = np.random.default_rng(seed)
    x = _resample(_arrays(x_tasks, "x_tasks"), reps, rng)
    y = _resample(_arrays(y_tasks, "y_tasks"), reps, rng)
    low, high = _percentiles(_improvement(x, y), confidence)
    return Interval(estimate, float(low), float(high))


def curve_band(
    curves: np.ndarray, *, confidence: float = CONFIDENCE, reps: int = REPS, seed: int = 0
) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """``(mean, low, high)`` per point of ``curves`` ``(n_seeds, n_points)``, seeds resampled jointly (expanded)."""
    _check(confidence, reps)
    curves = np.asarray(curves, dtype=float)
    if curves.ndim != 2 or curves.size == 0 or not np.isfinite(curves).all():
        raise ValueError(f"curves: expected a non-empty (n_seeds, n_points) finite array, got {curves.shape}")
    picks = np.random.default_rng(seed).integers(curves.shape[0], size=(reps, curves.shape[0]))
    level = expanded_confidence(confidence, curves.shape[0])
    low, high = _percentiles(curves[picks].mean(axis=1), level)  # (reps, n_points) -> per point
    return curves.mean(axis=0), low, high


__all__ = [
    "CONFIDENCE",
    "REPS",
    "Interval",
    "curve_band",
    "cvar_statistic",
    "expanded_confidence",
    "iqm",
    "iqm_interval",
    "mean_statistic",
    "probability_of_improvement",
    "probability_of_improvement_interval",
    "seed_episode_interval",
]
