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


def read_csv(path: Path) -> PreferenceTable:
    """Parse and validate a schema-1 table; errors name the row and column."""
    with open(path, newline="") as handle:
        reader = csv.reader(handle)
        header = tuple(next(reader, ()))
        if header != HEADER:
            raise ValueError(f"{path}: header must be {','.join(HEADER)}, got {','.join(header)}")
        rows = []
        for line_no, row in enumerate(reader, start=2):
            if len(row) != len(HEADER):
                raise ValueError(f"{path}:{line_no}: expected {len(HEADER)} columns, got {len(row)}")
            try:
                values = tuple(float(v) if n == "label" else int(v) for n, v in zip(HEADER, row, strict=True))
            except ValueError as err:
                raise ValueError(f"{path}:{line_no}: {err}") from None
            if not 0.0 <= values[5] <= 1.0:
                raise ValueError(f"{path}:{line_no}: label must be in [0, 1], got {row[5]}")
            rows.append(values)
    return PreferenceTable.from_rows(rows)
