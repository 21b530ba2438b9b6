"""``risky-envs datasets derive``: recipes derived from published ones by ``--set FIELD=VALUE``, checked before
any work, and built from the file bit for bit the same twice."""

from __future__ import annotations

import json
from pathlib import Path

import pytest

from risky_envs.cli import main
from risky_envs.datasets import manifest
from risky_envs.datasets.derive import derive_recipe, parse_setting

TINY = "toy/chain-tiny-v0"
PUBLISHED = Path(__file__).resolve().parents[2] / "datasets"


def run(capsys, *argv) -> tuple[int, str, str]:
    code = main(["datasets", *argv])
    out, err = capsys.readouterr()
    return code, out, err


def test_derived_dataset_rebuilds_bit_for_bit(capsys, minari_root, tmp_path, monkeypatch):
    recipe_file = tmp_path / "chain-slip.json"
    sets = ["env_kwargs.slip=0.1", "seed=3", "num_queries=25", "annotators.0.oracle.params.p_risky=0.8"]
    code, out, err = run(capsys, "derive", TINY, "--id", "lab/chain-slip-v0", "--set", *sets, "--out", str(recipe_file))
    assert code == 0, err
    written = json.loads(recipe_file.read_text())
    assert written["env_kwargs"] == {"length": 10, "slip": 0.1} and written["seed"] == 3
    assert written["num_queries"] == 25 and written["annotators"][0]["oracle"]["params"] == {"p_risky": 0.8}
    assert written["episodes_per_policy"] == 6 and written["dataset_id"] == "lab/chain-slip-v0"
    assert written["description"].endswith(f"Derived from {TINY} with {' '.join(sets)}.")

    entries = []
    for root in (minari_root, tmp_path / "second-root"):
        monkeypatch.setenv("MINARI_DATASETS_PATH", str(root))
        code, out, err = run(capsys, "build", str(recipe_file), "--quiet")
        assert code == 0, err
        folder = Path(out.split("  (")[0])
        assert folder == root.resolve() / "lab/chain-slip-v0"
        entries.append(manifest.entry_for(folder))
        metadata = json.loads((folder / "data" / "metadata.json").read_text())
        assert json.loads(metadata["recipe"]) == written
    assert entries[0]["files"] == entries[1]["files"] and entries[0]["content_sha256"] == entries[1]["content_sha256"]

    code, out, _ = run(capsys, "list")
    assert code == 0 and f"{TINY} " in out
    assert [line.split() for line in out.splitlines() if "lab/" in line] == [
        ["lab/chain-slip-v0", "installed", "user", "(no", "published", "recipe)"]
    ]
    code, out, _ = run(capsys, "info", "lab/chain-slip-v0")
    assert code == 0 and "user recipe" in out and "queries 25" in out and f"Derived from {TINY}" in out
    code, out, _ = run(capsys, "info", "lab/chain-slip-v0", "--json")
    assert json.loads(out)["published"] is False


@pytest.mark.parametrize(
    ("setting", "message"),
    [
        ("num_quries=500", "--set num_quries: recipe: unknown field 'num_quries'"),
        ("env_kwargs.random_action_probability=0.3", "--set env_kwargs.random_action_probability: RiskyGridworld-v1"),
        ("annotators.0.oracle.params.p_risk=0.55", "--set annotators.0.oracle.params.p_risk: annotators[0].oracle"),
        ("annotators.1.name=b", "--set annotators.1: no item '1' (the list has 1"),
        ("num_queries=many", '--set num_queries: expected a number (it was 50), got "many"'),
        ("seed=true", "--set seed: expected a number (it was 5), got true"),
        ("num_queries=2.5", "--set num_queries: num_queries: expected a positive integer, got 2.5"),
        ("env_kwargs.random_action_prob=1.3", "--set env_kwargs.random_action_prob: RiskyGridworld-v1 refuses"),
        ("annotators.0.oracle.params.p_risky=1.1", "--set annotators.0.oracle.params.p_risky: annotators[0]: p_risky"),
        ("num_queries=0", "--set num_queries: num_queries: expected a positive integer, got 0"),
        ("seed=-2", "--set seed: seed: expected an integer >= 0, got -2"),
        ("dataset_id=me/x-v0", "--set dataset_id: give the new id with --id"),
        ("seed", "--set 'seed': expected FIELD=VALUE"),
    ],
)
def test_bad_set_fails_in_one_line_before_any_work(capsys, minari_root, tmp_path, monkeypatch, setting, message):
    monkeypatch.setenv("RISKY_ENVS_RECIPES", str(PUBLISHED))
    out_file = tmp_path / "variant.json"
    argv = ["risky/gridworld/layout1-tiny-v1", "--id", "lab/grid-v0", "--set", "seed=5", setting, "--out"]
    code, out, err = run(capsys, "derive", *argv, str(out_file))
    assert code == 1 and out == "" and len(err.splitlines()) == 1
    assert err.startswith(f"error: {message}"), err
    assert not out_file.exists() and not any(minari_root.glob("*/*"))


def test_ids_are_checked(monkeypatch):
    monkeypatch.setenv("RISKY_ENVS_RECIPES", str(PUBLISHED))
    with pytest.raises(ValueError, match="not a published dataset id"):
        derive_recipe("risky/gridworld/layout9-v1", "lab/grid-v0", [])
    with pytest.raises(ValueError, match="--id risky/gridworld/layout1-v1: that is a published dataset id"):
        derive_recipe("risky/gridworld/layout1-tiny-v1", "risky/gridworld/layout1-v1", [])
    with pytest.raises(ValueError, match="--id grid: dataset_id: expected 'namespace/name-vN'"):
        derive_recipe("risky/gridworld/layout1-tiny-v1", "grid", [])


def test_values_are_json_or_bare_strings_and_a_description_is_kept():
    assert parse_setting("a.0.b=0.3") == (["a", "0", "b"], 0.3)
    assert parse_setting("description=two words=yes") == (["description"], "two words=yes")
    assert parse_setting('policies=["risky"]') == (["policies"], ["risky"])
    recipe = derive_recipe(TINY, "lab/chain-v0", ["description=mine", "env_id=toy_chain:RiskyToyChain-v0"])
    assert recipe.description == "mine" and recipe.env_kwargs == {"length": 10, "slip": 0.3}
