"""Checksums recorded at install and checked on load, so corrupted bytes are refused instead of used.

An install (build or download) records the sha256, size and mtime of every file of the dataset folder in
``<dataset folder>/.checksums.json`` (format in ``datasets/README.md``; ``drlhf_algos`` reads the same file).
Loading checks each file: same size and mtime is taken as unchanged (the fast path); otherwise, or with
``full=True``, the file is hashed again. A changed ``data/main_data.hdf5`` is an error naming the file: nothing
else vouches for its bytes. ``preferences.csv`` may change when ``preference_sha256`` in the metadata vouches for
the new bytes, and ``metadata.json`` when it still parses (a relabelled dataset is a new content, not a corrupt
one); the record is then updated. A dataset installed before records were kept gets its record on first load.
:func:`content_digest` (16 hex digits over the recorded sha256s) is what run keys and caches are keyed by.
"""

from __future__ import annotations

import hashlib
import json
from pathlib import Path

from risky_envs._atomic import write_text_atomic

RECORD_FILE = ".checksums.json"
RECORD_FORMAT = 1


class IntegrityError(ValueError):
    """An installed dataset file does not match the checksum recorded when it was installed."""


def _sha256(path: Path) -> str:
    digest = hashlib.sha256()
    with open(path, "rb") as handle:
        for block in iter(lambda: handle.read(1 << 20), b""):
            digest.update(block)
    return digest.hexdigest()


def _entry(path: Path, sha256: str | None = None) -> dict:
    stat = path.stat()
    return {"sha256": sha256 or _sha256(path), "size": stat.st_size, "mtime_ns": stat.st_mtime_ns}


def data_files(folder: Path) -> list[str]:
    """Relative posix paths of the dataset's files (the record and its temporary files left out), sorted."""
    files = (p for p in folder.rglob("*") if p.is_file() and not _is_record(p.name))
    return sorted(p.relative_to(folder).as_posix() for p in files)


def _is_record(name: str) -> bool:
    """The record, or a temporary file of an atomic write of it (``.checksums.json.<pid>.<hex>.tmp``)."""
    return name == RECORD_FILE or (name.startswith(f".{RECORD_FILE}.") and name.endswith(".tmp"))


def record(folder: Path) -> dict:
    """Hash every file of ``folder`` and write its record; returns the record's ``files``."""
    files = {rel: _entry(folder / rel) for rel in data_files(folder)}
    write_text_atomic(folder / RECORD_FILE, json.dumps({"format": RECORD_FORMAT, "files": files}, indent=1) + "\n")
    return files


def _vouched(folder: Path, rel: str, sha256: str) -> bool:
    """Whether a changed file's new bytes are vouched for by the metadata (see the module docstring)."""
    try:
        metadata = json.loads((folder / "data" / "metadata.json").read_text())
    except (OSError, json.JSONDecodeError):
        return False
    if rel == "data/metadata.json":
        return isinstance(metadata, dict)
    return rel == f"data/{metadata.get('preference_file')}" and metadata.get("preference_sha256") == sha256


def _read_record(folder: Path) -> dict | None:
    try:
        data = json.loads((folder / RECORD_FILE).read_text())
    except (OSError, json.JSONDecodeError):
        return None
    ok = isinstance(data, dict) and data.get("format") == RECORD_FORMAT and isinstance(data.get("files"), dict)
    return data["files"] if ok else None


def verify(folder: Path, dataset_id: str, full: bool = False) -> dict:
    """Check ``folder`` against its record (writing one if it has none); returns the checked ``files``.

    Raises :class:`IntegrityError` naming the file and how to rebuild when one is missing or changed."""
    files = _read_record(folder)
    if files is None:
        return _try_record(folder)
    rebuild = f"delete {folder} and run `risky-envs datasets build {dataset_id}` (or `download`) to reinstall it"
    changed = False
    for rel in sorted(set(files) | set(data_files(folder))):
        path, old = folder / rel, files.get(rel)
        if not path.is_file():
            raise IntegrityError(f"{path} is missing from dataset {dataset_id}: {rebuild}")
        stat = path.stat()
        if not full and old and (stat.st_size, stat.st_mtime_ns) == (old.get("size"), old.get("mtime_ns")):
            continue
        new = _entry(path)
        if old and new["sha256"] != old.get("sha256") and not _vouched(folder, rel, new["sha256"]):
            raise IntegrityError(
                f"{path} of dataset {dataset_id} does not match the checksum recorded when it was installed "
                f"(sha256 {new['sha256'][:16]}..., recorded {str(old.get('sha256'))[:16]}...): the file is "
                f"corrupted or was replaced; {rebuild}"
            )
        changed = changed or new != old
        files[rel] = new
    if changed:
        _write_record(folder, files)
    return files


def _write_record(folder: Path, files: dict) -> None:
    try:
        payload = json.dumps({"format": RECORD_FORMAT, "files": dict(sorted(files.items()))}, indent=1)
        write_text_atomic(folder / RECORD_FILE, payload + "\n")
    except OSError:  # a read-only install is still checked, only not faster next time
        pass


def _try_record(folder: Path) -> dict:
    try:
        return record(folder)
    except OSError:
        return {rel: _entry(folder / rel) for rel in data_files(folder)}


def content_digest(files: dict) -> str:
    """16 hex digits of the sha256 over the sorted ``path:sha256`` lines of the dataset's files."""
    lines = "".join(f"{rel}:{files[rel]['sha256']}\n" for rel in sorted(files))
    return hashlib.sha256(lines.encode()).hexdigest()[:16]
