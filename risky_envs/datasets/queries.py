"""Segment pairs (Procedure 3.1) and their labels.

A query is two segments of two different episodes, both drawn uniformly from all episodes of all behaviour
policies (with a single episode, both segments come from it). A segment starts uniformly in
``0 .. T - length``; an episode shorter than ``length`` gives its whole self (start 0, a short segment).
"""

from __future__ import annotations

from collections.abc import Sequence

import numpy as np

from risky_envs.datasets.collect import Episode
from risky_envs.datasets.table import PreferenceTable
from risky_envs.oracles import Crowd, Segment


def sample_queries(
    episode_lengths: Sequence[int], num_queries: int, length: int, rng: np.random.Generator
) -> np.ndarray:
    """``(num_queries, 4)`` int64 rows ``episode_1, start_1, episode_2, start_2``."""
    lengths = np.asarray(episode_lengths, dtype=np.int64)
    n = len(lengths)
    if n == 0:
        raise ValueError("no episodes to sample segments from")
    first = rng.integers(0, n, size=num_queries)
    if n > 1:
        second = rng.integers(0, n - 1, size=num_queries)
        second = second + (second >= first)
    else:
        second = first.copy()
    room_1 = np.maximum(lengths[first] - length, 0) + 1
    room_2 = np.maximum(lengths[second] - length, 0) + 1
    start_1 = (rng.random(num_queries) * room_1).astype(np.int64)
    start_2 = (rng.random(num_queries) * room_2).astype(np.int64)
    return np.stack([first, start_1, second, start_2], axis=1).astype(np.int64)


def segment_of(episode: Episode, policy: str, episode_id: int, start: int, length: int) -> Segment:
    """The :class:`Segment` of steps ``start .. start + length - 1`` (fewer if the episode ends first)."""
    if "cost" not in episode.infos:
        raise ValueError("episode infos have no 'cost': the env must put info['cost'] in every step and reset info")
    stop = min(start + length, len(episode))
    return Segment(
        rewards=episode.rewards[start:stop],
        costs=np.asarray(episode.infos["cost"][start + 1 : stop + 1], dtype=np.float64),
        policy=policy,
        episode=episode_id,
        start=start,
    )


def label_queries(
    episodes: Sequence[Episode],
    policies: Sequence[str],
    queries: np.ndarray,
    length: int,
    crowd: Crowd,
    rng: np.random.Generator,
) -> tuple[PreferenceTable, int]:
    """Ask the crowd about every query; return the table of answered ones and the number skipped."""
    rows, skipped = [], 0
    for e1, s1, e2, s2 in queries.tolist():
        seg_1 = segment_of(episodes[e1], policies[e1], e1, s1, length)
        seg_2 = segment_of(episodes[e2], policies[e2], e2, s2, length)
        label, annotator = crowd.label(seg_1, seg_2, rng)
        if label is None:
            skipped += 1
            continue
        rows.append((e1, s1, e2, s2, length, float(label), annotator))
    return PreferenceTable.from_rows(rows), skipped
