"""The package's one atomic-write helper: a crash leaves the old file or the new one, never a part.

Write into the temporary path :func:`atomic_path` yields (any writer: ``open``, ``np.savez``, a PNG or CSV
writer); when the block succeeds the file is flushed to disk (``fsync``), moved onto the target with
``os.replace`` and the folder entry is synced too. The file is created under the user's umask like any other file
(not ``tempfile.mkstemp``'s private 0600), so datasets, manifests and exports can be shared.
"""

from __future__ import annotations

import json
import os
import secrets
from collections.abc import Iterator
from contextlib import contextmanager
from pathlib import Path

__all__ = ["atomic_path", "write_json_atomic", "write_text_atomic"]


def _fsync(path: Path, directory: bool = False) -> None:
    fd = os.open(path, os.O_RDONLY | (getattr(os, "O_DIRECTORY", 0) if directory else 0))
    try:
        os.fsync(fd)
    except OSError:  # some filesystems cannot sync a folder
        if not directory:
            raise
    finally:
        os.close(fd)


@contextmanager
def atomic_path(path: str | os.PathLike) -> Iterator[Path]:
    """A temporary path next to ``path`` to write to; synced and moved onto ``path`` if the block succeeds."""
    path = Path(path)
    path.parent.mkdir(parents=True, exist_ok=True)
    tmp = path.with_name(f".{path.name}.{os.getpid()}.{secrets.token_hex(4)}.tmp")
    try:
        yield tmp
        _fsync(tmp)
        os.replace(tmp, path)
        _fsync(path.parent, directory=True)
    finally:
        tmp.unlink(missing_ok=True)


def write_text_atomic(path: str | os.PathLike, text: str) -> None:
    """Write ``text`` (UTF-8, newlines as given) to ``path`` atomically."""
    with atomic_path(path) as tmp, open(tmp, "x", encoding="utf-8", newline="") as f:
        f.write(text)


def write_json_atomic(path: str | os.PathLike, payload) -> None:
    """Write ``payload`` as indented, key-sorted JSON to ``path`` atomically."""
    write_text_atomic(path, json.dumps(payload, indent=1, sort_keys=True))
