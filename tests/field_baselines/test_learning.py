"""IQL, CPL and IPL learn tasks with known answers: IQL on the Gridworld's true rewards reaches the goal by the
return-maximising (shortest) path; CPL ranks held-out segment pairs as their labels do; CPL and IPL act as the
preferred segments do."""

from __future__ import annotations

import numpy as np
import pytest
import torch
from field_baselines.cpl import CPLConfig, preference_accuracy, train_cpl
from field_baselines.ipl import IPLConfig, train_ipl
from field_baselines.iql import IQLConfig, train_iql, transitions_of

TINY = "risky/gridworld/layout1-tiny-v1"


@pytest.fixture(scope="module")
def gridworld(tmp_path_factory):
    from risky_envs.datasets.builder import build

    root = tmp_path_factory.mktemp("minari")
    with pytest.MonkeyPatch.context() as mp:
        mp.setenv("MINARI_DATASETS_PATH", str(root))
        build(TINY)
        yield root


def test_iql_on_true_rewards_takes_the_return_maximising_path(gridworld, monkeypatch):
    monkeypatch.setenv("MINARI_DATASETS_PATH", str(gridworld))
    from drlhf_algos import evaluate, from_minari
    from drlhf_algos.dataset_env import dataset_env

    data = from_minari(TINY)
    config = IQLConfig(hidden=(64, 64), n_updates=600, batch_size=64, lr=1e-3)
    learner = train_iql(transitions_of(data, data.privileged.rewards), config, seed=0, num_actions=data.num_actions)
    result = evaluate(learner.policy, dataset_env(TINY), n_episodes=10, seed=0)
    # reward 1 at the goal only, discount 0.99: the 8-step path beats the 14-step one; noise may add a step or two
    assert result.episode_rewards.tolist() == [1.0] * 10
    assert np.mean(result.episode_lengths) < 11


def _synthetic_pairs(n: int, rng: np.random.Generator) -> dict:
    """Pairs of 6-step segments over 5 one-hot states: the preferred one takes action ``state % 4`` at every step,
    the other a uniformly random action; the side of the preferred segment is random."""
    states = rng.integers(0, 5, size=(n, 2, 6))
    actions = np.where(np.arange(2)[None, :, None] == 0, states % 4, rng.integers(0, 4, size=(n, 2, 6)))
    swap = rng.random(n) < 0.5
    states[swap], actions[swap] = states[swap][:, ::-1], actions[swap][:, ::-1]
    return {
        "obs": torch.as_tensor(np.eye(5, dtype=np.float32)[states]),
        "next_obs": torch.as_tensor(np.eye(5, dtype=np.float32)[rng.integers(0, 5, size=(n, 2, 6))]),
        "terminated": torch.zeros(n, 2, 6),
        "actions": torch.as_tensor(actions),
        "mask": torch.ones(n, 2, 6),
        "label": torch.as_tensor(np.where(swap, 0.0, 1.0), dtype=torch.float32),
    }


def test_cpl_ranks_held_out_pairs_as_labelled_and_acts_as_the_preferred_segments():
    pairs = _synthetic_pairs(400, np.random.default_rng(0))
    config = CPLConfig(hidden=(32,), n_updates=300, batch_size=32, lr=3e-3, bc_coeff=0.0)
    policy, accuracy = train_cpl(pairs, config, seed=0, num_actions=4)
    assert accuracy >= 0.9
    fresh = _synthetic_pairs(200, np.random.default_rng(1))
    assert preference_accuracy(policy, fresh, config.alpha) >= 0.9
    chosen = [int(policy.predict(np.eye(5, dtype=np.float32)[s])[0]) for s in range(5)]
    assert chosen == [s % 4 for s in range(5)]


def test_ipl_acts_as_the_preferred_segments():
    """The implicit reward of the preferred actions is higher, so their advantage is, and the policy takes them."""
    pairs = _synthetic_pairs(400, np.random.default_rng(0))
    config = IPLConfig(hidden=(32,), n_updates=400, batch_size=32, lr=3e-3)
    learner = train_ipl(pairs, config, seed=0, num_actions=4)
    chosen = [int(learner.policy.predict(np.eye(5, dtype=np.float32)[s])[0]) for s in range(5)]
    assert chosen == [s % 4 for s in range(5)]
