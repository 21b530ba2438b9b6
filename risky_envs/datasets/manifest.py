"""Checksums of built datasets and the pinned manifest ``datasets/manifest.json``.

A manifest entry pins, for one dataset id, the sha256 and size of every file under the dataset folder (paths
relative to it, e.g. ``data/main_data.hdf5``), a content hash over the episode arrays and the preference table
(independent of HDF5's byte layout) and the library versions the files were built with. HDF5 files are
byte-reproducible here (h5py writes no timestamps unless ``track_times`` is asked for, and Minari never asks),
so the file hashes are what downloads are verified against. MuJoCo's output changes between releases, so a
rebuild matches only on the recorded versions: :func:`stack_warning` says when the installed ones differ.
"""

from __future__ import annotations

import hashlib
import importlib.metadata
import json
from pathlib import Path, PurePosixPath

import numpy as np

from risky_envs._atomic import write_text_atomic
from risky_envs.datasets.integrity import data_files

MANIFEST_FORMAT = 1
LIBRARIES = ("gymnasium", "gymnasium-robotics", "mujoco", "minari", "h5py", "numpy", "risky-rlhf")
CONSTRAINTS = "constraints/datasets.txt"
"""The pip constraints file (in the source tree) pinning the versions the published manifest was built with."""


def library_versions() -> dict[str, str]:
    """Installed versions of the libraries a dataset's bytes depend on."""
    versions = {}
    for name in LIBRARIES:
        try:
            versions[name] = importlib.metadata.version(name)
        except importlib.metadata.PackageNotFoundError:
            versions[name] = "not installed"
    return versions


def version_mismatches(pinned: dict[str, str], installed: dict[str, str] | None = None) -> dict[str, tuple[str, str]]:
    """``{package: (pinned version, installed version)}`` for every recorded package installed at another version.

    A package that is not installed is left out: a build that needs it fails (MuJoCo for the MuJoCo envs), and one
    that does not (a Gridworld build with the ``data`` extra alone) is unaffected by it."""
    installed = library_versions() if installed is None else installed
    return {
        name: (pinned[name], installed[name])
        for name in sorted(pinned)
        if installed.get(name, "not installed") not in ("not installed", pinned[name])
    }


def stack_warning(dataset_id: str, entry: dict | None, installed: dict[str, str] | None = None) -> str | None:
    """A warning naming the packages whose installed versions differ from those ``entry`` was pinned with; None
    when they agree or there is no entry. MuJoCo and HDF5 output is bit-reproducible only on one stack."""
    if entry is None:
        return None
    diff = version_mismatches(entry.get("versions", {}), installed)
    if not diff:
        return None
    packages = ", ".join(f"{name} {now} (pinned {then})" for name, (then, now) in diff.items())
    return (
        f"warning: {dataset_id} was pinned on another library stack; installed: {packages}. A rebuild here will "
        f"likely not match the pinned checksums. `risky-envs datasets download {dataset_id} --mirror URL` (or "
        f"${{RISKY_ENVS_MIRROR}}) fetches the pinned files from a mirror that serves them and refuses any that differ; "
        f"to rebuild them here, install the pinned versions (source checkout: pip install -e . -c {CONSTRAINTS})."
    )


def sha256_file(path: Path) -> str:
    digest = hashlib.sha256()
    with open(path, "rb") as handle:
        for block in iter(lambda: handle.read(1 << 20), b""):
            digest.update(block)
    return digest.hexdigest()


def check_relpath(rel: str) -> PurePosixPath:
    """A manifest file path must be relative and stay inside the dataset folder; raise ValueError otherwise."""
    path = PurePosixPath(rel)
    if not rel or path.is_absolute() or "\\" in rel or any(part in ("..", "") for part in rel.split("/")):
        raise ValueError(f"manifest file path {rel!r} would write outside the dataset folder")
    return path


def file_checksums(folder: Path) -> dict[str, dict]:
    """``{relative posix path: {"sha256", "size"}}`` of every file under a dataset folder (its install record
    left out: it is local), sorted."""
    files = data_files(folder)
    return {rel: {"sha256": sha256_file(folder / rel), "size": (folder / rel).stat().st_size} for rel in files}


def content_sha256(folder: Path) -> str:
    """Hash of every HDF5 array (name, dtype, shape, bytes, in sorted order) plus the preference table bytes."""
    import h5py

    digest = hashlib.sha256()

    def visit(name, obj):
        if isinstance(obj, h5py.Dataset):
            value = obj[()]
            arr = np.asarray(value)
            digest.update(f"{name}|{arr.dtype.str}|{arr.shape}|".encode())
            digest.update(arr.tobytes())

    with h5py.File(folder / "data" / "main_data.hdf5", "r") as handle:
        names = []
        handle.visit(names.append)
        for name in sorted(names):
            visit(name, handle[name])
    table = folder / "data" / "preferences.csv"
    if table.exists():
        digest.update(table.read_bytes())
    return digest.hexdigest()


def entry_for(folder: Path) -> dict:
    """The manifest entry of an installed dataset folder."""
    return {"files": file_checksums(folder), "content_sha256": content_sha256(folder), "versions": library_versions()}


def read_manifest(path: Path) -> dict:
    """Parse a manifest file and check every entry's file paths (so a bad one is refused before any download)."""
    data = json.loads(Path(path).read_text()) if Path(path).exists() else {"format": MANIFEST_FORMAT, "datasets": {}}
    if data.get("format") != MANIFEST_FORMAT or not isinstance(data.get("datasets"), dict):
        raise ValueError(f"{path}: not a manifest of format {MANIFEST_FORMAT}")
    for dataset_id, entry in data["datasets"].items():
        if not isinstance(entry, dict) or not isinstance(entry.get("files"), dict):
            raise ValueError(f"{path}: entry {dataset_id!r} has no 'files' object")
        for rel, info in entry["files"].items():
            check_relpath(rel)
            if not isinstance(info, dict) or not isinstance(info.get("sha256"), str):
                raise ValueError(f"{path}: entry {dataset_id!r} file {rel!r} has no sha256")
    return data


def write_entry(path: Path, dataset_id: str, entry: dict) -> None:
    """Add or replace one entry, atomically; other entries are kept."""
    path = Path(path)
    data = read_manifest(path)
    data["datasets"][dataset_id] = entry
    data["datasets"] = dict(sorted(data["datasets"].items()))
    write_text_atomic(path, json.dumps(data, indent=2, sort_keys=False) + "\n")
