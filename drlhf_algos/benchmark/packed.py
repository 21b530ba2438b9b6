"""A results folder's runs in one compressed file, ``runs.jsonl.xz``: what a repository commits instead of folders.

``drlhf bench`` writes one folder per run (``<key>/result.json``, indented), which is what resuming needs. A study
kept in a repository packs them into one file (:func:`drlhf_algos.benchmark.results.pack_results`, or
``python -m drlhf_algos.benchmark.pack FOLDER``): one line per run holding its ``result.json`` object
unchanged (its ``key`` and every field, trajectories and reward maps included; JSON floats round-trip exactly) as
compact JSON, lines sorted by key, the whole xz-compressed (``xz -dc runs.jsonl.xz`` prints them). Unpacking writes
each line back with :func:`drlhf_algos._atomic.write_json_atomic`, which gives the folder's files byte for byte.
This module is the file format alone (standard library only); :mod:`.results` reads folders and packs alike.
"""

from __future__ import annotations

import json
import lzma
import os
from pathlib import Path

from drlhf_algos._atomic import atomic_path

PACKED_FILE = "runs.jsonl.xz"
"""Name of a results folder's packed runs."""

_CACHE: dict[tuple[str, int, int], dict[str, str]] = {}  # (path, mtime_ns, size) -> key -> line


def encode(results: list[dict]) -> bytes:
    """The packed file's bytes: one compact JSON line per result, sorted by ``key``; the same input, the same bytes."""
    ordered = sorted(results, key=lambda r: r["key"])
    for a, b in zip(ordered, ordered[1:], strict=False):
        if a["key"] == b["key"]:
            raise ValueError(f"{PACKED_FILE}: two results share the key {a['key']}")
    lines = [json.dumps(r, separators=(",", ":"), sort_keys=True) for r in ordered]
    return lzma.compress(("\n".join(lines) + "\n").encode("utf-8"), preset=6)


def write_packed(path: str | os.PathLike, results: list[dict]) -> Path:
    """Write ``results`` (each with a string ``key``) to ``path`` atomically; return the path."""
    for i, result in enumerate(results):
        if not isinstance(result, dict) or not isinstance(result.get("key"), str):
            raise ValueError(f"{path}: result {i} has no string field 'key'")
    data = encode(results)
    with atomic_path(path) as tmp:
        tmp.write_bytes(data)
    return Path(path)


def _index(path: Path) -> dict[str, str]:
    """Key -> JSON line of every run in ``path``, read once per version of the file."""
    stat = path.stat()
    tag = (str(path.resolve()), stat.st_mtime_ns, stat.st_size)
    if tag not in _CACHE:
        try:
            text = lzma.decompress(path.read_bytes()).decode("utf-8")
        except (lzma.LZMAError, UnicodeDecodeError) as exc:
            raise ValueError(f"{path}: not an xz-compressed UTF-8 file ({exc})") from None
        index: dict[str, str] = {}
        for number, line in enumerate(text.splitlines(), start=1):
            try:
                key = json.loads(line).get("key")
            except (json.JSONDecodeError, AttributeError):
                raise ValueError(f"{path}: line {number} is not a JSON object") from None
            if not isinstance(key, str):
                raise ValueError(f"{path}: line {number} has no string field 'key'")
            if key in index:
                raise ValueError(f"{path}: line {number} repeats key {key}")
            index[key] = line
        _CACHE.clear()  # one file at a time: a sweep asks about one results folder
        _CACHE[tag] = index
    return _CACHE[tag]


def packed_keys(path: str | os.PathLike) -> list[str]:
    """The run keys in a packed file, sorted."""
    return sorted(_index(Path(path)))


def read_packed(path: str | os.PathLike, key: str | None = None) -> dict | list[dict] | None:
    """The result of run ``key`` (None if absent), or with no ``key`` every result, sorted by key."""
    index = _index(Path(path))
    if key is not None:
        return json.loads(index[key]) if key in index else None
    return [json.loads(index[k]) for k in sorted(index)]
