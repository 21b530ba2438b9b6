"""The typed offline preference data object: transitions with episode boundaries, segment pairs, soft labels.

Transitions are stored flat, episodes concatenated in increasing episode id, steps in order (the flat index of
(episode e, step t) is the sum of the lengths of earlier episodes plus t): the order in which learned rewards are
returned to offline RL learners. A segment is ``length`` consecutive steps ``start .. start + length - 1`` of one
episode; it may run past the episode's end only when the episode is shorter than ``length``, and then ``start`` is 0
and batches pad and mask the missing steps.
"""

from __future__ import annotations

import dataclasses
import functools
from typing import NamedTuple

import numpy as np

__all__ = ["PreferenceData", "PreferenceDataError", "PrivilegedSignals", "SegmentIndex"]


class PreferenceDataError(ValueError):
    """Raised when preference data is malformed; the message names the wrong field."""


@dataclasses.dataclass(frozen=True, eq=False)
class PrivilegedSignals:
    """True per-transition signals kept for evaluation and oracles.

    NOT for preference-only methods: a method that learns from preferences must not read these.
    """

    rewards: np.ndarray | None = None  # (N,) float64 true environment rewards
    costs: np.ndarray | None = None  # (N,) float64 true costs (1.0 for a step in a risky region)


class SegmentIndex(NamedTuple):
    """Unique segments of a preference table (the items of the MAP update)."""

    episodes: np.ndarray  # (S,) int64 episode position (0-based, flat order) of each unique segment
    starts: np.ndarray  # (S,) int64 start step of each unique segment
    pair_items: np.ndarray  # (M, 2) int64 item index of the first and second segment of each pair


def _fail(field: str, message: str) -> None:
    raise PreferenceDataError(f"{field}: {message}")


def _check_int_array(field: str, value: np.ndarray, shape: tuple) -> None:
    if value.shape != shape:
        _fail(field, f"expected shape {shape}, got {value.shape}")
    if value.size and not np.issubdtype(value.dtype, np.integer):
        _fail(field, f"expected integers, got dtype {value.dtype}")


@dataclasses.dataclass(frozen=True, eq=False)
class PreferenceData:
    """Transitions (flat order), episode boundaries, and a table of labelled segment pairs.

    Construct with the fields below; everything is validated on construction and a
    :class:`PreferenceDataError` names the first wrong field.
    """

    observations: np.ndarray  # (N, obs_dim) float32 observation seen before each step's action
    actions: np.ndarray  # (N, act_dim) float32, or (N,) int64 indices when ``num_actions`` is set (discrete)
    episode_lengths: np.ndarray  # (E,) int64 >= 1, in flat order
    terminations: np.ndarray  # (N,) bool
    truncations: np.ndarray  # (N,) bool
    pair_episodes: np.ndarray  # (M, 2) int64 episode positions (0..E-1) of the two segments
    pair_starts: np.ndarray  # (M, 2) int64 start steps of the two segments
    segment_length: int  # nominal segment length T
    labels: np.ndarray  # (M,) float64 in [0, 1]: probability that the first segment is preferred (0.5 tie)
    annotators: np.ndarray  # (M,) int64 annotator id of each label
    num_actions: int | None = None  # number of discrete actions; None for continuous (Box) actions
    annotator_specs: tuple = ()  # annotator descriptions ({"name": ..., "params": ...}), index = annotator id
    episode_ids: np.ndarray | None = None  # (E,) int64 source episode ids (e.g. Minari ids); default 0..E-1
    privileged: PrivilegedSignals | None = None  # true rewards/costs: NOT for preference-only methods
    final_observations: np.ndarray | None = None  # (E, obs_dim) observation after each episode's last step

    def __post_init__(self):
        self._validate_transitions()
        self._validate_pairs()
        if self.privileged is not None:
            for name in ("rewards", "costs"):
                value = getattr(self.privileged, name)
                if value is not None and np.shape(value) != (self.num_transitions,):
                    _fail(f"privileged.{name}", f"expected shape ({self.num_transitions},), got {np.shape(value)}")

    # ----------------------------------------------------------------------------------------------- validation
    def _validate_transitions(self) -> None:
        obs = self.observations
        if not isinstance(obs, np.ndarray) or obs.ndim != 2:
            _fail("observations", f"expected a 2-D array (N, obs_dim), got shape {np.shape(obs)}")
        if not np.all(np.isfinite(obs)):
            _fail("observations", f"non-finite value at flat index {int(np.argmax(~np.isfinite(obs).all(1)))}")
        n = obs.shape[0]
        _check_int_array("episode_lengths", self.episode_lengths, self.episode_lengths.shape)
        if self.episode_lengths.ndim != 1 or self.episode_lengths.size == 0:
            _fail("episode_lengths", "expected a non-empty 1-D array")
        if np.any(self.episode_lengths < 1):
            _fail("episode_lengths", "every episode needs at least one step")
        if int(self.episode_lengths.sum()) != n:
            _fail("episode_lengths", f"sum {int(self.episode_lengths.sum())} != number of observations {n}")
        if self.num_actions is None:
            if self.actions.ndim != 2 or self.actions.shape[0] != n:
                _fail("actions", f"expected shape ({n}, act_dim) for continuous actions, got {self.actions.shape}")
            if not np.all(np.isfinite(self.actions)):
                _fail("actions", "non-finite value")
        else:
            _check_int_array("actions", self.actions, (n,))
            if n and (self.actions.min() < 0 or self.actions.max() >= self.num_actions):
                _fail("actions", f"discrete action outside [0, {self.num_actions})")
        for name in ("terminations", "truncations"):
            value = getattr(self, name)
            if value.shape != (n,) or value.dtype != np.bool_:
                _fail(name, f"expected a bool array of shape ({n},), got {value.dtype} {value.shape}")
        final = self.final_observations
        if final is not None and (np.shape(final) != (self.num_episodes, obs.shape[1]) or not np.isfinite(final).all()):
            _fail("final_observations", f"expected finite (E, obs_dim) = {(self.num_episodes, obs.shape[1])}")
        if self.episode_ids is not None:
            _check_int_array("episode_ids", self.episode_ids, (self.num_episodes,))
            if np.any(np.diff(self.episode_ids) <= 0):
                _fail("episode_ids", "must be strictly increasing (flat order is increasing episode id)")

    def _validate_pairs(self) -> None:
        m = self.labels.shape[0] if self.labels.ndim == 1 else -1
        if m < 0:
            _fail("labels", f"expected a 1-D array, got shape {self.labels.shape}")
        if not isinstance(self.segment_length, int | np.integer) or self.segment_length < 1:
            _fail("segment_length", f"expected a positive int, got {self.segment_length!r}")
        _check_int_array("pair_episodes", self.pair_episodes, (m, 2))
        _check_int_array("pair_starts", self.pair_starts, (m, 2))
        _check_int_array("annotators", self.annotators, (m,))
        bad = ~np.isfinite(self.labels)
        if bad.any():
            _fail("labels", f"NaN or infinite label at row {int(np.argmax(bad))}")
        bad = (self.labels < 0) | (self.labels > 1)
        if bad.any():
            row = int(np.argmax(bad))
            _fail("labels", f"label {self.labels[row]!r} at row {row} is outside [0, 1]")
        if m and self.annotators.min() < 0:
            _fail("annotators", "annotator ids must be >= 0")
        if m and self.annotator_specs and self.annotators.max() >= len(self.annotator_specs):
            _fail("annotators", f"annotator id {int(self.annotators.max())} has no entry in annotator_specs")
        if m == 0:
            return
        if self.pair_episodes.min() < 0 or self.pair_episodes.max() >= self.num_episodes:
            row = int(np.argmax(((self.pair_episodes < 0) | (self.pair_episodes >= self.num_episodes)).any(1)))
            _fail("pair_episodes", f"row {row}: episode outside [0, {self.num_episodes})")
        self._validate_segment_bounds()

    def _validate_segment_bounds(self) -> None:
        lengths = self.episode_lengths[self.pair_episodes]  # (M, 2)
        starts, t = self.pair_starts, self.segment_length
        fits = (starts >= 0) & (starts + t <= lengths)
        short_episode = (lengths < t) & (starts == 0)
        bad = ~(fits | short_episode)
        if bad.any():
            row, side = (int(v) for v in np.argwhere(bad)[0])
            _fail(
                "pair_starts",
                f"row {row}, segment {side + 1}: start {int(starts[row, side])} with length {t} runs outside "
                f"episode {int(self.pair_episodes[row, side])} of {int(lengths[row, side])} steps",
            )

    # ------------------------------------------------------------------------------------------------- views
    @property
    def num_transitions(self) -> int:
        return int(self.observations.shape[0])

    @property
    def num_episodes(self) -> int:
        return int(self.episode_lengths.shape[0])

    @property
    def num_pairs(self) -> int:
        return int(self.labels.shape[0])

    @property
    def obs_dim(self) -> int:
        return int(self.observations.shape[1])

    @property
    def act_dim(self) -> int:
        """Width of the action input of a reward model (``num_actions`` for one-hot discrete actions)."""
        return int(self.num_actions) if self.num_actions is not None else int(self.actions.shape[1])

    @functools.cached_property
    def episode_offsets(self) -> np.ndarray:
        """(E + 1,) int64 flat index of each episode's first step, then N."""
        return np.concatenate([[0], np.cumsum(self.episode_lengths)]).astype(np.int64)

    def next_observations(self) -> np.ndarray:
        """(N, obs_dim) observation after each step: the next step's, or the episode's final observation."""
        if self.final_observations is None:
            _fail("final_observations", "needed for next observations (offline RL) but the source gave none")
        next_obs = np.empty_like(self.observations)
        next_obs[:-1] = self.observations[1:]
        last = self.episode_offsets[1:] - 1
        next_obs[last] = self.final_observations
        return next_obs

    @functools.cached_property
    def segments(self) -> SegmentIndex:
        """Unique segments, identified by (episode, start), and each pair's two item indices."""
        keys = np.stack([self.pair_episodes.reshape(-1), self.pair_starts.reshape(-1)], axis=1)
        if keys.shape[0] == 0:
            empty = np.zeros(0, dtype=np.int64)
            return SegmentIndex(empty, empty, np.zeros((0, 2), dtype=np.int64))
        unique, inverse = np.unique(keys, axis=0, return_inverse=True)
        return SegmentIndex(unique[:, 0].copy(), unique[:, 1].copy(), inverse.reshape(-1, 2).astype(np.int64))

    def with_pairs(self, rows: np.ndarray) -> PreferenceData:
        """The same transitions with only the pairs ``rows`` (e.g. a train/validation split)."""
        rows = np.asarray(rows, dtype=np.int64)
        return dataclasses.replace(
            self,
            pair_episodes=self.pair_episodes[rows],
            pair_starts=self.pair_starts[rows],
            labels=self.labels[rows],
            annotators=self.annotators[rows],
        )
