"""Reading a results folder written by the harness: validated run records, grouped into tables.

A results folder holds one subfolder per run key with a ``result.json`` (see
:mod:`drlhf_algos.benchmark.execute`; format-1 files, without config and successes, are read too), and may hold
its runs packed into one file, ``runs.jsonl.xz`` (:mod:`.packed`; a committed study keeps its runs so), or both.
:func:`pack_results` packs a folder's runs, :func:`unpack_results` writes them back as folders. Runs are grouped
into one table per (env id, env kwargs, dataset id, preset) and, within it, one row per method (with its config
overrides, if any); the seeds of a row are its runs. Rows follow the method registry's order. Runs of one
dataset id made on different contents (``spec.dataset_digest``: the dataset was rebuilt or relabelled) go to
separate tables, titled with the content; records written before digests were kept count as content
"unrecorded", and split off only when runs of that id with a recorded content are beside them.
"""

from __future__ import annotations

import dataclasses
import json
import math
import os
from dataclasses import dataclass
from pathlib import Path

import numpy as np

from drlhf_algos._atomic import atomic_path, write_json_atomic, write_text_atomic  # noqa: F401  (what studies write with)
from drlhf_algos.benchmark.api import RESULT_FILE
from drlhf_algos.benchmark.packed import PACKED_FILE, read_packed, write_packed
from drlhf_algos.benchmark.registry import method_order


class ResultsError(ValueError):
    """A results folder or ``result.json`` that cannot be used; the message names the file and the field."""


@dataclass(frozen=True, order=True)
class TableKey:
    """What the runs of one table share."""

    env_id: str
    """The env id without a ``module:`` prefix (older results recorded ``risky_envs:RiskyGridworld-v0``)."""
    env_kwargs: str
    """Canonical JSON of the evaluation env kwargs."""
    dataset_id: str
    preset: str
    content: str = ""
    """The dataset content digest, set only where runs of one dataset id were made on different contents."""

    def title(self) -> str:
        kwargs = ", ".join(f"{k}={v}" for k, v in json.loads(self.env_kwargs).items())
        content = f" (content {self.content})" if self.content else ""
        return f"{self.env_id}{f' ({kwargs})' if kwargs else ''}, {self.dataset_id}{content}, preset {self.preset}"

    def slug(self) -> str:
        """A file-name-safe name of the table, e.g. ``RiskyGridworld-v0_layout-1_quick``."""
        kwargs = [f"{k}-{v}" for k, v in json.loads(self.env_kwargs).items()]
        text = "_".join([self.env_id, *kwargs, self.preset, *([self.content] if self.content else [])])
        return "".join(ch if ch.isalnum() or ch in "-." else "_" for ch in text)


@dataclass(frozen=True)
class RunRecord:
    """One finished run, as read from its ``result.json``."""

    path: Path
    """The ``result.json`` it was read from, or ``FOLDER/runs.jsonl.xz#KEY`` (named in error messages)."""
    env_id: str
    dataset_id: str
    method: str
    seed: int
    preset: str
    env_kwargs: dict
    overrides: dict
    episode_rewards: np.ndarray  # (n_episodes,)
    episode_violations: np.ndarray  # (n_episodes,)
    episode_successes: np.ndarray | None  # (n_episodes,) bool, where the env reports success
    extra: dict
    """The method's JSON-plain extras (curves, trajectories, reward maps, geometry, stage times)."""
    wall_time_s: float
    dataset_digest: str = ""
    """``spec.dataset_digest``: the content the run was made on; empty in records from before digests were kept."""
    config: dict = dataclasses.field(default_factory=dict)
    """``spec.config``: the method's resolved config as stored; empty for a method without a config tree."""

    @property
    def table_key(self) -> TableKey:
        env = self.env_id.rpartition(":")[2]
        return TableKey(env, json.dumps(self.env_kwargs, sort_keys=True), self.dataset_id, self.preset)

    @property
    def row_label(self) -> str:
        """The method name, plus its overrides in brackets when it has any."""
        if not self.overrides:
            return self.method
        return f"{self.method} [{', '.join(f'{k}={v}' for k, v in sorted(self.overrides.items()))}]"


def _type_name(types: tuple[type, ...]) -> str:
    return {int: "an integer", float: "a number", str: "a string", dict: "an object"}[types[-1]]


def _field(data: dict, name: str, types: tuple[type, ...], path: Path, prefix: str = ""):
    if name not in data:
        raise ResultsError(f"{path}: missing field '{prefix}{name}'")
    value = data[name]
    if isinstance(value, bool) or not isinstance(value, types):
        raise ResultsError(f"{path}: field '{prefix}{name}' must be {_type_name(types)}, got {value!r:.60}")
    return value


def is_finite_number(value) -> bool:
    """An int or float (not a bool) that is neither infinite nor NaN."""
    return isinstance(value, int | float) and not isinstance(value, bool) and math.isfinite(value)


def number_list(data: dict, name: str, path: Path, prefix: str = "", allow_empty: bool = False) -> np.ndarray:
    """``data[name]`` as a float array, or a :class:`ResultsError` naming the field: a list of finite numbers."""
    if name not in data:
        raise ResultsError(f"{path}: missing field '{prefix}{name}'")
    values = data[name]
    bad = not isinstance(values, list) or (not values and not allow_empty)
    if not bad:
        bad = not all(map(is_finite_number, values))
    if bad:
        raise ResultsError(f"{path}: field '{prefix}{name}' must be a non-empty list of finite numbers")
    return np.asarray(values, dtype=float)


def load_run(path: str | os.PathLike) -> RunRecord:
    """Read and check one ``result.json``."""
    path = Path(path)
    try:
        data = json.loads(path.read_text())
    except (OSError, UnicodeDecodeError, json.JSONDecodeError) as exc:
        raise ResultsError(f"{path}: not a readable JSON file ({exc})") from None
    return record_from_result(data, path)


def record_from_result(data, path: str | os.PathLike) -> RunRecord:
    """Check one result (the object of a ``result.json``); ``path`` names where it came from in errors."""
    path = Path(path)
    if not isinstance(data, dict):
        raise ResultsError(f"{path}: expected a JSON object, got {type(data).__name__}")
    spec = _field(data, "spec", (dict,), path)
    fields = {name: _field(spec, name, (str,), path, "spec.") for name in ("env_id", "dataset_id", "method", "preset")}
    rewards = number_list(data, "episode_rewards", path)
    violations = number_list(data, "episode_violations", path)
    if len(rewards) != len(violations):
        raise ResultsError(
            f"{path}: 'episode_rewards' ({len(rewards)}) and 'episode_violations' ({len(violations)}) differ in length"
        )
    successes = data.get("episode_successes")
    if successes is not None:
        if not (isinstance(successes, list) and len(successes) == len(rewards)):
            raise ResultsError(f"{path}: field 'episode_successes' must be a list of {len(rewards)} booleans")
        if not all(isinstance(s, bool) for s in successes):
            raise ResultsError(f"{path}: field 'episode_successes' must be a list of {len(rewards)} booleans")
        successes = np.asarray(successes, dtype=bool)
    return RunRecord(
        path=path,
        episode_successes=successes,
        seed=_field(spec, "seed", (int,), path, "spec."),
        env_kwargs=_field(spec, "env_kwargs", (dict,), path, "spec."),
        overrides=_field(spec, "overrides", (dict,), path, "spec."),
        episode_rewards=rewards,
        episode_violations=violations,
        extra=_field(data, "extra", (dict,), path),
        wall_time_s=float(_field(data, "wall_time_s", (int, float), path)),
        dataset_digest=spec.get("dataset_digest") if isinstance(spec.get("dataset_digest"), str) else "",
        config=spec.get("config") if isinstance(spec.get("config"), dict) else {},
        **fields,
    )


def _packed(root: Path) -> list[dict]:
    path = root / PACKED_FILE
    try:
        return read_packed(path) if path.is_file() else []
    except ValueError as exc:
        raise ResultsError(str(exc)) from None


def _packed_source(root: Path, key: str) -> Path:
    return Path(f"{root / PACKED_FILE}#{key}")


def load_results(results_dir: str | os.PathLike, preset: str | None = None) -> list[RunRecord]:
    """Every run under ``results_dir/<key>/result.json`` and in ``results_dir/runs.jsonl.xz`` (of ``preset``
    only, if given), checked; a run in both is read once, and an error if the two differ."""
    root = Path(results_dir)
    if not root.is_dir():
        raise ResultsError(f"results folder {root} does not exist")
    paths = sorted(root.glob(f"*/{RESULT_FILE}"))
    packed = _packed(root)
    if not paths and not packed:
        raise ResultsError(
            f"no runs in {root}: expected {root}/<run key>/{RESULT_FILE} files, as `drlhf bench` writes them, "
            f"or {root}/{PACKED_FILE}"
        )
    records = [load_run(p) for p in paths]
    folders = {p.parent.name: p for p in paths}
    for data in packed:
        folder = folders.get(data["key"])
        if folder is not None:
            if json.loads(folder.read_text()) == data:  # one run in both forms (packed with --keep): read once
                continue
            raise ResultsError(f"run {data['key']} differs between {root / PACKED_FILE} and {folder}: remove one")
        records.append(record_from_result(data, _packed_source(root, data["key"])))
    if preset is not None:
        records = [r for r in records if r.preset == preset]
        if not records:
            found = sorted({r.preset for r in load_results(root)})
            raise ResultsError(f"no runs of preset {preset!r} in {root}; its runs have presets {found}")
    return records


def find_result(results_dir: str | os.PathLike, key: str) -> dict | None:
    """The stored result of run ``key``: its ``result.json``, else its line of ``runs.jsonl.xz``; None if neither."""
    root = Path(results_dir)
    path = root / key / RESULT_FILE
    if path.exists():
        try:
            with open(path) as f:
                return json.load(f)
        except (OSError, UnicodeDecodeError, json.JSONDecodeError) as err:
            raise ResultsError(f"{path}: not a readable result ({err}); delete it to make run {key} again") from None
    packed = root / PACKED_FILE
    try:
        return read_packed(packed, key) if packed.is_file() else None
    except ValueError as exc:
        raise ResultsError(str(exc)) from None


def _row_order(label: str) -> tuple:
    return (*method_order(label.partition(" [")[0]), label)


def contents_by_dataset(records: list[RunRecord]) -> dict[str, list[str]]:
    """``{dataset id: its contents}`` for the ids whose runs were made on more than one content ("unrecorded"
    for records without a digest)."""
    contents: dict[str, set[str]] = {}
    for record in records:
        contents.setdefault(record.dataset_id, set()).add(record.dataset_digest or "unrecorded")
    return {d: sorted(c) for d, c in sorted(contents.items()) if len(c) > 1}


def group_runs(records: list[RunRecord]) -> dict[TableKey, dict[str, list[RunRecord]]]:
    """Runs by table (sorted) and row (registry order, then alphabetical), each row's runs sorted by seed."""
    tables: dict[TableKey, dict[str, dict[int, RunRecord]]] = {}
    mixed = contents_by_dataset(records)
    for record in records:
        key = record.table_key
        if record.dataset_id in mixed:
            key = dataclasses.replace(key, content=record.dataset_digest or "unrecorded")
        row = tables.setdefault(key, {}).setdefault(record.row_label, {})
        if record.seed in row:
            raise ResultsError(
                f"{record.path} and {row[record.seed].path} are the same run "
                f"({record.row_label}, seed {record.seed}, {key.title()}): remove one"
            )
        row[record.seed] = record
    return {
        key: {label: [rows[label][s] for s in sorted(rows[label])] for label in sorted(rows, key=_row_order)}
        for key, rows in sorted(tables.items())
    }


def pack_results(results_dir: str | os.PathLike, remove: bool = True) -> Path:
    """Pack every run of ``results_dir`` (its ``<key>/result.json`` files and any earlier pack) into
    ``runs.jsonl.xz``; with ``remove``, delete the packed ``result.json`` files and the folders they leave empty."""
    root = Path(results_dir)
    load_results(root)  # every run checked, and a run both packed and in a folder the same in both
    paths = sorted(root.glob(f"*/{RESULT_FILE}"))
    results = {data["key"]: data for data in _packed(root)}
    for path in paths:
        data = json.loads(path.read_text())
        if data.get("key") != path.parent.name:
            raise ResultsError(f"{path}: field 'key' is {data.get('key')!r}, not its folder's name")
        results[data["key"]] = data
    target = write_packed(root / PACKED_FILE, list(results.values()))
    for path in paths if remove else ():
        path.unlink()
        if not any(path.parent.iterdir()):
            path.parent.rmdir()
    return target


def unpack_results(results_dir: str | os.PathLike) -> list[Path]:
    """Write each packed run back to ``<key>/result.json`` (the bytes ``drlhf bench`` wrote) and remove the pack."""
    root = Path(results_dir)
    packed = _packed(root)
    written = []
    for data in packed:
        path = root / data["key"] / RESULT_FILE
        if path.exists() and json.loads(path.read_text()) != data:
            raise ResultsError(f"{path} differs from its run in {root / PACKED_FILE}: remove one")
        write_json_atomic(path, data)
        written.append(path)
    (root / PACKED_FILE).unlink(missing_ok=True)
    return written
