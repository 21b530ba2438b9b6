"""The preference table ``preferences.csv`` (schema version 1; written down in ``datasets/README.md``)."""

from __future__ import annotations

import csv
import hashlib
import io
from pathlib import Path
from typing import NamedTuple

import numpy as np

from risky_envs._atomic import atomic_path

SCHEMA_VERSION = 1
FILE_NAME = "preferences.csv"
HEADER = ("episode_1", "start_1", "episode_2", "start_2", "length", "label", "annotator")


class PreferenceTable(NamedTuple):
    """One row per answered query. Segment i covers steps ``start_i .. start_i + length - 1`` of its episode."""

    episode_1: np.ndarray  # (Q,) int64 Minari episode id of segment 1
    start_1: np.ndarray  # (Q,) int64 first step of segment 1
    episode_2: np.ndarray  # (Q,) int64
    start_2: np.ndarray  # (Q,) int64
    length: np.ndarray  # (Q,) int64 nominal segment length
    label: np.ndarray  # (Q,) float64 probability that segment 1 is preferred; 0.5 = tie
    annotator: np.ndarray  # (Q,) int64 annotator id (index into the metadata's preference_annotators)

    @classmethod
    def from_rows(cls, rows: list[tuple]) -> PreferenceTable:
        cols = list(zip(*rows, strict=True)) if rows else [()] * len(HEADER)
        dtypes = [np.float64 if n == "label" else np.int64 for n in HEADER]
        return cls(*(np.asarray(c, dtype=d) for c, d in zip(cols, dtypes, strict=True)))

    @property
    def num_queries(self) -> int:
        return len(self.label)


def to_csv_bytes(table: PreferenceTable) -> bytes:
    """The file's exact bytes: header, then rows; ints in decimal, labels with ``repr`` (round-trips)."""
    out = io.StringIO()
    out.write(",".join(HEADER) + "\n")
    for e1, s1, e2, s2, n, y, a in zip(*table, strict=True):
        out.write(f"{int(e1)},{int(s1)},{int(e2)},{int(s2)},{int(n)},{float(y)!r},{int(a)}\n")
    return out.getvalue().encode("ascii")


def write_csv(path: Path, table: PreferenceTable) -> str:
    """Write atomically (:func:`risky_envs._atomic.atomic_path`); return the sha256 of the bytes written."""
    data = to_csv_bytes(table)
    with atomic_path(path) as tmp:
        tmp.write_bytes(data)
    return hashlib.sha256(data).hexdigest()


MINIMA = {"episode_1": 0, "start_1": 0, "episode_2": 0, "start_2": 0, "length": 1, "annotator": 0}
"""The least value of each integer column; labels lie in [0, 1]."""


def _parse_row(row: list[str], where: str) -> tuple:
    if len(row) != len(HEADER):
        raise ValueError(f"{where}: expected {len(HEADER)} columns, got {len(row)}")
    try:
        values = tuple(float(v) if n == "label" else int(v) for n, v in zip(HEADER, row, strict=True))
    except ValueError as err:
        raise ValueError(f"{where}: {err}") from None
    if not 0.0 <= values[5] <= 1.0:
        raise ValueError(f"{where}: label must be in [0, 1], got {row[5]}")
    for name, value, text in zip(HEADER, values, row, strict=True):
        if name != "label" and value < MINIMA[name]:
            raise ValueError(f"{where}: {name} must be >= {MINIMA[name]}, got {text}")
    return values


def read_csv(path: Path) -> PreferenceTable:
    """Parse and validate a schema-1 table; errors name the row and column.

    The same rows are refused as by ``drlhf_algos.preferences.minari_io.read_preference_table`` (a test holds both
    to one set of fixtures): a header other than :data:`HEADER`, a line without 7 fields (a blank one too), a value
    that is not an integer (a number for ``label``), one below :data:`MINIMA`, a label outside [0, 1], and a table
    that mixes segment lengths."""
    with open(path, newline="", encoding="utf-8") as handle:
        reader = csv.reader(handle)
        header = tuple(next(reader, ()))
        if header != HEADER:
            raise ValueError(f"{path}: header must be {','.join(HEADER)}, got {','.join(header)}")
        rows = [_parse_row(row, f"{path}:{line_no}") for line_no, row in enumerate(reader, start=2)]
    lengths = sorted({row[4] for row in rows})
    if len(lengths) > 1:
        raise ValueError(f"{path}: mixes segment lengths {lengths}")
    return PreferenceTable.from_rows(rows)
