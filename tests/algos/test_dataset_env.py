"""The evaluation env of a dataset, and the one line a policy gives when it gets observations it was not trained on."""

from __future__ import annotations

import gymnasium as gym
import numpy as np
import pytest

torch = pytest.importorskip("torch")

from drlhf_algos import dataset_env, evaluate, from_minari  # noqa: E402
from drlhf_algos.offline.networks import EnsembleMLP, TanhGaussianActor  # noqa: E402
from drlhf_algos.offline.policies import ActorPolicy, DiscreteGreedyPolicy  # noqa: E402

DATASET = "risky/gridworld-layout1-tiny-v0"


@pytest.fixture
def minari_root(tiny_gridworld_root):
    return tiny_gridworld_root  # built once per session (conftest.py); these tests only read it


@pytest.fixture
def gridworld(minari_root, monkeypatch):
    """The tiny Gridworld data (cells one-hot) and a greedy policy over a critic of that input size."""
    monkeypatch.setenv("MINARI_DATASETS_PATH", str(minari_root))
    data = from_minari(DATASET)
    torch.manual_seed(0)
    critic = EnsembleMLP(2, data.obs_dim, data.num_actions, hidden=(8,))
    return data, DiscreteGreedyPolicy(critic)


def test_the_policy_acts_in_the_dataset_env(gridworld):
    data, policy = gridworld
    make_env = dataset_env(DATASET)
    assert policy.obs_dim == data.obs_dim == make_env().observation_space.shape[0] == 63
    result = evaluate(policy, make_env, n_episodes=2)
    assert result.episode_rewards.shape == (2,) and np.all(result.episode_lengths >= 1)


def test_evaluate_on_the_raw_env_names_the_flattening_in_one_line(gridworld):
    """The README's ``evaluate(policy, "RiskyGridworld-v1")`` on one-hot data: a matmul error before."""
    _, policy = gridworld
    with pytest.raises(ValueError) as err:
        evaluate(policy, "RiskyGridworld-v0", n_episodes=2, env_kwargs={"layout": 1})
    message = str(err.value)
    assert "\n" not in message
    assert message.startswith("RiskyGridworld-v0: the env gives Discrete(63) observations (flattened: 63 numbers)")
    assert "one-hot" in message and "drlhf_algos.dataset_env(DATASET_ID)" in message and "FlattenObservation" in message


@pytest.mark.parametrize("observation", [np.int64(5), np.zeros(62), np.zeros((3, 64)), {"cell": 5}])
def test_predict_on_a_mismatched_observation_names_the_flattening(gridworld, observation):
    _, policy = gridworld
    with pytest.raises(ValueError, match="the policy.s? 63 (inputs|flat numbers).*Discrete one-hot") as err:
        policy.predict(observation)
    assert "\n" not in str(err.value)


def _pendulum(**kwargs):
    """Pendulum-v1 with the ``info["cost"]`` (always 0) that ``evaluate`` sums."""

    class NoCost(gym.Wrapper):
        def step(self, action):
            obs, reward, terminated, truncated, info = self.env.step(action)
            return obs, reward, terminated, truncated, {**info, "cost": 0.0}

    return NoCost(gym.make("Pendulum-v1", **kwargs))


def test_a_continuous_policy_checks_its_box_too():
    """Pendulum-v1 gives Box(3,): a 3-input actor runs in it, a 4-input one is refused before the first step."""
    policy = ActorPolicy(TanhGaussianActor(obs_dim=3, act_dim=1, hidden=(8,), low=[-2.0], high=[2.0]))
    assert policy.predict(np.zeros((5, 3)))[0].shape == (5, 1)
    assert evaluate(policy, _pendulum, n_episodes=1).episode_lengths.tolist() == [200]
    wide = ActorPolicy(TanhGaussianActor(obs_dim=4, act_dim=1, hidden=(8,), low=[-2.0], high=[2.0]))
    with pytest.raises(ValueError, match=r"^Pendulum-v1: the env gives Box\(.*\(3,\).*, the policy takes 4 flat"):
        evaluate(wide, _pendulum, n_episodes=1)
    with pytest.raises(ValueError, match=r"observation of shape \(5,\) does not match the policy's 4 inputs"):
        wide.predict(np.zeros(5))
