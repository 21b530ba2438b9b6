"""The paper's seven methods end to end on a tiny Gridworld dataset, through the harness and the CLI."""

from __future__ import annotations

import dataclasses
import json

import numpy as np
import pytest

from drlhf_algos.benchmark import RunSpec, resolve_method, run_sweep
from drlhf_algos.benchmark.registry import PAPER_METHODS
from drlhf_algos.cli import main
from drlhf_algos.methods import PaperMethod, method_config
from drlhf_algos.offline import CODACConfig, CQLConfig, load_policy

DATASET = "risky/gridworld-layout1-tiny-v0"


@pytest.fixture(scope="module")
def minari_root(tiny_gridworld_root):
    """A Minari root holding the tiny Gridworld dataset."""
    return tiny_gridworld_root


def _spec(method, seed=0, **overrides):
    env = "risky_envs:RiskyGridworld-v0"
    return RunSpec(env, DATASET, method, seed, "micro", (("layout", 1),), tuple(overrides.items()))


def test_every_registered_paper_method_has_a_config_per_preset():
    for name in PAPER_METHODS:
        method = resolve_method(name)
        assert isinstance(method, PaperMethod) and method.name == name
        assert {method.config(p).train.n_updates for p in ("micro", "quick", "paper")} == {40, 2_000, 500_000}
    with pytest.raises(ValueError, match="unknown paper method 'PPO'; valid: \\['RLHF', 'CQL-HF'"):
        method_config("PPO")


def test_quick_codac_is_quicks_cql_plus_quantiles_and_paper_keeps_codacs_defaults():
    """The quick preset gives CODAC CQL's critic and entropy treatment (the Swimmer finding in presets.py); the
    paper preset keeps CODAC's LayerNorm and backed-up fixed temperature. A field added to CQLConfig is covered."""
    cql, codac = method_config("RLHF", "quick").offline, method_config("D-RLHF", "quick").offline
    shared = [f.name for f in dataclasses.fields(CQLConfig)]
    assert {name: getattr(codac, name) for name in shared} == {name: getattr(cql, name) for name in shared}
    paper = method_config("D-RLHF", "paper").offline
    defaults = CODACConfig()
    assert (paper.layer_norm, paper.entropy_alpha, paper.backup_entropy) == (True, 0.2, True)
    assert (defaults.layer_norm, defaults.entropy_alpha, defaults.backup_entropy) == (True, 0.2, True)


def test_every_paper_method_runs_and_reports_what_the_figures_need(minari_root, tmp_path, monkeypatch):
    monkeypatch.setenv("MINARI_DATASETS_PATH", str(minari_root))
    results = run_sweep([_spec(m) for m in PAPER_METHODS], str(tmp_path), progress=False)
    for result in results:
        assert len(result["episode_rewards"]) == method_config("RLHF", "micro").evaluation.episodes
        assert all(0.0 <= r <= 1.0 for r in result["episode_rewards"])  # Gridworld: reward 1 at the goal only
        extra = result["extra"]
        assert extra["curve"]["update"] == [20, 40]
        assert extra["geometry"]["kind"] == "grid"
        assert len(extra["trajectories"]) == 2 and extra["trajectories"][0][0] == [1.5, 5.5]  # the start cell
        # the recorded paths are the first evaluated episodes: those that reached the goal end on it, the others
        # ran into the 50-step limit
        for path, reward in zip(extra["trajectories"], result["episode_rewards"], strict=False):
            assert path[-1] == extra["geometry"]["goal"] if reward == 1.0 else len(path) == 51
        assert set(extra["stage_seconds"]) == {"reward_model", "offline_rl", "evaluation"}
        assert len(extra["reward_map"]["state"]) == len(extra["reward_map"]["std"]) > 5
    by_method = {r["spec"]["method"]: r for r in results}
    # Point models have no spread; the distributional model has one.
    assert max(by_method["RLHF"]["extra"]["reward_map"]["std"]) == 0.0
    assert min(by_method["D-RLHF"]["extra"]["reward_map"]["std"]) > 0.0
    # RLHF and CQL-HF are one composition under two names: identical results with one seed.
    assert by_method["RLHF"]["episode_rewards"] == by_method["CQL-HF"]["episode_rewards"]
    assert len(list((tmp_path / "cache" / "reward_models").glob("*.pt"))) == 4  # BT, ensemble, D-RLHF, uniform
    policy = load_policy(tmp_path / by_method["RLHF"]["key"] / "policy.pt")  # every run saves its policy
    assert policy.predict(np.eye(63, dtype=np.float32)[10])[0] in range(4)
    # Every method that learns from a reward model records the one normalisation applied before offline RL.
    for result in results:
        record = result["extra"]["reward_normalisation"]
        assert record["mode"] == "cost" and record["scale"] > 0


def test_oracle_methods_learn_from_the_true_rewards_and_fit_no_reward_model(minari_root, tmp_path, monkeypatch):
    monkeypatch.setenv("MINARI_DATASETS_PATH", str(minari_root))
    assert method_config("Oracle").reward is None and method_config("Oracle-CODAC").offline.objective == "expectation"
    results = run_sweep([_spec(m) for m in ("Oracle", "Oracle-CODAC")], str(tmp_path), progress=False)
    for result in results:
        assert len(result["episode_rewards"]) == method_config("Oracle", "micro").evaluation.episodes
        assert "reward_normalisation" not in result["extra"] and "reward_map" not in result["extra"]
        assert not (tmp_path / result["key"] / "reward_model.pt").exists()
        # the exact reference on the true reward: the expectation's optimal path is the short one (8 steps, against
        # 12 round the risky cells), and a recorded path follows exactly where it is one the optimal policy takes
        record, geometry = result["extra"]["objective_path"], result["extra"]["geometry"]
        assert (record["objective"], record["reward"], record["converged"]) == ("expectation", "true", True)
        prescribed = record["prescribed_path"]
        assert prescribed[0] == geometry["start"] and prescribed[-1] == geometry["goal"] and len(prescribed) == 9
        assert record["value"] == pytest.approx(0.99**7, abs=0.01)
        assert len(record["followed"]) == len(result["extra"]["trajectories"])
        for path, followed in zip(result["extra"]["trajectories"], record["followed"], strict=True):
            assert followed if path == prescribed else True
            assert not followed if len(path) == 51 else True  # a path that never reached the goal is not optimal
    assert not (tmp_path / "cache" / "reward_models").exists()
    with pytest.raises(ValueError, match="unknown override 'reward.steps'"):
        run_sweep([_spec("Oracle", **{"reward.steps": 3})], str(tmp_path / "bad"), progress=False)


@pytest.mark.slow
def test_local_and_ray_backends_give_identical_metrics(minari_root, tmp_path, monkeypatch):
    pytest.importorskip("ray")
    monkeypatch.setenv("MINARI_DATASETS_PATH", str(minari_root))
    argv = ["bench", "--dataset", DATASET, "--methods", "RLHF", "D-RLHF", "--seeds", "0", "1", "--preset", "micro"]
    argv += ["--workers", "2", "--quiet"]
    assert main([*argv, "--results", str(tmp_path / "local")]) == 0
    assert main([*argv, "--results", str(tmp_path / "ray"), "--backend", "ray"]) == 0
    local = {p.parent.name: json.loads(p.read_text()) for p in (tmp_path / "local").glob("*/result.json")}
    remote = {p.parent.name: json.loads(p.read_text()) for p in (tmp_path / "ray").glob("*/result.json")}
    assert len(local) == 4 and local.keys() == remote.keys()
    for key, a in local.items():
        b = remote[key]
        np.testing.assert_array_equal(a["episode_rewards"], b["episode_rewards"])
        np.testing.assert_array_equal(a["episode_violations"], b["episode_violations"])
        assert a["extra"]["curve"] == b["extra"]["curve"]


def test_cli_bench_runs_a_matrix_and_resumes(minari_root, tmp_path, monkeypatch, capsys):
    monkeypatch.setenv("MINARI_DATASETS_PATH", str(minari_root))
    argv = ["bench", "--dataset", DATASET, "--methods", "RLHF", "D-RLHF", "--seeds", "0", "1"]
    argv += ["--preset", "micro", "--results", str(tmp_path), "--quiet"]
    assert main(argv) == 0
    out = capsys.readouterr().out
    assert "D-RLHF" in out and "RLHF" in out
    keys = sorted(p.parent.name for p in tmp_path.glob("*/result.json"))
    assert len(keys) == 4
    mtimes = [p.stat().st_mtime_ns for p in sorted(tmp_path.glob("*/result.json"))]
    assert main(argv) == 0  # everything finished: nothing reruns
    assert [p.stat().st_mtime_ns for p in sorted(tmp_path.glob("*/result.json"))] == mtimes


@pytest.mark.parametrize(
    ("argv", "message"),
    [
        (["bench", "--methods", "NOPE"], "unknown method 'NOPE'; valid: ['RLHF', 'E-RLHF'"),
        (["bench", "--envs", "Nope-v0"], "unknown env 'Nope-v0'; valid: ['RiskyAnt-v0'"),
        (["train", "--method", "RLHF", "--override", "oops"], "--override expects path=value"),
    ],
)
def test_cli_bad_names_get_one_clear_error_listing_the_valid_ones(argv, message, capsys):
    assert main(argv) == 2
    assert message in capsys.readouterr().err


def test_cli_bad_preset_lists_the_choices(capsys):
    with pytest.raises(SystemExit):
        main(["bench", "--preset", "huge"])
    err = capsys.readouterr().err
    assert "invalid choice: 'huge'" in err
    assert all(name in err.split("choose from", 1)[1] for name in ("quick", "paper", "micro"))  # quoting varies


def test_cli_train_shows_run_and_training_progress(minari_root, tmp_path, monkeypatch, capsys):
    monkeypatch.setenv("MINARI_DATASETS_PATH", str(minari_root))
    argv = ["train", "--dataset", DATASET, "--method", "RLHF", "--preset", "micro", "--results", str(tmp_path)]
    assert main(argv) == 0
    captured = capsys.readouterr()
    assert "runs" in captured.err and "offline updates" in captured.err
    (line,) = [x for x in captured.out.splitlines() if x.startswith("policy: ")]
    assert load_policy(line.split()[1]).predict(np.eye(63, dtype=np.float32)[10])[0] in range(4)


def test_risky_envs_is_found_beside_the_interpreter_without_path(monkeypatch):
    import sys
    from pathlib import Path

    from drlhf_algos.benchmark.suite import risky_envs_command

    monkeypatch.setenv("PATH", "")
    beside = Path(sys.executable).parent / "risky-envs"
    assert risky_envs_command() == (str(beside) if beside.is_file() else None)
