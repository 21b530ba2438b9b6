"""Load the Uni-RLHF / Preference Transformer label format: start-index pickles over flat D4RL-style arrays.

A label set is three pickled lists or arrays of one length ``M``: the flat start index of segment 1, the flat start
index of segment 2 (into ``observations``/``actions``), and labels with Uni-RLHF's convention
``0`` = segment 1 better, ``1`` = segment 2 better, ``-1`` = equally good (mapped to 0.5). Episodes are delimited by
``terminals`` (and ``timeouts`` where given): an episode ends after every step where either is true, and after
the last step.

Pickle files can run code when loaded: only load label files you trust. ``expected_sha256`` checks them first.
"""

from __future__ import annotations

import hashlib
import os
import pathlib
import pickle

import numpy as np

from drlhf_algos.preferences.data import PreferenceData, PreferenceDataError, PrivilegedSignals

__all__ = ["from_uni_rlhf"]

_UNI_RLHF_LABELS = {0: 1.0, 1: 0.0, -1: 0.5}


def _load_field(name: str, value, expected_sha256: dict | None) -> np.ndarray:
    if isinstance(value, str | os.PathLike):
        raw = pathlib.Path(value).read_bytes()
        if expected_sha256 and name in expected_sha256 and hashlib.sha256(raw).hexdigest() != expected_sha256[name]:
            raise PreferenceDataError(f"{name}: {os.fspath(value)} does not match its expected sha256")
        value = pickle.loads(raw)  # noqa: S301 - the documented format is pickle; see module docstring
    try:
        array = np.asarray(value).reshape(-1)
    except (TypeError, ValueError) as err:
        raise PreferenceDataError(f"{name}: not a flat list or array ({err})") from err
    if array.dtype.kind not in "iuf":
        raise PreferenceDataError(f"{name}: expected numbers, got dtype {array.dtype}")
    if array.dtype.kind == "f" and (not np.all(np.isfinite(array)) or np.any(array != np.round(array))):
        raise PreferenceDataError(f"{name}: expected integers, found NaN or fractional values")
    return array.astype(np.int64)


def _episode_lengths(terminals: np.ndarray, timeouts: np.ndarray | None) -> np.ndarray:
    ends = np.asarray(terminals, dtype=bool).copy()
    if timeouts is not None:
        if np.shape(timeouts) != ends.shape:
            raise PreferenceDataError(f"timeouts: expected shape {ends.shape}, got {np.shape(timeouts)}")
        ends |= np.asarray(timeouts, dtype=bool)
    ends[-1] = True
    last = np.flatnonzero(ends)
    return np.diff(np.concatenate([[-1], last])).astype(np.int64)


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
        rewards: optional (N,) true rewards, kept as privileged (NOT for preference-only methods).
        expected_sha256: optional ``{"indices_1"|"indices_2"|"labels": hex}`` checked against the files.
    """
    observations = np.asarray(observations, dtype=np.float32)
    if observations.ndim != 2:
        raise PreferenceDataError(f"observations: expected (N, obs_dim), got shape {observations.shape}")
    n = observations.shape[0]
    if np.shape(terminals) != (n,):
        raise PreferenceDataError(f"terminals: expected shape ({n},), got {np.shape(terminals)}")
    starts = [
        _load_field(name, value, expected_sha256)
        for name, value in (("indices_1", indices_1), ("indices_2", indices_2))
    ]
    raw_labels = _load_field("labels", labels, expected_sha256)
    if not starts[0].shape == starts[1].shape == raw_labels.shape:
        raise PreferenceDataError(
            f"labels: indices_1, indices_2, labels differ in length "
            f"({starts[0].size}, {starts[1].size}, {raw_labels.size})"
        )
    bad = ~np.isin(raw_labels, list(_UNI_RLHF_LABELS))
    if bad.any():
        raise PreferenceDataError(f"labels: value {raw_labels[bad][0]} at row {int(np.argmax(bad))} is not 0, 1 or -1")
    lengths = _episode_lengths(np.asarray(terminals), timeouts)
    offsets = np.concatenate([[0], np.cumsum(lengths)])
    pair_episodes, pair_starts = [], []
    for name, flat in zip(("indices_1", "indices_2"), starts, strict=True):
        if flat.size and (flat.min() < 0 or flat.max() >= n):
            row = int(np.argmax((flat < 0) | (flat >= n)))
            raise PreferenceDataError(f"{name}: start index outside [0, {n}) at row {row}")
        episode = np.searchsorted(offsets, flat, side="right") - 1
        pair_episodes.append(episode)
        pair_starts.append(flat - offsets[episode])
    truncations = np.zeros(n, dtype=bool)
    if timeouts is not None:
        truncations = np.asarray(timeouts, dtype=bool) & ~np.asarray(terminals, dtype=bool)
    truncations[-1] |= not bool(np.asarray(terminals)[-1])
    return PreferenceData(
        observations=observations,
        actions=np.asarray(actions, dtype=np.int64 if num_actions is not None else np.float32),
        episode_lengths=lengths,
        terminations=np.asarray(terminals, dtype=bool),
        truncations=truncations,
        pair_episodes=np.stack(pair_episodes, axis=1),
        pair_starts=np.stack(pair_starts, axis=1),
        segment_length=int(segment_length),
        labels=np.vectorize(_UNI_RLHF_LABELS.get, otypes=[np.float64])(raw_labels) if raw_labels.size else np.zeros(0),
        annotators=np.zeros(raw_labels.size, dtype=np.int64),
        num_actions=num_actions,
        annotator_specs=({"name": "uni_rlhf", "params": {}},),
        privileged=None if rewards is None else PrivilegedSignals(rewards=np.asarray(rewards, dtype=np.float64)),
    )
