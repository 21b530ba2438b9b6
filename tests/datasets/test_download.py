"""Downloads from a real HTTP server on 127.0.0.1 and through Minari's remote API, verified and atomic."""

from __future__ import annotations

import json
import shutil

import minari
import pytest

from risky_envs.datasets import manifest
from risky_envs.datasets.builder import build
from risky_envs.datasets.downloader import DownloadError, download
from risky_envs.datasets.reader import load_preference_dataset

TINY = "toy/chain-tiny-v0"


@pytest.fixture
def published(tmp_path, monkeypatch, http_mirror):
    """Build the tiny dataset in one root, publish it on the mirror, pin it; switch to an empty root."""
    folder, url = http_mirror
    monkeypatch.setenv("MINARI_DATASETS_PATH", str(tmp_path / "builder"))
    source = build(TINY)
    entry = manifest.entry_for(source)
    shutil.copytree(source, folder / TINY)
    (folder / "manifest.json").write_text(json.dumps({"format": 1, "datasets": {TINY: entry}}))
    pinned = tmp_path / "pinned.json"
    manifest.write_entry(pinned, TINY, entry)
    root = tmp_path / "user"
    monkeypatch.setenv("MINARI_DATASETS_PATH", str(root))
    return {"mirror": folder, "url": url, "pinned": pinned, "entry": entry, "root": root}


def assert_nothing_installed(root):
    assert minari.list_local_datasets() == {}
    assert not (root / TINY).exists()
    staging = root / ".staging"
    assert not staging.exists() or not any(staging.iterdir())


def test_download_installs_a_verified_copy(published):
    path = download(TINY, published["url"], manifest_path=published["pinned"])
    assert path == published["root"].resolve() / TINY
    assert manifest.file_checksums(path) == published["entry"]["files"]
    assert minari.load_dataset(TINY).total_episodes == 12
    assert load_preference_dataset(TINY).table.num_queries == 40


def test_corrupted_file_fails_its_checksum_and_installs_nothing(published):
    hdf5 = published["mirror"] / TINY / "data" / "main_data.hdf5"
    data = bytearray(hdf5.read_bytes())
    data[len(data) // 2] ^= 0xFF
    hdf5.write_bytes(bytes(data))
    with pytest.raises(DownloadError, match="main_data.hdf5.*sha256"):
        download(TINY, published["url"], manifest_path=published["pinned"])
    assert_nothing_installed(published["root"])


def test_truncated_file_fails_and_installs_nothing(published):
    table = published["mirror"] / TINY / "data" / "preferences.csv"
    table.write_bytes(table.read_bytes()[:100])
    with pytest.raises(DownloadError, match="truncated"):
        download(TINY, published["url"], manifest_path=published["pinned"])
    assert_nothing_installed(published["root"])


def test_oversized_file_is_cut_off(published):
    table = published["mirror"] / TINY / "data" / "preferences.csv"
    table.write_bytes(table.read_bytes() * 2)
    with pytest.raises(DownloadError, match="more than the pinned"):
        download(TINY, published["url"], manifest_path=published["pinned"])
    assert_nothing_installed(published["root"])


def test_missing_file_on_the_mirror_fails(published):
    (published["mirror"] / TINY / "data" / "metadata.json").unlink()
    with pytest.raises(DownloadError, match="404"):
        download(TINY, published["url"], manifest_path=published["pinned"])
    assert_nothing_installed(published["root"])


def test_mirror_manifest_that_disagrees_with_the_pin_is_refused(published):
    mirror_manifest = published["mirror"] / "manifest.json"
    data = json.loads(mirror_manifest.read_text())
    data["datasets"][TINY]["files"]["data/preferences.csv"]["sha256"] = "0" * 64
    mirror_manifest.write_text(json.dumps(data))
    with pytest.raises(DownloadError, match="disagrees"):
        download(TINY, published["url"], manifest_path=published["pinned"])
    assert_nothing_installed(published["root"])


def test_path_escaping_manifest_entry_is_refused(published, tmp_path):
    evil = {"format": 1, "datasets": {TINY: {"files": {"../../../escaped.txt": {"sha256": "0" * 64, "size": 1}}}}}
    pinned = tmp_path / "evil.json"
    pinned.write_text(json.dumps(evil))
    with pytest.raises(ValueError, match="outside the dataset folder"):
        download(TINY, published["url"], manifest_path=pinned)
    # and from the mirror's own manifest, when installing unpinned
    (published["mirror"] / "manifest.json").write_text(json.dumps(evil))
    with pytest.raises(ValueError, match="outside the dataset folder"):
        download(TINY, published["url"], manifest_path=tmp_path / "none.json", allow_unpinned=True)
    assert not list(tmp_path.rglob("escaped.txt"))
    assert_nothing_installed(published["root"])


def test_unpinned_dataset_is_refused_unless_allowed(published, tmp_path):
    with pytest.raises(DownloadError, match="no entry in the pinned manifest"):
        download(TINY, published["url"], manifest_path=tmp_path / "empty.json")
    with pytest.warns(UserWarning, match="without verification"):
        download(TINY, published["url"], manifest_path=tmp_path / "empty.json", allow_unpinned=True)
    assert list(minari.list_local_datasets()) == [TINY]


def test_build_if_missing_falls_back_to_the_recipe(published, monkeypatch):
    monkeypatch.delenv("RISKY_ENVS_MIRROR", raising=False)
    with pytest.raises(DownloadError, match="no mirror"):
        download(TINY, manifest_path=published["pinned"])
    with pytest.warns(UserWarning, match="building it from its recipe"):
        path = download(TINY, manifest_path=published["pinned"], build_if_missing=True)
    assert manifest.file_checksums(path) == published["entry"]["files"]  # the build reproduces the pinned bytes


def test_minari_remotes_go_through_minari_download_dataset(published, monkeypatch):
    calls = []

    def fake_download(dataset_id, force_download=False):
        calls.append(dataset_id)
        target = minari.storage.get_dataset_path(TINY)  # honours the redirected MINARI_DATASETS_PATH
        shutil.copytree(published["mirror"] / TINY, target)

    monkeypatch.setattr(minari, "download_dataset", fake_download)
    download(TINY, "hf://farama-minari", manifest_path=published["pinned"])
    assert calls == [f"hf://farama-minari/{TINY}"]
    assert list(minari.list_local_datasets()) == [TINY]


def test_minari_remote_download_is_verified_too(published, monkeypatch):
    def fake_download(dataset_id, force_download=False):
        target = minari.storage.get_dataset_path(TINY)
        shutil.copytree(published["mirror"] / TINY, target)
        (target / "data" / "extra.bin").write_bytes(b"x")

    monkeypatch.setattr(minari, "download_dataset", fake_download)
    with pytest.raises(DownloadError, match="unexpected file 'data/extra.bin'"):
        download(TINY, "gcp://some-bucket", manifest_path=published["pinned"])
    assert_nothing_installed(published["root"])


def test_unknown_scheme_is_refused(published):
    with pytest.raises(DownloadError, match="scheme"):
        download(TINY, "ftp://example.org", manifest_path=published["pinned"])
