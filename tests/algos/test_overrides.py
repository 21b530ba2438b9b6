"""Config trees: dotted-path overrides change the key and the run; bad ones fail before any work, per method."""

from __future__ import annotations

import dataclasses
import json

import pytest

from drlhf_algos.benchmark import RunSpec
from drlhf_algos.benchmark.execute import resolve
from drlhf_algos.cli import main
from drlhf_algos.config import apply_overrides, leaf_paths, parse_overrides, to_plain
from drlhf_algos.methods import presets

DATASET = "risky/gridworld-layout1-tiny-v0"


def _spec(method="E-RLHF", **overrides) -> RunSpec:
    return resolve(RunSpec("RiskyGridworld-v0", DATASET, method, 0, "micro", (("layout", 1),), overrides))[0]


def test_a_nested_path_reaches_its_leaf_and_changes_the_key():
    spec = _spec(**{"reward.member.steps": 7, "offline.hidden": [16, 16]})
    assert spec.config["reward"]["member"]["steps"] == 7 and spec.config["offline"]["hidden"] == [16, 16]
    assert spec.config["reward"]["std_coefficient"] == 1.0  # the rest of the tree is the preset's
    assert spec.key() != _spec().key()
    assert _spec(**{"reward.member.steps": 6}).key() == _spec().key()  # the preset's own value: the same run


def test_an_unknown_path_names_the_method_and_its_valid_paths():
    with pytest.raises(
        ValueError, match=r"'reward.steps' for method 'E-RLHF' \(did you mean reward.member.steps\?\); valid: .*member"
    ):
        _spec(**{"reward.steps": 5})
    with pytest.raises(ValueError, match=r"'trian.n_updates' for method 'E-RLHF' \(did you mean train.n_updates\?\)"):
        _spec(**{"trian.n_updates": 5})
    with pytest.raises(ValueError, match=r"override train.n_updates: expected int like 40, got 'many'"):
        _spec(**{"train.n_updates": "many"})
    with pytest.raises(ValueError, match=r"override offline.cvar_alpha=2.0 .* cvar_alpha must be in \(0.0, 1.0\]"):
        _spec("D-RLHF", **{"offline.cvar_alpha": 2.0})


def test_editing_a_preset_changes_the_key(monkeypatch):
    before = _spec("RLHF").key()
    monkeypatch.setitem(presets.TRAIN, "micro", dataclasses.replace(presets.TRAIN["micro"], batch_size=33))
    assert _spec("RLHF").key() != before


def test_tree_helpers_on_a_small_tree():
    @dataclasses.dataclass(frozen=True)
    class Inner:
        rate: float = 0.1
        sizes: tuple = (1, 2)

    @dataclasses.dataclass(frozen=True)
    class Outer:
        inner: Inner = Inner()
        name: str = "x"

    assert leaf_paths(Outer()) == ["inner.rate", "inner.sizes", "name"]
    changed = apply_overrides(Outer(), {"inner.rate": 1, "inner.sizes": [3]})
    assert changed == Outer(Inner(1.0, (3,)))
    assert to_plain(changed) == {"class": "Outer", "inner": {"class": "Inner", "rate": 1.0, "sizes": [3]}, "name": "x"}
    assert parse_overrides(["a=1", "b=true", "c=[1, 2]", "d=cvar"]) == {"a": 1, "b": True, "c": [1, 2], "d": "cvar"}
    with pytest.raises(ValueError, match="has no config tree"):
        apply_overrides(None, {"a": 1}, owner="method 'X'")


def test_cli_rejects_a_bad_override_before_any_work(tmp_path, monkeypatch, capsys):
    """Per method: the path exists for D-RLHF, not for E-RLHF; nothing is built or run."""
    root = tmp_path / "minari"
    monkeypatch.setenv("MINARI_DATASETS_PATH", str(root))
    argv = ["bench", "--methods", "D-RLHF", "E-RLHF", "--override", "reward.steps=5", "--results", str(tmp_path / "r")]
    assert main(argv) == 2
    err = capsys.readouterr().err
    assert "unknown override 'reward.steps' for method 'E-RLHF'" in err and "reward.member.steps" in err
    assert not root.exists() and not (tmp_path / "r").exists()


def test_a_valid_override_changes_the_run(tmp_path, monkeypatch):
    from risky_envs.datasets.builder import build

    monkeypatch.setenv("MINARI_DATASETS_PATH", str(tmp_path / "minari"))
    build(DATASET)
    base = ["bench", "--dataset", DATASET, "--methods", "RLHF", "--preset", "micro", "--quiet"]
    assert main([*base, "--results", str(tmp_path / "a")]) == 0
    assert main([*base, "--results", str(tmp_path / "b"), "--override", "train.n_updates=20"]) == 0
    (a,), (b,) = ([json.loads(p.read_text()) for p in (tmp_path / d).glob("*/result.json")] for d in "ab")
    assert a["extra"]["curve"]["update"] == [20, 40] and b["extra"]["curve"]["update"] == [10, 20]
    assert b["spec"]["overrides"] == {"train.n_updates": 20} and b["spec"]["config"]["train"]["n_updates"] == 20
    assert a["key"] != b["key"]


def test_the_readme_override_example_is_valid_for_its_methods():
    import re
    from pathlib import Path

    from drlhf_algos.benchmark.execute import resolve_config
    from drlhf_algos.cli import build_parser

    readme = (Path(__file__).resolve().parents[2] / "README.md").read_text()
    (example,) = re.findall(r"`(drlhf bench --methods [^`]*--override [^`]*)`", readme)
    args = build_parser().parse_args(example.split()[1:])
    for method in args.methods:
        _, config, _ = resolve_config(method, args.preset, parse_overrides(args.override))
        assert config.train.n_updates == 5000 and config.offline.cvar_alpha == 0.2


@pytest.mark.parametrize("method", ["D-RLHF", "E-RLHF", "Oracle"])
def test_every_line_that_methods_config_prints_can_be_passed_back_as_an_override(method, capsys):
    """`drlhf methods --config` prints Python reprs (False, None, (128, 128), 'cost'); pasted back as overrides they
    must give the same config (before, `sample_rewards=False` and `entropy_alpha=None` were refused)."""
    from drlhf_algos.benchmark.execute import resolve_config

    assert main(["methods", "--config", method]) == 0
    lines = capsys.readouterr().out.splitlines()
    _, config, _ = resolve_config(method, "quick", {})
    assert len(lines) == len(leaf_paths(config))
    assert resolve_config(method, "quick", parse_overrides(lines))[1] == config
    flipped = resolve_config(method, "quick", parse_overrides(["sample_rewards=False", "offline.hidden=(64, 64)"]))[1]
    assert flipped.sample_rewards is False and flipped.offline.hidden == (64, 64)
    assert parse_overrides(["offline.entropy_alpha=None", "x='cost'", "y=cost", "z=1e-3"]) == {
        "offline.entropy_alpha": None,
        "x": "cost",
        "y": "cost",
        "z": 0.001,
    }
