"""The pinned stack: the constraints file agrees with the manifest, and build / checksum warn on another stack."""

from __future__ import annotations

import json
from pathlib import Path

from conftest import FIXTURES, TINY

from risky_envs.cli import main
from risky_envs.datasets import manifest

REPO = Path(__file__).resolve().parents[2]


def _constraints() -> dict[str, str]:
    lines = (REPO / manifest.CONSTRAINTS).read_text().splitlines()
    pins = [line.split("#")[0].strip() for line in lines]
    return dict(pin.split("==") for pin in pins if pin)


def test_constraints_pin_the_versions_every_manifest_entry_was_built_with():
    pins = _constraints()
    assert set(pins) == set(manifest.LIBRARIES) - {"risky-rlhf"}
    for path in (REPO / "datasets" / "manifest.json", FIXTURES / "manifest.json"):
        for dataset_id, entry in manifest.read_manifest(path)["datasets"].items():
            recorded = {k: v for k, v in entry["versions"].items() if k != "risky-rlhf"}
            assert recorded == pins, f"{path}: {dataset_id} was built with {recorded}, constraints pin {pins}"


def test_stack_warning_names_the_packages_that_differ():
    entry = {"versions": {"mujoco": "4.0.1", "numpy": "2.4.6", "minari": "0.5.4"}}
    installed = {"mujoco": "4.1.0", "numpy": "2.4.6"}
    message = manifest.stack_warning("risky/x-v0", entry, installed)
    assert "mujoco 4.1.0 (pinned 4.0.1)" in message
    assert "numpy" not in message and "minari" not in message  # same version; not installed (nothing to compare)
    assert "will likely not match the pinned checksums" in message
    assert "risky-envs datasets download risky/x-v0" in message
    assert manifest.CONSTRAINTS in message
    assert manifest.stack_warning("risky/x-v0", entry, {"mujoco": "4.0.1", "numpy": "2.4.6", "minari": "0.5.4"}) is None
    assert manifest.stack_warning("risky/x-v0", None, installed) is None


def _fake_versions(monkeypatch, **changes) -> None:
    pinned = manifest.read_manifest(FIXTURES / "manifest.json")["datasets"][TINY]["versions"]
    monkeypatch.setattr(manifest, "library_versions", lambda: {**pinned, **changes})


def test_build_and_checksum_warn_on_another_stack(capsys, minari_root, monkeypatch, tmp_path):
    _fake_versions(monkeypatch, mujoco="4.1.0")
    assert main(["datasets", "build", TINY, "--quiet"]) == 0
    err = capsys.readouterr().err
    assert err.startswith(f"warning: {TINY} was pinned on another library stack; installed: mujoco 4.1.0 (pinned")
    assert "download" in err
    copy = tmp_path / "manifest.json"
    copy.write_text((FIXTURES / "manifest.json").read_text())
    assert main(["datasets", "checksum", TINY, "--manifest", str(copy)]) == 1  # other bytes: not without --force
    assert "data/metadata.json differ from the pinned checksums; pass --force" in capsys.readouterr().err
    assert main(["datasets", "checksum", TINY, "--manifest", str(copy), "--force"]) == 0
    err = capsys.readouterr().err
    assert "mujoco 4.1.0 (pinned 4.0.1)" in err and "Pinning now records the installed versions" in err
    assert json.loads(copy.read_text())["datasets"][TINY]["versions"]["mujoco"] == "4.1.0"


def test_no_warning_on_the_pinned_stack(capsys, minari_root, monkeypatch):
    _fake_versions(monkeypatch)
    assert main(["datasets", "build", TINY, "--quiet"]) == 0
    assert capsys.readouterr().err == ""
