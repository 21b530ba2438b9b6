"""Results a user can trust after a change: runs keyed by content, files checked on load, invalid actions refused,
errors with their context. One test per fault probe; each failed on the code before these checks."""

from __future__ import annotations

import hashlib
import importlib
import json
import shutil
import warnings
from pathlib import Path

import gymnasium as gym
import numpy as np
import pytest
import torch

from drlhf_algos._checked import CorruptFileError
from drlhf_algos.benchmark import RunSpec
from drlhf_algos.cli import main
from drlhf_algos.evaluation import InvalidActionError, evaluate
from drlhf_algos.offline import CODACConfig, FixedRewards, OfflineDataset, TrainConfig, make_learner, train
from drlhf_algos.reward import BradleyTerryConfig, load_model, save_model
from drlhf_algos.reward.models import PointRewardModel

execute_module = importlib.import_module("drlhf_algos.benchmark.execute")
DATASET = "risky/gridworld-layout1-tiny-v0"
MICRO = ["--dataset", DATASET, "--preset", "micro", "--quiet"]


@pytest.fixture
def built_root(tiny_gridworld_root):
    """The session's Minari root holding the tiny Gridworld dataset (conftest.py); copied before any change."""
    return tiny_gridworld_root


@pytest.fixture
def minari_root(built_root, tmp_path, monkeypatch) -> Path:
    """A private copy of the built root (mtimes kept), for tests that change the dataset."""
    root = tmp_path / "minari"
    shutil.copytree(built_root, root)
    monkeypatch.setenv("MINARI_DATASETS_PATH", str(root))
    return root


def flip_bytes(path: Path, count: int = 200) -> None:
    data = bytearray(path.read_bytes())
    middle = len(data) // 2
    data[middle : middle + count] = bytes(b ^ 0xFF for b in data[middle : middle + count])
    path.write_bytes(bytes(data))


def relabel(folder: Path) -> None:
    """Flip every label and update ``preference_sha256``: the dataset is now another one under the same id."""
    table = folder / "data" / "preferences.csv"
    header, *rows = table.read_text().splitlines()
    flipped = [",".join([*r.split(",")[:5], repr(1.0 - float(r.split(",")[5])), r.split(",")[6]]) for r in rows]
    text = "\n".join([header, *flipped]) + "\n"
    table.write_text(text)
    meta_path = folder / "data" / "metadata.json"
    metadata = json.loads(meta_path.read_text())
    metadata["preference_sha256"] = hashlib.sha256(text.encode()).hexdigest()
    meta_path.write_text(json.dumps(metadata))


def results(runs: Path) -> list[dict]:
    return [json.loads(p.read_text()) for p in sorted(runs.glob("*/result.json"))]


def test_a_relabelled_dataset_is_run_again_and_fits_a_new_reward_model(minari_root, tmp_path, capsys):
    runs = tmp_path / "runs"
    argv = ["train", "--method", "RLHF", *MICRO, "--results", str(runs)]
    assert main(argv) == 0
    relabel(minari_root / DATASET)
    assert main(argv) == 0
    first, second = results(runs)
    assert first["spec"]["dataset_digest"] != second["spec"]["dataset_digest"] != ""
    assert len(list((runs / "cache" / "reward_models").glob("*.pt"))) == 2  # fitted again, not a cache hit
    capsys.readouterr()
    assert main(["report", str(runs), "--no-figures"]) == 0
    captured = capsys.readouterr()
    assert f"the runs of {DATASET} were made on 2 different dataset contents" in captured.err
    assert captured.out.count(f"{DATASET} (content ") == 2


def test_flipped_hdf5_bytes_are_refused_before_any_run_naming_the_file(minari_root, tmp_path, capsys):
    flip_bytes(minari_root / DATASET / "data" / "main_data.hdf5")
    assert main(["train", "--method", "RLHF", *MICRO, "--results", str(tmp_path / "runs")]) == 2
    err = capsys.readouterr().err
    assert len(err.splitlines()) == 1 and "main_data.hdf5" in err and "does not match the checksum" in err
    assert f"risky-envs datasets build {DATASET}" in err and not (tmp_path / "runs").exists()


def test_a_flipped_cached_reward_model_is_refused_and_fitted_again(minari_root, tmp_path):
    runs = tmp_path / "runs"
    assert main(["train", "--method", "RLHF", *MICRO, "--results", str(runs)]) == 0
    (cached,) = (runs / "cache" / "reward_models").glob("*.pt")
    flip_bytes(cached)
    with pytest.warns(UserWarning, match=f"{cached.name}.*fitting the reward model again"):
        assert main(["train", "--method", "CQL-HF", *MICRO, "--results", str(runs)]) == 0  # same reward config
    load_model(cached)  # refitted: passes its checksum again
    rlhf, cql = sorted(results(runs), key=lambda r: r["spec"]["method"])[::-1]
    assert rlhf["episode_rewards"] == cql["episode_rewards"]  # the same model as the first fit: same seed


def test_save_model_checksums_catch_flipped_and_truncated_files(tmp_path):
    model = PointRewardModel(BradleyTerryConfig(), obs_dim=3, act_dim=2, context_length=None)
    path = tmp_path / "model.pt"
    save_model(model, path)
    payload = torch.load(path, weights_only=True)
    payload["state_dict"] = {k: v + 1 for k, v in payload["state_dict"].items()}  # valid zip, wrong weights
    torch.save(payload, path)
    with pytest.raises(CorruptFileError, match=f"{path} does not match its checksum"):
        load_model(path)
    save_model(model, path)
    path.write_bytes(path.read_bytes()[:100])
    with pytest.raises(CorruptFileError, match=f"{path} cannot be read"):
        load_model(path)


def test_a_truncated_checkpoint_is_refused_and_training_starts_over(tmp_path):
    rng = np.random.default_rng(0)
    obs = rng.standard_normal((64, 2)).astype(np.float32)
    dataset = OfflineDataset(obs, rng.integers(0, 2, 64), obs, np.ones(64, bool))
    rewards = FixedRewards(np.zeros(64))
    config = CODACConfig(hidden=(8, 8), n_quantiles=4, n_target_quantiles=4)
    schedule = TrainConfig(n_updates=6, batch_size=8, checkpoint_every=3)
    fresh = make_learner(config, dataset, rewards)
    train(fresh, dataset, rewards, schedule, seed=0, run_dir=tmp_path / "fresh")
    (tmp_path / "run").mkdir()
    (tmp_path / "run" / "checkpoint.pt").write_bytes((tmp_path / "fresh" / "checkpoint.pt").read_bytes()[:300])
    again = make_learner(config, dataset, rewards)
    with pytest.warns(UserWarning, match="checkpoint.pt cannot be read.*training again from update 0"):
        assert train(again, dataset, rewards, schedule, seed=0, run_dir=tmp_path / "run")  # ran all 6 updates
    for a, b in zip(fresh.critic.parameters(), again.critic.parameters(), strict=True):
        assert torch.equal(a, b)


class NaNPolicy:
    def predict(self, obs, state=None, episode_start=None, deterministic=True):
        return np.full(2, np.nan, dtype=np.float32), None


class NaNPlugin:
    """A third-party method whose policy outputs NaN: its run must be an error, never a row."""

    def run(self, spec, context):
        from drlhf_algos.benchmark import RunOutcome

        return RunOutcome.from_evaluation(context.evaluate(NaNPolicy(), n_episodes=2))


def make_nan_plugin():
    return NaNPlugin()


def test_a_nan_plugin_on_swimmer_is_an_error_naming_the_plugin_and_writes_no_row(tmp_path, monkeypatch):
    pytest.importorskip("mujoco")
    import risky_envs  # noqa: F401  (registers RiskySwimmer-v0)

    swimmer = lambda: gym.wrappers.FlattenObservation(gym.make("RiskySwimmer-v0"))  # noqa: E731
    monkeypatch.setattr(execute_module, "_env_factory", lambda spec: swimmer)  # no dataset needed to evaluate
    spec = RunSpec("RiskySwimmer-v0", "risky/swimmer-v0", f"{__name__}:make_nan_plugin", 0, "micro")
    with pytest.raises(execute_module.RunFailed) as caught:
        execute_module.execute(spec, tmp_path)
    message = str(caught.value)
    assert f"{__name__}:make_nan_plugin seed 0" in message and f"policy {__name__}:NaNPolicy" in message
    assert "in RiskySwimmer-v0: non-finite action" in message and not list(tmp_path.glob("*/result.json"))
    env = gym.make("RiskySwimmer-v0")  # the env refuses it too, for callers other than the evaluation
    env.reset(seed=0)
    with pytest.raises(ValueError, match="RiskySwimmer-v0: action \\[1e\\+300, nan\\] is not finite"):
        env.step(np.array([1e300, np.nan]))
    env.close()


class _Constant:
    def __init__(self, action):
        self.action = action

    def predict(self, obs, state=None, episode_start=None, deterministic=True):
        return self.action, None


def test_the_gridworld_refuses_a_non_integral_action_naming_env_and_policy():
    import risky_envs  # noqa: F401

    with pytest.raises(InvalidActionError) as caught:
        evaluate(_Constant(1.5), "RiskyGridworld-v1", n_episodes=1)
    assert f"policy {__name__}:_Constant at step 0" in str(caught.value)
    assert "RiskyGridworld-v1: action must be an integer in [0, 4), got 1.5" in str(caught.value)


def test_a_truncated_result_is_one_line_naming_its_path(minari_root, tmp_path, capsys):
    runs = tmp_path / "runs"
    argv = ["train", "--method", "RLHF", *MICRO, "--results", str(runs)]
    assert main(argv) == 0
    (path,) = runs.glob("*/result.json")
    path.write_text(path.read_text()[:500])
    capsys.readouterr()
    assert main(argv) == 2
    err = capsys.readouterr().err
    assert len(err.splitlines()) == 1 and str(path) in err and "delete it" in err


@pytest.mark.parametrize(
    ("extra", "message"),
    [
        (["--methods", "RLHF", "--override", "evaluation.episodes=0"], "evaluation.episodes must be an integer >= 1"),
        (["--methods", "RLHF", "RLHF"], "--methods: RLHF given more than once"),
        (["--seeds", "0", "0"], "--seeds: 0 given more than once"),
    ],
)
def test_bad_plans_are_refused_before_any_work(extra, message, tmp_path, monkeypatch, capsys):
    monkeypatch.setenv("MINARI_DATASETS_PATH", str(tmp_path / "minari"))
    argv = ["bench", *extra, "--preset", "micro", "--results", str(tmp_path / "runs"), "--quiet"]
    assert main(argv) == 2
    err = capsys.readouterr().err
    assert message in err and len(err.splitlines()) == 1
    assert not (tmp_path / "runs").exists() and not list((tmp_path / "minari").glob("*/*"))  # nothing built


@pytest.mark.parametrize(
    ("extra", "message"),
    [
        (["--workers", "0"], "argument --workers: must be >= 1, got 0"),
        (["--workers", "-3"], "argument --workers: must be >= 1, got -3"),
        (["--seeds", "99999999999999999999999"], "seeds must be in [0, 2**32)"),
    ],
)
def test_bad_counts_are_refused_by_the_parser(extra, message, tmp_path, capsys):
    with pytest.raises(SystemExit):
        main(["bench", *extra, "--results", str(tmp_path / "runs")])
    err = capsys.readouterr().err
    assert err.startswith("drlhf bench: error: ") and message in err and len(err.splitlines()) == 1
    assert not (tmp_path / "runs").exists()


def test_errors_are_one_line_and_debug_shows_the_traceback(tmp_path, capsys):
    results = tmp_path / "file"
    results.write_text("")
    assert main(["bench", "--results", str(results)]) == 2
    assert capsys.readouterr().err.strip() == (
        f"drlhf: error: --results {results} is a file, not a results folder (--debug for the traceback)"
    )
    with pytest.raises(ValueError, match="is a file"), warnings.catch_warnings():
        main(["bench", "--results", str(results), "--debug"])
