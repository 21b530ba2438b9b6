"""Read a preference dataset back: the Minari episodes with the preference table joined.

``load_preference_dataset(ID)`` opens the Minari dataset (``minari.load_dataset`` works on it unchanged),
checks ``preferences.csv`` against ``preference_sha256`` in the metadata, and returns a
:class:`LabelledDataset` whose :meth:`~LabelledDataset.segments` gives both segments of every query as
padded arrays with a mask, next to the labels. Flat indices follow contract 4: episodes in increasing id,
steps in order, ``flat(e, t) = sum(len of earlier episodes) + t``.
"""

from __future__ import annotations

import hashlib
import json
from dataclasses import dataclass
from functools import cached_property
from typing import Any, NamedTuple

import numpy as np

from risky_envs.datasets import table
from risky_envs.datasets.flatten import flatten_steps


class QuerySegments(NamedTuple):
    """Both segments of each query, zero-padded to ``length`` where an episode is shorter."""

    observations_1: np.ndarray  # (Q, L, obs_dim) flattened observations[t] of segment 1
    actions_1: np.ndarray  # (Q, L, act_dim)
    mask_1: np.ndarray  # (Q, L) bool, False on padding
    observations_2: np.ndarray  # (Q, L, obs_dim)
    actions_2: np.ndarray  # (Q, L, act_dim)
    mask_2: np.ndarray  # (Q, L) bool
    label: np.ndarray  # (Q,) probability that segment 1 is preferred
    annotator: np.ndarray  # (Q,) annotator id


@dataclass(frozen=True)
class LabelledDataset:
    """A Minari dataset and its preference table."""

    dataset: Any  # minari.MinariDataset
    table: table.PreferenceTable
    annotators: list  # [{"name", "params"}], index = annotator id

    @cached_property
    def episodes(self) -> list:
        """Every Minari ``EpisodeData``, in increasing episode id."""
        return list(self.dataset.iterate_episodes())

    @cached_property
    def episode_lengths(self) -> np.ndarray:  # (E,) int64
        return np.asarray([len(ep) for ep in self.episodes], dtype=np.int64)

    @cached_property
    def episode_offsets(self) -> np.ndarray:  # (E,) int64 flat index of each episode's step 0
        return np.concatenate([[0], np.cumsum(self.episode_lengths)[:-1]]).astype(np.int64)

    def flat_index(self, episode: np.ndarray, step: np.ndarray) -> np.ndarray:
        """Flat transition index of (episode id, step) pairs (contract 4)."""
        return self.episode_offsets[np.asarray(episode)] + np.asarray(step)

    def segments(self) -> QuerySegments:
        """Observations and actions of both segments of every query, joined with label and annotator."""
        obs_space, act_space = self.dataset.observation_space, self.dataset.action_space
        flat_obs = [flatten_steps(obs_space, ep.observations)[:-1] for ep in self.episodes]  # drop o_T
        flat_act = [flatten_steps(act_space, ep.actions) for ep in self.episodes]
        t = self.table
        length = int(t.length.max()) if t.num_queries else 0
        one = _gather(flat_obs, flat_act, t.episode_1, t.start_1, t.length, length)
        two = _gather(flat_obs, flat_act, t.episode_2, t.start_2, t.length, length)
        return QuerySegments(*one, *two, t.label, t.annotator)


def _gather(flat_obs, flat_act, episodes, starts, lengths, length: int):
    q = len(episodes)
    obs = np.zeros((q, length, flat_obs[0].shape[1]), dtype=flat_obs[0].dtype)
    act = np.zeros((q, length, flat_act[0].shape[1]), dtype=flat_act[0].dtype)
    mask = np.zeros((q, length), dtype=bool)
    for i, (e, s, n) in enumerate(zip(episodes.tolist(), starts.tolist(), lengths.tolist(), strict=True)):
        stop = min(s + n, len(flat_act[e]))
        obs[i, : stop - s] = flat_obs[e][s:stop]
        act[i, : stop - s] = flat_act[e][s:stop]
        mask[i, : stop - s] = True
    return obs, act, mask


def load_preference_dataset(dataset_id: str) -> LabelledDataset:
    """Open an installed dataset and its verified preference table (raises if the table does not match)."""
    import minari

    dataset = minari.load_dataset(dataset_id)
    metadata = dataset.storage.metadata
    version = metadata.get("preference_schema_version")
    if version is None and metadata.get("combined_datasets"):
        raise ValueError(
            f"{dataset_id}: no preference table: it was made by minari.combine_datasets from "
            f"{list(metadata['combined_datasets'])}, which does not copy data/{table.FILE_NAME}; use "
            "risky_envs.datasets.combine_datasets, which merges the tables too"
        )
    if version != table.SCHEMA_VERSION:
        raise ValueError(f"{dataset_id}: preference_schema_version is {version!r}, this reader knows 1")
    path = dataset.storage.data_path / metadata["preference_file"]
    digest = hashlib.sha256(path.read_bytes()).hexdigest()
    if digest != metadata["preference_sha256"]:
        raise ValueError(f"{path}: sha256 {digest} does not match the metadata's {metadata['preference_sha256']}")
    prefs = table.read_csv(path)
    if prefs.num_queries and (
        prefs.episode_1.max() >= dataset.total_episodes or prefs.episode_2.max() >= dataset.total_episodes
    ):
        raise ValueError(f"{path}: an episode id is >= the dataset's {dataset.total_episodes} episodes")
    episodes = dataset.storage.get_episode_metadata(range(dataset.total_episodes))
    _check_segments(path, prefs, np.asarray([int(m["total_steps"]) for m in episodes], dtype=np.int64))
    return LabelledDataset(dataset, prefs, json.loads(metadata["preference_annotators"]))


def _check_segments(path, prefs: table.PreferenceTable, episode_lengths: np.ndarray) -> None:
    """Every segment lies in its episode, or starts at 0 of an episode shorter than the segment (datasets/README)."""
    for side in (1, 2):
        episode, start = getattr(prefs, f"episode_{side}"), getattr(prefs, f"start_{side}")
        steps = episode_lengths[episode]
        bad = ~((start + prefs.length <= steps) | ((steps < prefs.length) & (start == 0)))
        if bad.any():
            row = int(np.argmax(bad))
            raise ValueError(
                f"{path}:{row + 2}: segment {side} (episode {episode[row]}, start {start[row]}, length "
                f"{prefs.length[row]}) runs past the episode's {steps[row]} steps"
            )
