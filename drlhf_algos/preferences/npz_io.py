"""Plain ``.npz`` files for :class:`PreferenceData`, written atomically and checked by a content hash.

Keys (all numpy arrays; ``()`` marks a 0-d array):

===================== ================ ====================================================================
key                   shape / dtype    meaning
===================== ================ ====================================================================
observations          (N, obs_dim) f4  observation before each step, flat order
actions               (N, act_dim) f4  continuous actions, or (N,) int64 indices when ``num_actions >= 0``
episode_lengths       (E,) int64       steps per episode, flat order
terminations          (N,) bool        episode terminated after this step
truncations           (N,) bool        episode truncated after this step
pair_episodes         (M, 2) int64     episode positions (0..E-1) of segment 1 and segment 2
pair_starts           (M, 2) int64     start steps of segment 1 and segment 2
labels                (M,) float64     probability that segment 1 is preferred (0.5 = tie)
annotators            (M,) int64       annotator id of each label
segment_length        () int64         nominal segment length T
num_actions           () int64         number of discrete actions, -1 for continuous actions
annotator_specs       () str           JSON list of annotator descriptions, index = annotator id
episode_ids           (E,) int64       optional: source episode ids
privileged_rewards    (N,) float64     optional: true rewards (NOT for preference-only methods)
privileged_costs      (N,) float64     optional: true costs (NOT for preference-only methods)
content_sha256        () str           sha256 over every other key (name, dtype, shape, bytes) in sorted order
===================== ================ ====================================================================
"""

from __future__ import annotations

import hashlib
import json
import os

import numpy as np

from drlhf_algos._atomic import atomic_path
from drlhf_algos.preferences.data import PreferenceData, PreferenceDataError, PrivilegedSignals

__all__ = ["from_npz", "save_npz"]

_REQUIRED = (
    "observations",
    "actions",
    "episode_lengths",
    "terminations",
    "truncations",
    "pair_episodes",
    "pair_starts",
    "labels",
    "annotators",
    "segment_length",
    "num_actions",
    "annotator_specs",
)


def _content_hash(arrays: dict[str, np.ndarray]) -> str:
    digest = hashlib.sha256()
    for key in sorted(arrays):
        value = np.ascontiguousarray(arrays[key])
        digest.update(f"{key}|{value.dtype.str}|{value.shape}|".encode())
        digest.update(value.tobytes())
    return digest.hexdigest()


def save_npz(data: PreferenceData, path: str | os.PathLike) -> None:
    """Write ``data`` to ``path`` atomically (a crash leaves the old file or the new one)."""
    arrays = {
        "observations": data.observations,
        "actions": data.actions,
        "episode_lengths": data.episode_lengths,
        "terminations": data.terminations,
        "truncations": data.truncations,
        "pair_episodes": data.pair_episodes,
        "pair_starts": data.pair_starts,
        "labels": data.labels,
        "annotators": data.annotators,
        "segment_length": np.asarray(data.segment_length, dtype=np.int64),
        "num_actions": np.asarray(-1 if data.num_actions is None else data.num_actions, dtype=np.int64),
        "annotator_specs": np.asarray(json.dumps(list(data.annotator_specs))),
    }
    if data.episode_ids is not None:
        arrays["episode_ids"] = data.episode_ids
    if data.privileged is not None and data.privileged.rewards is not None:
        arrays["privileged_rewards"] = data.privileged.rewards
    if data.privileged is not None and data.privileged.costs is not None:
        arrays["privileged_costs"] = data.privileged.costs
    arrays["content_sha256"] = np.asarray(_content_hash(arrays))
    with atomic_path(path) as tmp, open(tmp, "xb") as f:
        np.savez(f, **arrays)


def from_npz(path: str | os.PathLike) -> PreferenceData:
    """Read a file written by :func:`save_npz` (or by hand with the keys above); ``content_sha256`` is checked."""
    with np.load(path, allow_pickle=False) as f:
        arrays = {key: f[key] for key in f.files}
    missing = [key for key in _REQUIRED if key not in arrays]
    if missing:
        raise PreferenceDataError(f"{missing[0]}: missing from {os.fspath(path)}")
    if "content_sha256" in arrays:
        expected = str(arrays.pop("content_sha256"))
        if _content_hash(arrays) != expected:
            raise PreferenceDataError(f"content_sha256: checksum mismatch in {os.fspath(path)} (corrupted file)")
    try:
        specs = tuple(json.loads(str(arrays["annotator_specs"])))
    except json.JSONDecodeError as err:
        raise PreferenceDataError(f"annotator_specs: not valid JSON ({err})") from err
    num_actions = int(arrays["num_actions"])
    privileged = None
    if "privileged_rewards" in arrays or "privileged_costs" in arrays:
        privileged = PrivilegedSignals(arrays.get("privileged_rewards"), arrays.get("privileged_costs"))
    return PreferenceData(
        observations=arrays["observations"],
        actions=arrays["actions"],
        episode_lengths=arrays["episode_lengths"],
        terminations=arrays["terminations"],
        truncations=arrays["truncations"],
        pair_episodes=arrays["pair_episodes"],
        pair_starts=arrays["pair_starts"],
        segment_length=int(arrays["segment_length"]),
        labels=arrays["labels"],
        annotators=arrays["annotators"],
        num_actions=None if num_actions < 0 else num_actions,
        annotator_specs=specs,
        episode_ids=arrays.get("episode_ids"),
        privileged=privileged,
    )
