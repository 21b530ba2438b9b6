"""Load :class:`PreferenceData` from a Minari dataset that carries the preference table (schema version 1).

The table ``preferences.csv`` lies next to Minari's ``main_data.hdf5`` in the dataset's ``data/`` directory, with
header ``episode_1,start_1,episode_2,start_2,length,label,annotator`` (Minari episode ids, 0-based start steps,
nominal segment length, probability that segment 1 is preferred, annotator id). Dataset metadata carries
``preference_schema_version`` (1), ``preference_file``, ``preference_sha256`` (of the file bytes) and
``preference_annotators`` (JSON list of ``{"name", "params"}``).

Observations are flattened per step in Gymnasium's ``flatten`` order (``Dict``/``Tuple`` sub-spaces concatenated
in space order, ``Discrete`` one-hot); discrete actions are kept as indices (one-hot only in batches).
"""

from __future__ import annotations

import csv
import hashlib
import io
import json
import pathlib

import numpy as np

from drlhf_algos.preferences.data import PreferenceData, PreferenceDataError, PrivilegedSignals
from drlhf_algos.preferences.integrity import dataset_folder, verify_folder

__all__ = ["PREFERENCE_COLUMNS", "PREFERENCE_SCHEMA_VERSION", "from_minari", "read_preference_table"]

PREFERENCE_SCHEMA_VERSION = 1
PREFERENCE_COLUMNS = ("episode_1", "start_1", "episode_2", "start_2", "length", "label", "annotator")
PREFERENCE_FILE = "preferences.csv"


def _flatten_observations(space, obs) -> np.ndarray:
    """(T, ...) batched observations of ``space`` as a (T, D) float32 array in Gymnasium's flatten order."""
    from gymnasium import spaces

    if isinstance(space, spaces.Box):
        obs = np.asarray(obs)
        return obs.reshape(obs.shape[0], -1).astype(np.float32)
    if isinstance(space, spaces.Discrete):
        return np.eye(space.n, dtype=np.float32)[np.asarray(obs, dtype=np.int64) - space.start]
    if isinstance(space, spaces.Dict):
        return np.concatenate([_flatten_observations(sub, obs[key]) for key, sub in space.spaces.items()], axis=1)
    if isinstance(space, spaces.Tuple):
        parts = zip(space.spaces, obs, strict=True)
        return np.concatenate([_flatten_observations(sub, part) for sub, part in parts], axis=1)
    raise PreferenceDataError(f"observation_space: unsupported space {space}")


MINIMA = {"episode_1": 0, "start_1": 0, "episode_2": 0, "start_2": 0, "length": 1, "annotator": 0}
"""The least value of each integer column; labels lie in [0, 1]."""


def _parse_field(name: str, value: str, line: int, source: str) -> int | float:
    try:
        number = float(value) if name == "label" else int(value)
    except ValueError:
        raise PreferenceDataError(f"{name}: line {line} of {source} holds {value!r}") from None
    if name == "label" and not 0.0 <= number <= 1.0:
        raise PreferenceDataError(f"label: line {line} of {source} holds {value!r}, outside [0, 1]")
    if name != "label" and number < MINIMA[name]:
        raise PreferenceDataError(f"{name}: line {line} of {source} holds {value!r}, below {MINIMA[name]}")
    return number


def read_preference_table(text: str, source: str) -> dict[str, np.ndarray]:
    """Parse the csv text of a schema-1 table into column arrays; errors name the row and column.

    The same rows are refused as by ``risky_envs.datasets.table.read_csv`` (a test holds both to one set of
    fixtures): a header other than :data:`PREFERENCE_COLUMNS`, a line without 7 fields (a blank one too), a value
    that is not an integer (a number for ``label``), one below :data:`MINIMA`, a label outside [0, 1], and a table
    that mixes segment lengths."""
    reader = csv.reader(io.StringIO(text))
    header = next(reader, None)
    if header is None or tuple(header) != PREFERENCE_COLUMNS:
        raise PreferenceDataError(f"{source}: header must be {','.join(PREFERENCE_COLUMNS)}, got {header}")
    columns = {name: [] for name in PREFERENCE_COLUMNS}
    for line, row in enumerate(reader, start=2):
        if len(row) != len(PREFERENCE_COLUMNS):
            expected = len(PREFERENCE_COLUMNS)
            raise PreferenceDataError(f"{source}: line {line} has {len(row)} fields, expected {expected}")
        for name, value in zip(PREFERENCE_COLUMNS, row, strict=True):
            columns[name].append(_parse_field(name, value, line, source))
    out = {
        name: np.asarray(values, dtype=np.float64 if name == "label" else np.int64) for name, values in columns.items()
    }
    lengths = np.unique(out["length"])
    if lengths.size > 1:
        raise PreferenceDataError(f"length: {source} mixes segment lengths {lengths.tolist()}")
    return out


def missing_table_reason(metadata: dict, dataset_id: str) -> str:
    """Why a dataset has no preference table, and how it was probably lost."""
    combined = metadata.get("combined_datasets")
    if combined:
        return (
            f"dataset {dataset_id} carries no preference table (data/{PREFERENCE_FILE}): it was made by "
            f"minari.combine_datasets from {list(combined)}, which copies the episodes but not the table; "
            "combine them with risky_envs.datasets.combine_datasets, which merges the tables too"
        )
    return (
        f"dataset {dataset_id} carries no preference table: its metadata has no preference_schema_version "
        f"(a dataset built or downloaded by risky-envs has it, with data/{PREFERENCE_FILE}; Minari's own tools "
        "that write a new dataset, such as combine_datasets, do not carry the table over)"
    )


def _preference_metadata(metadata: dict, dataset_id: str) -> tuple[str, str, tuple]:
    version = metadata.get("preference_schema_version")
    if version is None:
        raise PreferenceDataError(f"preference_schema_version: {missing_table_reason(metadata, dataset_id)}")
    if int(version) != PREFERENCE_SCHEMA_VERSION:
        raise PreferenceDataError(f"preference_schema_version: {version} is not supported (only 1)")
    for key in ("preference_file", "preference_sha256", "preference_annotators"):
        if key not in metadata:
            raise PreferenceDataError(f"{key}: missing from the metadata of {dataset_id}")
    try:
        annotators = tuple(json.loads(metadata["preference_annotators"]))
    except (TypeError, json.JSONDecodeError) as err:
        raise PreferenceDataError(f"preference_annotators: not a JSON list ({err})") from err
    return str(metadata["preference_file"]), str(metadata["preference_sha256"]), annotators


def _read_episodes(dataset, ids: np.ndarray) -> dict[str, np.ndarray]:
    obs, final, actions, lengths, terms, truncs, rewards, costs = [], [], [], [], [], [], [], []
    for episode in dataset.iterate_episodes(ids.tolist()):
        flat = _flatten_observations(dataset.observation_space, episode.observations)
        obs.append(flat[:-1])
        final.append(flat[-1])
        actions.append(np.asarray(episode.actions))
        lengths.append(len(episode.actions))
        terms.append(np.asarray(episode.terminations, dtype=bool))
        truncs.append(np.asarray(episode.truncations, dtype=bool))
        rewards.append(np.asarray(episode.rewards, dtype=np.float64))
        cost = episode.infos.get("cost") if isinstance(episode.infos, dict) else None
        if cost is not None:  # Minari keeps the reset info too (T + 1 entries): step t's cost is entry t + 1
            cost = np.asarray(cost, dtype=np.float64).reshape(-1)
            cost = cost[1:] if cost.size == len(episode.actions) + 1 else cost
        costs.append(cost)
    return {
        "observations": np.concatenate(obs),
        "final_observations": np.stack(final),
        "actions": np.concatenate(actions),
        "episode_lengths": np.asarray(lengths, dtype=np.int64),
        "terminations": np.concatenate(terms),
        "truncations": np.concatenate(truncs),
        "rewards": np.concatenate(rewards),
        "costs": None if any(c is None for c in costs) else np.concatenate(costs),
    }


def from_minari(dataset, verify: bool = False) -> PreferenceData:
    """Preference data from a Minari dataset id or ``MinariDataset`` with a schema-1 preference table.

    Checks the files against the checksums recorded at install (:mod:`~drlhf_algos.preferences.integrity`;
    ``verify`` hashes every file again, not only those whose size or mtime changed), the table's sha256 against
    the metadata, the header, every field's type, episode ids, segment bounds and labels. True rewards and
    ``infos["cost"]`` (per step; Minari stores T+1 infos, the reset one is dropped) go to ``privileged`` and are
    NOT for preference-only methods.
    """
    import minari
    from gymnasium import spaces

    if isinstance(dataset, str):
        if dataset_folder(dataset) is None:
            raise PreferenceDataError(
                f"dataset {dataset!r} is not installed under Minari's root ($MINARI_DATASETS_PATH): "
                f"`risky-envs datasets build {dataset}` or `risky-envs datasets download {dataset}` installs it"
            )
        verify_folder(dataset_folder(dataset), dataset, full=verify)
        dataset = minari.load_dataset(dataset)
    else:
        verify_folder(pathlib.Path(dataset.storage.data_path).parent, dataset.id, full=verify)
    metadata = dataset.storage.metadata
    file_name, expected_sha, annotators = _preference_metadata(metadata, dataset.id)
    path = pathlib.Path(dataset.storage.data_path) / file_name
    if not path.is_file():
        raise PreferenceDataError(f"preference_file: {path} does not exist")
    raw = path.read_bytes()
    if hashlib.sha256(raw).hexdigest() != expected_sha:
        raise PreferenceDataError(f"preference_sha256: {path} does not match the checksum in the metadata")
    table = read_preference_table(raw.decode("utf-8"), str(path))
    ids = np.sort(np.asarray(dataset.episode_indices, dtype=np.int64))
    episodes = np.stack([table["episode_1"], table["episode_2"]], axis=1)
    positions = np.searchsorted(ids, episodes).clip(0, ids.size - 1)
    unknown = ids[positions] != episodes
    if unknown.any():
        row, side = (int(v) for v in np.argwhere(unknown)[0])
        raise PreferenceDataError(f"episode_{side + 1}: row {row} names episode {episodes[row, side]}, not in dataset")
    steps = _read_episodes(dataset, ids)
    discrete = isinstance(dataset.action_space, spaces.Discrete)
    actions = (
        steps["actions"].astype(np.int64) - dataset.action_space.start
        if discrete
        else (steps["actions"].reshape(steps["actions"].shape[0], -1).astype(np.float32))
    )
    length = int(table["length"][0]) if table["length"].size else 1
    return PreferenceData(
        observations=steps["observations"],
        actions=actions,
        episode_lengths=steps["episode_lengths"],
        terminations=steps["terminations"],
        truncations=steps["truncations"],
        pair_episodes=positions.astype(np.int64),
        pair_starts=np.stack([table["start_1"], table["start_2"]], axis=1),
        segment_length=length,
        labels=table["label"],
        annotators=table["annotator"],
        num_actions=int(dataset.action_space.n) if discrete else None,
        annotator_specs=annotators,
        episode_ids=ids,
        privileged=PrivilegedSignals(steps["rewards"], steps["costs"]),
        final_observations=steps["final_observations"],
    )
