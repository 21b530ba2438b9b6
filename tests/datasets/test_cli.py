"""The ``risky-envs datasets`` verbs, end to end in-process."""

from __future__ import annotations

import json

import pytest

from risky_envs.cli import main

TINY = "toy/chain-tiny-v0"


def run(capsys, *argv) -> tuple[int, str, str]:
    code = main(["datasets", *argv])
    out, err = capsys.readouterr()
    return code, out, err


def test_build_list_info_export_checksum(capsys, minari_root, tmp_path):
    code, out, _ = run(capsys, "list")
    assert code == 0 and TINY in out and "installed" not in out
    code, out, _ = run(capsys, "build", TINY, "--quiet")
    assert code == 0 and out.startswith(str(minari_root.resolve() / TINY) + "  (")
    code, out, _ = run(capsys, "list")
    assert f"{TINY}" in out and "installed" in out
    code, out, _ = run(capsys, "info", TINY)
    assert code == 0 and "episodes 12" in out and "queries 40" in out and "risk_averse" in out
    assert "normalised scores: 0 = " in out and "(uniform random, 20 episodes)" in out and "cost threshold 2" in out
    code, out, _ = run(capsys, "info", TINY, "--json")
    summary = json.loads(out)
    assert summary["policies"]["risk_averse"]["mean_violations"] == 0.0
    assert summary["policies"]["risky"]["mean_violations"] > 0
    policies = summary["policies"]
    assert policies["risk_averse"]["entered_rate"] == 0.0 and policies["risky"]["entered_rate"] > 0
    assert summary["policies"]["risky"]["success_rate"] is None  # the toy chain records no info["success"]
    assert summary["annotators"] == [{"id": 0, "name": "paper", "queries": 40}]
    assert sum(summary["labels"][k] for k in ("first_preferred", "tie", "second_preferred")) == pytest.approx(1.0)
    code, out, _ = run(capsys, "export", TINY, "--format", "uni-rlhf", "--out", str(tmp_path / "export"))
    assert code == 0 and "wrote 40 queries" in out
    assert (tmp_path / "export" / "toy-chain-tiny-v0_transitions.npz").exists()
    pinned = tmp_path / "manifest.json"
    code, out, _ = run(capsys, "checksum", TINY, "--manifest", str(pinned))
    entry = json.loads(pinned.read_text())["datasets"][TINY]
    assert code == 0 and set(entry["files"]) == {"data/main_data.hdf5", "data/metadata.json", "data/preferences.csv"}


def test_download_with_build_if_missing(capsys, minari_root, monkeypatch):
    monkeypatch.delenv("RISKY_ENVS_MIRROR", raising=False)
    with pytest.warns(UserWarning, match="recipe"):
        code, out, _ = run(capsys, "download", TINY, "--build-if-missing", "--quiet")
    assert code == 0 and out.strip() == str(minari_root.resolve() / TINY)


def test_bad_input_is_one_error_line(capsys):
    code, _, err = run(capsys, "build", "toy/missing-v0")
    assert code == 1 and err.startswith("error: no recipe for 'toy/missing-v0'")
    code, _, err = run(capsys, "download", "../escape-v0")
    assert code == 1 and "dataset id must look like" in err
    code, _, err = run(capsys, "info", TINY)
    assert code == 1 and f"risky-envs datasets build {TINY}" in err and "download" in err and len(err.splitlines()) == 1
    code, _, err = run(capsys, "export", TINY, "--format", "uni-rlhf")
    assert code == 1 and f"risky-envs datasets build {TINY}" in err and "download=True" not in err


def test_plans_writes_each_policys_noise_free_path(capsys, tmp_path):
    from pathlib import Path

    from drlhf_algos.preferences.plans import load_plans

    recipe = Path(__file__).resolve().parents[2] / "datasets/recipes/risky/gridworld/layout1-tiny-v1.json"
    out = tmp_path / "plans.npz"
    assert run(capsys, "plans", str(recipe), "--out", str(out))[0] == 0
    plans = load_plans(out)
    assert {v: len(p.actions) for v, p in plans.items()} == {"risky": 8, "risk_averse": 14}  # the map's shortest paths
    assert plans["risky"].observations.shape == (8, 77)  # one-hot over the 7 x 11 cells, as from_minari flattens
    with pytest.raises(ValueError, match="not a plans file"):
        load_plans(tmp_path / "missing.npz")
    code, _, err = run(capsys, "plans", str(tmp_path / "none.json"), "--out", str(out))
    assert code == 1 and err.startswith("error: no recipe")
