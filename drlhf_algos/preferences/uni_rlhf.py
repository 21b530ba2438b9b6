"""Load the Uni-RLHF / Preference Transformer label format: start-index pickles over flat D4RL-style arrays.

A label set is three pickled lists or arrays of ``Q`` rows: the flat start index of segment 1, the flat start
index of segment 2 (into ``observations``/``actions``), and labels, either

- ``(Q,)`` human labels with Uni-RLHF's convention ``0`` = segment 1 better, ``1`` = segment 2 better, ``-1`` =
  equally good (mapped to 0.5), as in Uni-RLHF's crowdsourced files and Preference Transformer's ``label_human``;
- or ``(Q, 2)`` two-column targets ``(p1, p2)`` with ``p1 + p2 = 1`` (``[1, 0]``, ``[0, 1]``, ``[0.5, 0.5]`` or
  soft), as in Clean-Offline-RLHF's scripted ``fake_label`` files; the label is ``p1``.

Episodes: an episode ends after every step where ``terminals`` or ``timeouts`` is true, after the last step,
and, when ``next_observations`` are given, after every step ``i`` whose next observation is not the following
row's observation (``||observations[i + 1] - next_observations[i]|| > 1e-5``, the rule Clean-Offline-RLHF's and
IQL's D4RL loaders use: D4RL's ``qlearning_dataset`` drops each timed-out step, so its arrays mark those episode
ends only this way). A segment ``start .. start + L - 1`` must lie inside one episode, else the query is refused.

Next observations (for offline RL): ``next_observations`` when given. Without them they are derived as
``qlearning_dataset`` does, ``next_observations[i] = observations[i + 1]`` within an episode. The last step of an
episode has no successor in the arrays; ``qlearning_dataset`` drops it when it timed out, but here flat indices
must stay as the label files count them, so it is kept with its own observation as the next one. A terminal step
never bootstraps, so only truncated episodes are affected, and a ``UserWarning`` gives their number.

Pickle files can run code when loaded: only load label files you trust. ``expected_sha256`` checks them first.
"""

from __future__ import annotations

import hashlib
import os
import pathlib
import pickle
import warnings

import numpy as np

from drlhf_algos.preferences.data import PreferenceData, PreferenceDataError, PrivilegedSignals

__all__ = ["from_uni_rlhf"]

_UNI_RLHF_LABELS = {0: 1.0, 1: 0.0, -1: 0.5}
_NEXT_OBS_TOLERANCE = 1e-5


def _load_raw(name: str, value, expected_sha256: dict | None) -> np.ndarray:
    if isinstance(value, str | os.PathLike):
        raw = pathlib.Path(value).read_bytes()
        if expected_sha256 and name in expected_sha256 and hashlib.sha256(raw).hexdigest() != expected_sha256[name]:
            raise PreferenceDataError(f"{name}: {os.fspath(value)} does not match its expected sha256")
        value = pickle.loads(raw)  # noqa: S301 - the documented format is pickle; see module docstring
    try:
        array = np.asarray(value)
    except (TypeError, ValueError) as err:
        raise PreferenceDataError(f"{name}: not a list or array of numbers ({err})") from err
    if array.dtype.kind not in "iuf":
        raise PreferenceDataError(f"{name}: expected numbers, got dtype {array.dtype}")
    return array


def _integers(name: str, array: np.ndarray) -> np.ndarray:
    array = array.reshape(-1)
    if array.dtype.kind == "f" and (not np.all(np.isfinite(array)) or np.any(array != np.round(array))):
        raise PreferenceDataError(f"{name}: expected integers, found NaN or fractional values")
    return array.astype(np.int64)


def _labels(array: np.ndarray) -> np.ndarray:
    """(Q,) 0/1/-1 labels or (Q, 2) targets -> (Q,) probability that segment 1 is preferred."""
    if array.ndim == 2 and array.shape[1] == 2:
        pairs = array.astype(np.float64)
        bad = ~np.isfinite(pairs).all(1) | (pairs < 0).any(1) | (np.abs(pairs.sum(1) - 1.0) > 1e-6)
        if bad.any():
            row = int(np.argmax(bad))
            raise PreferenceDataError(
                f"labels: row {row} of the (Q, 2) labels is {pairs[row].tolist()}; expected (p1, p2) >= 0, p1 + p2 = 1"
            )
        return pairs[:, 0].copy()
    if array.ndim > 1 and not (array.ndim == 2 and array.shape[1] == 1):
        raise PreferenceDataError(f"labels: expected (Q,) labels 0/1/-1 or (Q, 2) targets, got shape {array.shape}")
    flat = array.reshape(-1)
    bad = ~np.isin(flat, list(_UNI_RLHF_LABELS))
    if bad.any():
        row = int(np.argmax(bad))
        raise PreferenceDataError(
            f"labels: value {flat[row]} at row {row} is not 0, 1 or -1 (soft labels: a (Q, 2) array of (p1, p2))"
        )
    raw = flat.astype(np.int64)
    return np.vectorize(_UNI_RLHF_LABELS.get, otypes=[np.float64])(raw) if raw.size else np.zeros(0)


def _episode_ends(terminals, timeouts, observations, next_observations) -> np.ndarray:
    n = observations.shape[0]
    ends = np.asarray(terminals, dtype=bool).copy()
    if timeouts is not None:
        if np.shape(timeouts) != (n,):
            raise PreferenceDataError(f"timeouts: expected shape ({n},), got {np.shape(timeouts)}")
        ends |= np.asarray(timeouts, dtype=bool)
    if next_observations is not None:
        ends[:-1] |= np.linalg.norm(observations[1:] - next_observations[:-1], axis=1) > _NEXT_OBS_TOLERANCE
    ends[-1] = True
    return ends


def _locate(name: str, flat: np.ndarray, offsets: np.ndarray, length: int) -> tuple[np.ndarray, np.ndarray]:
    """Episode and start step of each flat start; refuse a segment that leaves its episode."""
    n = int(offsets[-1])
    if flat.size and (flat.min() < 0 or flat.max() >= n):
        row = int(np.argmax((flat < 0) | (flat >= n)))
        raise PreferenceDataError(f"{name}: start index {int(flat[row])} of query {row} is outside [0, {n})")
    episode = np.searchsorted(offsets, flat, side="right") - 1
    crosses = flat + length > offsets[episode + 1]
    if crosses.any():
        row = int(np.argmax(crosses))
        raise PreferenceDataError(
            f"{name}: query {row}'s segment (flat {int(flat[row])} .. {int(flat[row]) + length - 1}) crosses the "
            f"end of episode {int(episode[row])} (flat {int(offsets[episode[row]])} .. "
            f"{int(offsets[episode[row] + 1]) - 1})"
        )
    return episode, flat - offsets[episode]


def _final_observations(observations, next_observations, ends, terminals) -> np.ndarray:
    last = np.flatnonzero(ends)
    if next_observations is not None:
        return next_observations[last]
    truncated = int((~np.asarray(terminals, dtype=bool)[last]).sum())
    if truncated:
        warnings.warn(
            f"next_observations not given: the last step of {truncated} truncated episode(s) has no successor in "
            "the arrays and gets its own observation as the next one (D4RL's qlearning_dataset drops such steps); "
            "pass next_observations for exact TD targets",
            UserWarning,
            stacklevel=3,
        )
    return observations[last]


def _array(name: str, value, shape: tuple, dtype) -> np.ndarray:
    array = np.asarray(value, dtype=dtype)
    if array.shape != shape:
        raise PreferenceDataError(f"{name}: expected shape {shape}, got {array.shape}")
    return array


def from_uni_rlhf(
    indices_1,
    indices_2,
    labels,
    *,
    observations: np.ndarray,
    actions: np.ndarray,
    terminals: np.ndarray,
    segment_length: int,
    timeouts: np.ndarray | None = None,
    next_observations: np.ndarray | None = None,
    num_actions: int | None = None,
    rewards: np.ndarray | None = None,
    expected_sha256: dict[str, str] | None = None,
) -> PreferenceData:
    """Preference data from Uni-RLHF label files (paths to pickles, or the lists/arrays themselves).

    Args:
        indices_1, indices_2, labels: label files or their contents (see module docstring).
        observations: (N, obs_dim) flat observations; actions: (N, act_dim), or (N,) indices with ``num_actions``.
        terminals: (N,) episode terminated after this step; timeouts: (N,) optional truncation flags.
        segment_length: the query length (Uni-RLHF's ``len_query``).
        next_observations: optional (N, obs_dim), e.g. ``qlearning_dataset``'s; also marks episode ends.
        rewards: optional (N,) true rewards, kept as privileged (NOT for preference-only methods).
        expected_sha256: optional ``{"indices_1"|"indices_2"|"labels": hex}`` checked against the files.
    """
    observations = np.asarray(observations, dtype=np.float32)
    if observations.ndim != 2 or observations.shape[0] == 0:
        raise PreferenceDataError(f"observations: expected (N, obs_dim), got shape {observations.shape}")
    n = observations.shape[0]
    terminals = _array("terminals", terminals, (n,), bool)
    if next_observations is not None:
        next_observations = _array("next_observations", next_observations, observations.shape, np.float32)
    starts = [
        _integers(name, _load_raw(name, v, expected_sha256))
        for name, v in (("indices_1", indices_1), ("indices_2", indices_2))
    ]
    probabilities = _labels(_load_raw("labels", labels, expected_sha256))
    if not starts[0].shape == starts[1].shape == probabilities.shape:
        raise PreferenceDataError(
            f"labels: indices_1, indices_2, labels differ in length "
            f"({starts[0].size}, {starts[1].size}, {probabilities.size})"
        )
    length = int(segment_length)
    ends = _episode_ends(terminals, timeouts, observations, next_observations)
    offsets = np.concatenate([[0], np.flatnonzero(ends) + 1]).astype(np.int64)
    located = [
        _locate(name, flat, offsets, length) for name, flat in zip(("indices_1", "indices_2"), starts, strict=True)
    ]
    return PreferenceData(
        observations=observations,
        actions=np.asarray(actions, dtype=np.int64 if num_actions is not None else np.float32),
        episode_lengths=np.diff(offsets),
        terminations=terminals,
        truncations=ends & ~terminals,
        pair_episodes=np.stack([episode for episode, _ in located], axis=1),
        pair_starts=np.stack([start for _, start in located], axis=1),
        segment_length=length,
        labels=probabilities,
        annotators=np.zeros(probabilities.size, dtype=np.int64),
        num_actions=num_actions,
        annotator_specs=({"name": "uni_rlhf", "params": {}},),
        privileged=None if rewards is None else PrivilegedSignals(rewards=np.asarray(rewards, dtype=np.float64)),
        final_observations=_final_observations(observations, next_observations, ends, terminals),
    )
