"""Atomic installs under Minari's datasets root: a per-id lock, a hidden staging folder, one rename.

Layout under the root (``$MINARI_DATASETS_PATH`` or ``~/.minari/datasets``)::

    <namespace>/<name>-vN/data/...     installed datasets (what Minari lists)
    <namespace>/<name>-vN/.checksums.json   each file's sha256, size, mtime at install (:mod:`.integrity`)
    .staging/<slug>.<pid>.<random>/    builds and downloads in progress (hidden: Minari skips dot folders)
    .locks/<slug>.lock                 one fcntl lock file per dataset id

A build or download writes everything into its staging folder and then renames the finished dataset folder
into place, so a process killed midway leaves no dataset listed (only a stale staging folder, removed by the
next build of that id). Holding the id's lock while staging and renaming keeps two concurrent builds of one id
from interleaving: the second waits, then finds the dataset installed.
"""

from __future__ import annotations

import contextlib
import fcntl
import os
import shutil
import tempfile
import threading
from collections.abc import Iterator
from pathlib import Path

from risky_envs._atomic import write_text_atomic
from risky_envs.datasets import integrity
from risky_envs.datasets.recipe import DATASET_ID_PATTERN

_ENV_LOCK = threading.Lock()  # MINARI_DATASETS_PATH is process-global: one redirect at a time


def datasets_root() -> Path:
    """Minari's datasets root (created if missing)."""
    root = Path(os.environ.get("MINARI_DATASETS_PATH") or Path.home() / ".minari" / "datasets")
    root.mkdir(parents=True, exist_ok=True)
    return root.resolve()


def check_dataset_id(dataset_id: str) -> str:
    """Return ``dataset_id`` if it is ``namespace/name-vN`` with no path tricks, else raise ValueError."""
    if not isinstance(dataset_id, str) or not DATASET_ID_PATTERN.match(dataset_id):
        raise ValueError(f"dataset id must look like 'namespace/name-vN', got {dataset_id!r}")
    return dataset_id


def dataset_dir(dataset_id: str, root: Path | None = None) -> Path:
    """Folder of an installed dataset (Minari's ``get_dataset_path``)."""
    return (root or datasets_root()) / check_dataset_id(dataset_id)


def is_installed(dataset_id: str, root: Path | None = None) -> bool:
    """True when the dataset folder holds Minari's ``data/metadata.json``."""
    return (dataset_dir(dataset_id, root) / "data" / "metadata.json").is_file()


def installed_ids(root: Path | None = None) -> list[str]:
    """Ids of the datasets installed under the root (dot folders, i.e. staging and locks, left out), sorted."""
    root = root or datasets_root()
    ids = []
    for meta in root.rglob("data/metadata.json"):
        rel = meta.parent.parent.relative_to(root).as_posix()
        if not any(part.startswith(".") for part in rel.split("/")) and DATASET_ID_PATTERN.match(rel):
            ids.append(rel)
    return sorted(ids)


def _slug(dataset_id: str) -> str:
    return check_dataset_id(dataset_id).replace("/", "__")


@contextlib.contextmanager
def id_lock(dataset_id: str, root: Path | None = None) -> Iterator[None]:
    """Exclusive ``fcntl.flock`` on ``.locks/<slug>.lock``; blocks until the other holder releases it."""
    locks = (root or datasets_root()) / ".locks"
    locks.mkdir(exist_ok=True)
    with open(locks / f"{_slug(dataset_id)}.lock", "a") as handle:
        fcntl.flock(handle, fcntl.LOCK_EX)
        try:
            yield
        finally:
            fcntl.flock(handle, fcntl.LOCK_UN)


@contextlib.contextmanager
def staging_dir(dataset_id: str, root: Path | None = None) -> Iterator[Path]:
    """A fresh staging folder for ``dataset_id``, removed on exit. Call with :func:`id_lock` held.

    Stale staging folders of the same id (left by a killed process) are removed first: the lock says no live
    process is using them.
    """
    base = (root or datasets_root()) / ".staging"
    base.mkdir(exist_ok=True)
    slug = _slug(dataset_id)
    for stale in base.glob(f"{slug}.*"):
        shutil.rmtree(stale, ignore_errors=True)
    path = Path(tempfile.mkdtemp(prefix=f"{slug}.{os.getpid()}.", dir=base))
    try:
        yield path
    finally:
        shutil.rmtree(path, ignore_errors=True)


def install_staged(staged: Path, dataset_id: str, root: Path | None = None) -> Path:
    """Record the checksums of the finished dataset folder ``staged``, then rename it to its place under the root
    (atomic: one rename)."""
    root = root or datasets_root()
    target = dataset_dir(dataset_id, root)
    if target.exists():
        raise FileExistsError(f"dataset {dataset_id} is already installed at {target}")
    target.parent.mkdir(parents=True, exist_ok=True)
    _ensure_namespaces(dataset_id, root)
    integrity.record(staged)
    os.rename(staged, target)
    return target


def _ensure_namespaces(dataset_id: str, root: Path) -> None:
    """Give each namespace folder Minari's ``namespace_metadata.json`` (what ``create_namespace`` writes)."""
    parts = dataset_id.split("/")[:-1]
    for depth in range(1, len(parts) + 1):
        meta = root.joinpath(*parts[:depth], "namespace_metadata.json")
        if not meta.exists():
            write_text_atomic(meta, "{}")


@contextlib.contextmanager
def minari_root(path: Path) -> Iterator[None]:
    """Point Minari at ``path`` as its datasets root while inside (so its own API writes into staging)."""
    with _ENV_LOCK:
        old = os.environ.get("MINARI_DATASETS_PATH")
        os.environ["MINARI_DATASETS_PATH"] = str(path)
        try:
            yield
        finally:
            if old is None:
                os.environ.pop("MINARI_DATASETS_PATH", None)
            else:
                os.environ["MINARI_DATASETS_PATH"] = old
