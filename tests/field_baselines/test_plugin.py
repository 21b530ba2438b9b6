"""The plug-in as a third party ships it: its own distribution naming its methods under the
``drlhf_algos.methods`` group, and both methods run through ``drlhf bench`` on the public contract."""

from __future__ import annotations

import importlib
import json
from pathlib import Path

from drlhf_algos.cli import main
from drlhf_algos.config import PRESET_EPISODES

PLUGIN = Path(__file__).resolve().parents[2] / "plugins" / "field-baselines"
TINY = "risky/gridworld/layout1-tiny-v1"
FACTORIES = {
    "IQL-MR": "field_baselines:make_iql_mr",
    "IQL-PT": "field_baselines:make_iql_pt",
    "CPL": "field_baselines:make_cpl",
    "IPL": "field_baselines:make_ipl",
}


def test_its_pyproject_registers_both_methods():
    from setuptools.config.pyprojecttoml import read_configuration

    config = read_configuration(PLUGIN / "pyproject.toml")  # setuptools' schema check
    assert config["project"]["name"] == "risky-rlhf-field-baselines" and config["project"]["version"]
    assert config["project"]["entry-points"]["drlhf_algos.methods"] == FACTORIES
    for path in FACTORIES.values():
        module, factory = path.split(":")
        method = getattr(importlib.import_module(module), factory)()
        assert callable(method.run) and method.config("micro") != method.config("quick")


def test_the_plugin_imports_only_the_public_api_of_drlhf_algos():
    """No private module (a leading underscore) and no harness internals: the contract and the library's API."""
    allowed = ("drlhf_algos", "drlhf_algos.benchmark", "drlhf_algos.methods", "drlhf_algos.offline")
    allowed += ("drlhf_algos.reward",)
    for source in (PLUGIN / "field_baselines").glob("*.py"):
        for line in source.read_text().splitlines():
            if line.startswith(("from drlhf_algos", "import drlhf_algos")):
                assert line.split()[1] in allowed, f"{source.name}: {line}"


def test_both_run_through_drlhf_bench_at_the_micro_preset(tmp_path, monkeypatch, capsys):
    from risky_envs.datasets.builder import build

    monkeypatch.setenv("MINARI_DATASETS_PATH", str(tmp_path / "minari"))
    build(TINY)
    runs = tmp_path / "runs"
    argv = ["bench", "--envs", "RiskyGridworld-v1", "--dataset", TINY, "--methods", *FACTORIES.values()]
    assert main([*argv, "--preset", "micro", "--results", str(runs), "--quiet"]) == 0
    assert "field_baselines:make_cpl" in capsys.readouterr().out
    results = {r["spec"]["method"]: r for r in map(json.loads, map(Path.read_text, runs.glob("*/result.json")))}
    assert set(results) == set(FACTORIES.values())
    for result in results.values():
        assert len(result["episode_rewards"]) == PRESET_EPISODES["micro"]
    iql, cpl = results[FACTORIES["IQL-MR"]], results[FACTORIES["CPL"]]
    assert results[FACTORIES["IQL-PT"]]["spec"]["config"]["reward"]["network"]["class"] == "TransformerConfig"
    assert results[FACTORIES["IQL-PT"]]["spec"]["config"]["iql"] == iql["spec"]["config"]["iql"]
    assert iql["spec"]["config"]["iql"] == {
        "class": "IQLConfig",
        "expectile": 0.7,
        "temperature": 3.0,
        "discount": 0.99,
        "target_tau": 0.005,
        "lr": 3e-4,
        "hidden": [32, 32],
        "n_updates": 40,
        "batch_size": 32,
    }
    assert iql["spec"]["config"]["reward"]["network"] == {"class": "MLPConfig", "hidden_dim": 256, "num_layers": 3}
    assert iql["extra"]["reward_normalisation"]["mode"] == "cost"
    assert 0.0 <= cpl["extra"]["heldout_accuracy"] <= 1.0 and cpl["spec"]["config"]["contrastive_bias"] == 0.75


def test_overrides_reach_the_resolved_config(tmp_path, monkeypatch, capsys):
    from risky_envs.datasets.builder import build

    monkeypatch.setenv("MINARI_DATASETS_PATH", str(tmp_path / "minari"))
    build(TINY)
    argv = ["bench", "--envs", "RiskyGridworld-v1", "--dataset", TINY, "--methods", FACTORIES["CPL"]]
    argv += ["--preset", "micro", "--results", str(tmp_path / "runs"), "--quiet"]
    assert main([*argv, "--override", "contrastive_bias=0.5"]) == 0
    (result,) = map(json.loads, map(Path.read_text, (tmp_path / "runs").glob("*/result.json")))
    assert result["spec"]["config"]["contrastive_bias"] == 0.5
    capsys.readouterr()
    assert main([*argv, "--override", "contrastive_bias=1.5"]) != 0
    assert "contrastive_bias must be in (0, 1], got 1.5" in capsys.readouterr().err


def test_drlhf_algos_names_none_of_them():
    """The harness finds them through the entry points only: no module of drlhf_algos special-cases them."""
    package = Path(__file__).resolve().parents[2] / "drlhf_algos"
    for source in package.rglob("*.py"):
        text = source.read_text()
        assert "field_baselines" not in text and not any(f'"{name}"' in text for name in FACTORIES), source


def test_the_readme_bench_line_names_only_methods_that_exist():
    from drlhf_algos.benchmark.registry import REGISTRY

    readme = (PLUGIN.parents[1] / "README.md").read_text()
    (line,) = [line for line in readme.splitlines() if line.startswith("drlhf bench --methods IQL-MR")]
    names = line.split("--methods", 1)[1].split()
    assert names == ["IQL-MR", "IQL-PT", "CPL", "IPL", "D-RLHF", "RLHF"]
    assert set(names) <= set(REGISTRY) | set(FACTORIES)


def test_each_name_resolves_to_its_own_method_and_reward_model():
    """The four factories the entry points name reach four methods through the harness, not one: IQL-MR's reward
    network is an MLP, IQL-PT's is RLHF's own, CPL and IPL fit no reward model; so their runs get four different
    keys. (Resolved by ``module:factory``, which needs no install; `.ci/run` runs them by name once installed.)"""
    from field_baselines.cpl import CPL
    from field_baselines.ipl import IPL
    from field_baselines.iql import IQLMR

    from drlhf_algos.benchmark.api import RunSpec
    from drlhf_algos.benchmark.execute import resolve_config
    from drlhf_algos.methods import method_config

    resolved = {name: resolve_config(path, "quick", {}) for name, path in FACTORIES.items()}
    kinds = {name: type(method) for name, (method, _, _) in resolved.items()}
    assert kinds == {"IQL-MR": IQLMR, "IQL-PT": IQLMR, "CPL": CPL, "IPL": IPL}
    assert not resolved["IQL-MR"][0].transformer and resolved["IQL-PT"][0].transformer
    assert type(resolved["IQL-MR"][1].reward.network).__name__ == "MLPConfig"
    assert resolved["IQL-PT"][1].reward == method_config("RLHF", "quick").reward
    keys = {
        RunSpec("E", "d", name, 0, "quick", {}, {}).with_config(tree).key() for name, (_, tree, _) in resolved.items()
    }
    assert len(keys) == 4
