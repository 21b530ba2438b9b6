"""A Minari dataset's files checked against the checksums recorded at install, and its content digest.

The record is ``<dataset folder>/.checksums.json`` (``{"format": 1, "files": {path: {"sha256", "size",
"mtime_ns"}}}``, written down in ``datasets/README.md``); ``risky-envs`` writes it when it installs a dataset, and
a dataset without one (installed by Minari itself, or before records were kept) gets it on first load here. A
file with the recorded size and mtime counts as unchanged (the fast path); any other, or every file with
``full=True``, is hashed again. A changed ``data/main_data.hdf5`` is refused, naming the file: nothing else
vouches for its bytes. A changed preference table is accepted when ``preference_sha256`` in the metadata matches
it, and a changed ``metadata.json`` when it parses (a relabelled dataset is new content, not a corrupt one); the
record is then updated, and the digest changes with it, so no run or cache made on the old content is reused.
"""

from __future__ import annotations

import hashlib
import json
import os
from pathlib import Path

from drlhf_algos._atomic import write_text_atomic
from drlhf_algos.preferences.data import PreferenceDataError

__all__ = ["RECORD_FILE", "DatasetIntegrityError", "dataset_digest", "dataset_folder", "verify_folder"]

RECORD_FILE = ".checksums.json"
RECORD_FORMAT = 1


class DatasetIntegrityError(PreferenceDataError):
    """An installed dataset file does not match the checksum recorded for it."""


def dataset_folder(dataset_id: str) -> Path | None:
    """The folder of ``dataset_id`` under Minari's datasets root, or None when it is not installed there."""
    root = Path(os.environ.get("MINARI_DATASETS_PATH") or Path.home() / ".minari" / "datasets")
    if not isinstance(dataset_id, str) or ".." in dataset_id.split("/"):
        return None
    folder = root / dataset_id
    return folder if (folder / "data" / "metadata.json").is_file() else None


def _entry(path: Path) -> dict:
    digest = hashlib.sha256()
    with open(path, "rb") as handle:
        for block in iter(lambda: handle.read(1 << 20), b""):
            digest.update(block)
    stat = path.stat()
    return {"sha256": digest.hexdigest(), "size": stat.st_size, "mtime_ns": stat.st_mtime_ns}


def _files(folder: Path) -> list[str]:
    """The dataset's files, leaving out the record and the temporary files of its atomic writes."""
    names = (p for p in folder.rglob("*") if p.is_file() and p.name != RECORD_FILE)
    return sorted(p.relative_to(folder).as_posix() for p in names if not p.name.startswith(f".{RECORD_FILE}."))


def _read_record(folder: Path) -> dict | None:
    try:
        data = json.loads((folder / RECORD_FILE).read_text())
    except (OSError, json.JSONDecodeError):
        return None
    ok = isinstance(data, dict) and data.get("format") == RECORD_FORMAT and isinstance(data.get("files"), dict)
    return data["files"] if ok else None


def _vouched(folder: Path, rel: str, sha256: str) -> bool:
    try:
        metadata = json.loads((folder / "data" / "metadata.json").read_text())
    except (OSError, json.JSONDecodeError):
        return False
    if rel == "data/metadata.json":
        return isinstance(metadata, dict)
    return rel == f"data/{metadata.get('preference_file')}" and metadata.get("preference_sha256") == sha256


def verify_folder(folder: str | os.PathLike, dataset_id: str, full: bool = False) -> str:
    """Check a dataset folder against its record (see the module docstring); returns its content digest."""
    folder = Path(folder)
    files = _read_record(folder)
    changed = files is None
    files = {} if files is None else files
    rebuild = f"delete {folder} and reinstall it (`risky-envs datasets build {dataset_id}` or `... download`)"
    for rel in sorted(set(files) | set(_files(folder))):
        path, old = folder / rel, files.get(rel)
        if not path.is_file():
            raise DatasetIntegrityError(f"{path} is missing from dataset {dataset_id}: {rebuild}")
        stat = path.stat()
        if not full and old and (stat.st_size, stat.st_mtime_ns) == (old.get("size"), old.get("mtime_ns")):
            continue
        new = _entry(path)
        if old and new["sha256"] != old.get("sha256") and not _vouched(folder, rel, new["sha256"]):
            raise DatasetIntegrityError(
                f"{path} of dataset {dataset_id} does not match the checksum recorded when it was installed "
                f"(sha256 {new['sha256'][:16]}..., recorded {str(old.get('sha256'))[:16]}...): the file is "
                f"corrupted or was replaced; {rebuild}"
            )
        changed = changed or new != old
        files[rel] = new
    if changed:
        try:
            text = json.dumps({"format": RECORD_FORMAT, "files": dict(sorted(files.items()))}, indent=1)
            write_text_atomic(folder / RECORD_FILE, text + "\n")
        except OSError:  # a read-only install is still checked, only not faster next time
            pass
    lines = "".join(f"{rel}:{files[rel]['sha256']}\n" for rel in sorted(files))
    return hashlib.sha256(lines.encode()).hexdigest()[:16]


def dataset_digest(dataset_id: str, full: bool = False) -> str | None:
    """The content digest of an installed dataset, its files checked (:func:`verify_folder`); None when
    ``dataset_id`` is not installed under Minari's root (a method that never reads it may still run)."""
    folder = dataset_folder(dataset_id)
    return None if folder is None else verify_folder(folder, dataset_id, full)
