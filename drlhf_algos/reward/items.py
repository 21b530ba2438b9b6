"""Itemisation: which segments are one item of the MAP update (Eq. 8) and of the Beta prior's ELBo (Eq. 6).

The paper's argument (Figure 1, Section 6.1) is about *trajectories*: a diverse policy's trajectories are each compared
fewer times, so their posteriors are wider. Which segments count as "the same trajectory" is a choice the paper leaves
open; the rules (``itemisation``):

- ``"content"``: segments with bit-identical observations, actions and mask are one item, their comparisons summed
  (:func:`~drlhf_algos.preferences.identical_segment_classes`). The literal reading on discrete data, where a
  deterministic policy repeats its segments exactly and a noisy one creates new ones.
- ``"radius"``: segments within ``radius`` of each other are one item, by the RMS over steps of the per-step distance
  of the standardised ``(observation, action, mask)`` vectors (each feature divided by its standard deviation over the
  dataset's transitions), ``d(a, b) = sqrt(mean_t ||z_a,t - z_b,t||^2 / D)``. Greedy leader clustering in item order:
  the first unassigned segment becomes an item and takes every unassigned segment within ``radius`` of it. This is
  the continuous analogue of ``"content"`` (``radius = 0`` pools exact duplicates only); on continuous data no two
  segments coincide, so ``"content"`` would leave every segment compared about once.
- ``"segment"``: one item per ``(episode, start)`` of the preference table, as Eq. 8 is written (the old default).
- ``"auto"`` (the default): ``"content"`` for discrete actions (``num_actions`` set), ``"radius"`` otherwise.
"""

from __future__ import annotations

import numpy as np

from drlhf_algos.preferences import PreferenceData, gather_segments, identical_segment_classes

__all__ = ["ITEMISATIONS", "map_items", "resolve_itemisation", "segment_features"]

ITEMISATIONS = ("auto", "content", "radius", "segment")


def resolve_itemisation(data: PreferenceData, itemisation: str) -> str:
    """The concrete rule ``"auto"`` stands for on ``data``; a ValueError names a bad rule."""
    if itemisation not in ITEMISATIONS:
        raise ValueError(f"itemisation: expected one of {ITEMISATIONS}, got {itemisation!r}")
    if itemisation == "auto":
        return "content" if data.num_actions is not None else "radius"
    return itemisation


def segment_features(data: PreferenceData, batch_size: int = 1024) -> np.ndarray:
    """(S, T * D) float64: every unique segment's standardised (observation, action, mask) steps, flattened."""
    num_items = data.segments.episodes.shape[0]
    chunks = []
    for begin in range(0, num_items, batch_size):
        seg = gather_segments(data, np.arange(begin, min(begin + batch_size, num_items)))
        steps = np.concatenate([seg.observations.numpy(), seg.actions.numpy(), seg.mask.numpy()[..., None]], -1)
        chunks.append(steps.astype(np.float64))
    steps = np.concatenate(chunks)  # (S, T, D)
    obs_scale = data.observations.std(0)
    act = data.actions if data.num_actions is None else np.eye(data.num_actions)[data.actions]
    scale = np.concatenate([obs_scale, act.std(0), [1.0]])
    scale = np.where(scale > 1e-12, scale, 1.0)  # a constant feature: left unscaled (it never separates segments)
    return (steps / scale).reshape(num_items, -1) / np.sqrt(steps.shape[1] * steps.shape[2])


def _neighbours(features: np.ndarray, radius: float, block: int = 1024) -> list[np.ndarray]:
    """For every row, the rows within ``radius`` (itself included): candidates by blocked float32 matrix products
    with a margin for rounding, then checked exactly in float64."""
    x = features.astype(np.float32)
    squared = np.einsum("ij,ij->i", x, x)
    out = []
    for begin in range(0, x.shape[0], block):
        rows = slice(begin, begin + block)
        dist2 = squared[rows, None] + squared[None, :] - 2.0 * (x[rows] @ x.T)
        slack = 1e-4 * (squared[rows, None] + squared[None, :] + 1.0)
        for k, row in enumerate(dist2 <= radius**2 + slack):
            near = np.flatnonzero(row)
            exact = ((features[near] - features[begin + k]) ** 2).sum(1)
            out.append(near[exact <= radius**2])
    return out


def _leader_clusters(features: np.ndarray, radius: float) -> tuple[np.ndarray, int]:
    """Greedy leader clustering: the first unassigned row leads and takes every unassigned row within ``radius``."""
    index = np.full(features.shape[0], -1, np.int64)
    n = 0
    for leader, near in enumerate(_neighbours(features, radius)):
        if index[leader] < 0:
            index[near[index[near] < 0]] = n
            n += 1
    return index, n


def map_items(data: PreferenceData, itemisation: str = "auto", radius: float = 0.1) -> tuple[np.ndarray, int]:
    """``(index, n)``: the MAP item of every unique segment of ``data`` (``data.segments``) and the number of items.

    Items are numbered in first-seen order; ``index[i]`` is the item of unique segment ``i``.
    """
    rule = resolve_itemisation(data, itemisation)
    num_items = data.segments.episodes.shape[0]
    if rule == "segment":
        return np.arange(num_items, dtype=np.int64), num_items
    if rule == "content":
        return identical_segment_classes(data)
    if not (np.isfinite(radius) and radius >= 0):
        raise ValueError(f"item_radius: expected a finite number >= 0, got {radius!r}")
    return _leader_clusters(segment_features(data), radius)
