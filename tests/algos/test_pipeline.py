"""The pipeline as one library call: its stages compose to the same run as ``run_pipeline``, each is timed, and the
harness's paper methods are that call (same per-episode results through ``drlhf bench``)."""

from __future__ import annotations

import numpy as np
import pytest

from drlhf_algos import pipeline
from drlhf_algos.benchmark import RunSpec, run_sweep
from drlhf_algos.dataset_env import dataset_env
from drlhf_algos.methods import method_config
from drlhf_algos.preferences import from_minari

DATASET = "risky/gridworld-layout1-tiny-v0"
STAGES = ["fit_reward", "relabel", "normalise", "dataset", "learner", "train", "evaluate"]


@pytest.fixture(scope="module")
def minari_root(tiny_gridworld_root):
    return tiny_gridworld_root


def test_the_stages_by_hand_give_the_run_pipeline_gives(minari_root, monkeypatch):
    monkeypatch.setenv("MINARI_DATASETS_PATH", str(minari_root))
    data, env, config = from_minari(DATASET), dataset_env(DATASET), method_config("RLHF", "micro")
    done = pipeline.run_pipeline(data, config, seed=3, env_factory=env)
    assert list(done.seconds) == STAGES and all(s >= 0 for s in done.seconds.values())
    assert len(done.evaluation.episode_rewards) == config.evaluation.episodes

    watch = pipeline.Stopwatch()
    model = pipeline.fit_reward(data, config.reward, 3, watch=watch)
    rewards = pipeline.normalise(pipeline.relabel_rewards(model, data, watch), config, model, watch)
    dataset = pipeline.offline_dataset(data, watch)
    learner = pipeline.build_learner(config.offline, dataset, rewards.source, 3, watch=watch)
    pipeline.train_learner(learner, dataset, rewards.source, config.train, 3, watch=watch)
    policy = pipeline.acting_policy(learner, rewards, data.num_actions, config.offline)
    result = pipeline.evaluate_policy(policy, env, config.evaluation.episodes, 3, watch=watch)
    assert list(watch.seconds) == STAGES
    np.testing.assert_array_equal(result.episode_rewards, done.evaluation.episode_rewards)
    np.testing.assert_array_equal(result.episode_violations, done.evaluation.episode_violations)
    assert rewards.normaliser == done.rewards.normaliser and rewards.normaliser.mode == "cost"
    np.testing.assert_array_equal(rewards.source.expected, done.rewards.source.expected)
    assert rewards.source.expected.max() == pytest.approx(0.0, abs=1e-6)  # "cost": every expected step costs


def test_without_a_reward_model_it_trains_on_the_true_rewards(minari_root, monkeypatch):
    monkeypatch.setenv("MINARI_DATASETS_PATH", str(minari_root))
    data = from_minari(DATASET)
    done = pipeline.run_pipeline(data, method_config("Oracle", "micro"), seed=0, env_factory=dataset_env(DATASET))
    assert list(done.seconds) == STAGES[3:] and done.rewards.model is None and done.rewards.normaliser is None
    np.testing.assert_array_equal(done.rewards.source.expected, data.privileged.rewards)


@pytest.mark.parametrize("method", ["RLHF", "D-RLHF"])
def test_a_paper_method_through_the_harness_is_the_pipeline_call(minari_root, tmp_path, monkeypatch, method):
    """Its learning-curve evaluations during training and its reward-model cache change nothing of the run."""
    monkeypatch.setenv("MINARI_DATASETS_PATH", str(minari_root))
    spec = RunSpec("RiskyGridworld-v0", DATASET, method, 1, "micro", (("layout", 1),))
    (stored,) = run_sweep([spec], str(tmp_path), progress=False)
    config = method_config(method, "micro")
    done = pipeline.run_pipeline(from_minari(DATASET), config, seed=1, env_factory=dataset_env(DATASET))
    assert stored["episode_rewards"] == done.evaluation.episode_rewards.tolist()
    assert stored["episode_violations"] == done.evaluation.episode_violations.tolist()
    assert set(stored["extra"]["stage_seconds"]) == {"reward_model", "offline_rl", "evaluation"}
    curve, successes = stored["extra"]["curve"], stored["episode_successes"]
    assert len(curve["success_rate"]) == len(curve["update"]) == config.evaluation.curve_points
    assert all(0.0 <= rate <= 1.0 for rate in curve["success_rate"])
    assert {"critic_td_loss", "conservative_penalty"} <= set(curve["losses"])
    assert all(len(trace) == len(curve["update"]) for trace in curve["losses"].values())
    ends = stored["extra"]["failed_ends"]  # one [x, y] cell centre per episode that did not reach the goal
    assert len(ends) == successes.count(False) and all(len(end) == 2 for end in ends)
