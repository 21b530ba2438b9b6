"""Install a dataset from a remote, verified against the pinned manifest, atomically.

Two kinds of remote, chosen by the URL scheme of ``mirror`` (default ``$RISKY_ENVS_MIRROR``):

- ``http://`` / ``https://``: a plain static file server holding ``manifest.json`` (same format as
  ``datasets/manifest.json``) and the dataset folders, ``<mirror>/<dataset id>/<file path>`` for each file of the
  manifest entry (``data/main_data.hdf5``, ``data/metadata.json``, ``data/preferences.csv``). ``python -m
  http.server`` in a copy of a datasets root is enough.
- ``hf://`` / ``gcp://``: any Minari remote, through ``minari.download_dataset("<remote>/<dataset id>")``.

Either way the files land in a staging folder first and must match the sha256 and size of every file the pinned
manifest lists (and no other file may be present); only then is the folder renamed into place. The mirror is
not trusted: its own manifest is only used to fail early when it disagrees with the pinned one. A dataset with
no pinned entry is refused unless ``allow_unpinned`` (then it is installed unverified, with a warning).
``build_if_missing`` falls back to building the recipe when the download cannot be done or fails verification.
"""

from __future__ import annotations

import json
import os
import urllib.error
import urllib.parse
import urllib.request
import warnings
from pathlib import Path

from risky_envs.datasets import install, integrity, manifest
from risky_envs.datasets.recipe import recipes_dir

MIRROR_ENV_VAR = "RISKY_ENVS_MIRROR"
MINARI_SCHEMES = ("hf", "gcp")


class DownloadError(RuntimeError):
    """The dataset could not be fetched, or what was fetched does not match the pinned checksums."""


def pinned_manifest_path() -> Path:
    return recipes_dir() / "manifest.json"


def download(
    dataset_id: str,
    mirror: str | None = None,
    *,
    build_if_missing: bool = False,
    allow_unpinned: bool = False,
    manifest_path: str | os.PathLike | None = None,
    progress: bool = False,
) -> Path:
    """Install ``dataset_id`` (no-op if installed) and return its folder."""
    install.check_dataset_id(dataset_id)
    root = install.datasets_root()
    if install.is_installed(dataset_id, root):
        return install.dataset_dir(dataset_id, root)
    try:
        pinned = manifest.read_manifest(Path(manifest_path or pinned_manifest_path()))["datasets"].get(dataset_id)
        if pinned is None and not allow_unpinned:
            raise DownloadError(f"{dataset_id} has no entry in the pinned manifest, so a download cannot be verified")
        mirror = mirror or os.environ.get(MIRROR_ENV_VAR)
        if not mirror:
            raise DownloadError(f"no mirror given (pass --mirror URL or set ${MIRROR_ENV_VAR})")
        with install.id_lock(dataset_id, root):
            if install.is_installed(dataset_id, root):
                return install.dataset_dir(dataset_id, root)
            with install.staging_dir(dataset_id, root) as stage:
                _fetch(mirror, dataset_id, pinned, stage, progress)
                folder = stage / dataset_id
                if pinned is None:
                    warnings.warn(f"{dataset_id} is not pinned: installed without verification", stacklevel=2)
                else:
                    verify(folder, pinned)
                return install.install_staged(folder, dataset_id, root)
    except (DownloadError, OSError) as err:
        if not build_if_missing:
            raise
        warnings.warn(f"download of {dataset_id} failed ({err}); building it from its recipe", stacklevel=2)
        from risky_envs.datasets.builder import build

        return build(dataset_id, progress=progress)


def _fetch(mirror: str, dataset_id: str, pinned: dict | None, stage: Path, progress: bool) -> None:
    scheme = urllib.parse.urlsplit(mirror).scheme
    if scheme in MINARI_SCHEMES:
        _fetch_minari(mirror, dataset_id, stage)
    elif scheme in ("http", "https"):
        _fetch_http(mirror, dataset_id, pinned, stage, progress)
    else:
        raise DownloadError(f"mirror {mirror!r}: scheme must be http, https, {' or '.join(MINARI_SCHEMES)}")


def _fetch_minari(remote: str, dataset_id: str, stage: Path) -> None:
    import minari

    with install.minari_root(stage):
        try:
            minari.download_dataset(f"{remote.rstrip('/')}/{dataset_id}")
        except Exception as err:  # Minari raises ValueError, network and hub errors alike
            raise DownloadError(f"Minari remote {remote}: {err}") from err
    if not (stage / dataset_id / "data").is_dir():
        raise DownloadError(f"Minari remote {remote} produced no dataset folder for {dataset_id}")


def _fetch_http(mirror: str, dataset_id: str, pinned: dict | None, stage: Path, progress: bool) -> None:
    base = mirror.rstrip("/") + "/"
    remote_entry = _mirror_entry(base, dataset_id)
    if pinned is not None and remote_entry is not None and remote_entry.get("files") != pinned["files"]:
        raise DownloadError(f"the mirror's manifest entry for {dataset_id} disagrees with the pinned checksums")
    entry = pinned or remote_entry
    if entry is None:
        raise DownloadError(f"neither the pinned manifest nor the mirror lists {dataset_id}")
    for rel, info in entry["files"].items():
        manifest.check_relpath(rel)
        url = base + urllib.parse.quote(f"{dataset_id}/{rel}")
        target = stage / dataset_id / rel
        target.parent.mkdir(parents=True, exist_ok=True)
        _get(url, target, info.get("size"), progress)


def _mirror_entry(base: str, dataset_id: str) -> dict | None:
    """The mirror's own manifest entry, or None if it serves no manifest (paths checked, contents untrusted)."""
    try:
        with urllib.request.urlopen(base + "manifest.json", timeout=30) as response:
            data = json.loads(response.read())
    except urllib.error.HTTPError as err:
        if err.code == 404:
            return None
        raise DownloadError(f"{base}manifest.json: HTTP {err.code}") from err
    except (urllib.error.URLError, json.JSONDecodeError) as err:
        raise DownloadError(f"{base}manifest.json: {err}") from err
    entry = data.get("datasets", {}).get(dataset_id) if isinstance(data, dict) else None
    if entry is not None:
        for rel in entry.get("files", {}):
            manifest.check_relpath(rel)
    return entry


def _get(url: str, target: Path, size: int | None, progress: bool) -> None:
    from tqdm.auto import tqdm

    try:
        with urllib.request.urlopen(url, timeout=60) as response, open(target, "wb") as out:
            bar = tqdm(total=size, unit="B", unit_scale=True, desc=target.name, disable=not progress)
            with bar:
                written = 0
                while block := response.read(1 << 20):
                    written += len(block)
                    if size is not None and written > size:  # a mirror cannot fill the disk
                        raise DownloadError(f"{url}: more than the pinned {size} bytes")
                    out.write(block)
                    bar.update(len(block))
    except urllib.error.URLError as err:
        raise DownloadError(f"{url}: {err}") from err


def verify(folder: Path, entry: dict) -> None:
    """Raise :class:`DownloadError` unless ``folder`` holds exactly the entry's files with their sha256 and size."""
    expected = entry["files"]
    present = set(integrity.data_files(folder))
    extra = sorted(present - set(expected))
    if extra:
        raise DownloadError(f"unexpected file {extra[0]!r} in the downloaded dataset")
    for rel, info in expected.items():
        path = folder / manifest.check_relpath(rel)
        if not path.is_file():
            raise DownloadError(f"file {rel!r} is missing from the download")
        size = path.stat().st_size
        if "size" in info and size != info["size"]:
            raise DownloadError(f"file {rel!r}: {size} bytes, expected {info['size']} (truncated or corrupted)")
        digest = manifest.sha256_file(path)
        if digest != info["sha256"]:
            raise DownloadError(f"file {rel!r}: sha256 {digest} does not match the pinned {info['sha256']}")
