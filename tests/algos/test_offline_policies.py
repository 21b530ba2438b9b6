"""Learned policies: save/load round trips, SB3's evaluate_policy, and the static-CVaR threshold across steps."""

import gymnasium as gym
import numpy as np
import pytest
import torch
from stable_baselines3.common.evaluation import evaluate_policy

from drlhf_algos.evaluation import evaluate
from drlhf_algos.offline import (
    CODACConfig,
    CQLConfig,
    FixedRewards,
    OfflineDataset,
    StaticCVaRPolicy,
    TrainConfig,
    learned_policy,
    load_policy,
    make_learner,
    train,
)

GAMMA = 0.9


class Corridor(gym.Env):
    """Walk right along 4 cells (-1 per step); action 0 stays, 1 moves right. One-hot position."""

    observation_space = gym.spaces.Box(0.0, 1.0, (4,), np.float32)
    action_space = gym.spaces.Discrete(2)

    def reset(self, *, seed=None, options=None):
        super().reset(seed=seed)
        self.pos, self.t = 0, 0
        return np.eye(4, dtype=np.float32)[0], {"cost": 0.0}

    def step(self, action):
        self.pos, self.t = min(self.pos + int(action), 3), self.t + 1
        return np.eye(4, dtype=np.float32)[self.pos], -1.0, self.pos == 3, self.t >= 8, {"cost": 0.0}


class ContinuousCorridor(gym.Env):
    observation_space = gym.spaces.Box(-10.0, 10.0, (2,), np.float32)
    action_space = gym.spaces.Box(-1.0, 1.0, (1,), np.float32)

    def reset(self, *, seed=None, options=None):
        super().reset(seed=seed)
        self.x, self.t = 0.0, 0
        return np.array([self.x, 0.0], np.float32), {"cost": 0.0}

    def step(self, action):
        self.x, self.t = self.x + float(np.clip(action, -1, 1)[0]), self.t + 1
        return np.array([self.x, 1.0], np.float32), -abs(self.x - 2.0), self.x >= 2.0, self.t >= 6, {"cost": 0.0}


def _data(env_cls, policy, n_episodes=30, seed=0):
    rng, env, rows = np.random.default_rng(seed), env_cls(), []
    for _ in range(n_episodes):
        obs, _ = env.reset(seed=int(rng.integers(1000)))
        done = False
        while not done:
            action = policy(rng)
            nxt, reward, terminated, truncated, _ = env.step(action)
            rows.append((obs, action, reward, nxt, terminated, truncated))
            obs, done = nxt, terminated or truncated
    obs, act, rew, nxt, term, trunc = (np.array(c) for c in zip(*rows, strict=True))
    return OfflineDataset(obs, act, nxt, term, trunc), FixedRewards(rew)


@pytest.fixture(scope="module")
def discrete_data():
    torch.set_num_threads(1)
    return _data(Corridor, lambda rng: int(rng.random() < 0.8))


@pytest.fixture(scope="module")
def continuous_data():
    torch.set_num_threads(1)
    return _data(ContinuousCorridor, lambda rng: rng.uniform(-1, 1, 1).astype(np.float32))


def _learned(config, data, n_updates=60):
    dataset, rewards = data
    learner = make_learner(config, dataset, rewards)
    train(learner, dataset, rewards, TrainConfig(n_updates=n_updates, batch_size=32), seed=0)
    return learned_policy(learner)


QUANT = dict(hidden=(16, 16), n_quantiles=8, n_target_quantiles=8, gamma=GAMMA)
DISCRETE = {
    "cql": CQLConfig(hidden=(16, 16)),
    "codac": CODACConfig(**QUANT, objective="expectation"),
    "codac-cvar": CODACConfig(**QUANT, objective="cvar"),
    "static": CODACConfig(**QUANT, objective="static_cvar"),
}
CONTINUOUS = {
    "cql": CQLConfig(hidden=(16, 16)),
    "codac-cvar": CODACConfig(**QUANT, objective="cvar"),
    "static": CODACConfig(**QUANT, objective="static_cvar"),
}


def _rollout_actions(policy, env, seed=0):
    obs, _ = env.reset(seed=seed)
    actions, start, done = [], True, False
    while not done:
        action, _ = policy.predict(obs, episode_start=np.array([start]))
        obs, reward, terminated, truncated, _ = env.step(action)
        if hasattr(policy, "observe_reward"):
            policy.observe_reward(reward)
        actions.append(np.asarray(action).tolist())
        start, done = False, terminated or truncated
    return actions


@pytest.mark.parametrize("name", list(DISCRETE))
def test_discrete_policy_save_load_round_trip(tmp_path, discrete_data, name):
    policy = _learned(DISCRETE[name], discrete_data)
    policy.save(tmp_path / "policy.pt")
    loaded = load_policy(tmp_path / "policy.pt")
    assert type(loaded) is type(policy)
    assert _rollout_actions(loaded, Corridor()) == _rollout_actions(policy, Corridor())
    obs = np.eye(4, dtype=np.float32)
    assert np.array_equal(loaded.predict(obs)[0], policy.predict(obs)[0])


@pytest.mark.parametrize("name", list(CONTINUOUS))
def test_continuous_policy_save_load_round_trip(tmp_path, continuous_data, name):
    policy = _learned(CONTINUOUS[name], continuous_data)
    policy.save(tmp_path / "policy.pt")
    loaded = load_policy(tmp_path / "policy.pt")
    assert _rollout_actions(loaded, ContinuousCorridor()) == _rollout_actions(policy, ContinuousCorridor())
    action, _ = loaded.predict(np.zeros(2, np.float32))
    assert action.shape == (1,) and -1 <= action[0] <= 1


def test_load_rejects_other_files(tmp_path):
    torch.save({"weights": torch.zeros(2)}, tmp_path / "other.pt")
    with pytest.raises(ValueError, match="not a saved drlhf_algos policy"):
        load_policy(tmp_path / "other.pt")


@pytest.mark.parametrize("name", ["cql", "codac"])
def test_sb3_evaluate_policy_works_and_agrees_with_evaluate(discrete_data, name):
    policy = _learned(DISCRETE[name], discrete_data, n_updates=300)
    rewards, lengths = evaluate_policy(policy, Corridor(), n_eval_episodes=5, return_episode_rewards=True, warn=False)
    ours = evaluate(policy, Corridor, n_episodes=5, seed=0)
    assert sorted(rewards) == sorted(ours.episode_rewards.tolist())
    assert lengths == [3] * 5  # it learned to walk right


def test_static_cvar_policy_in_sb3_needs_the_reward_callback(discrete_data):
    policy = _learned(DISCRETE["static"], discrete_data, n_updates=300)
    with pytest.raises(RuntimeError, match="observe_reward"):
        evaluate_policy(policy, Corridor(), n_eval_episodes=2, warn=False)
    policy.reset()
    rewards, _ = evaluate_policy(
        policy, Corridor(), n_eval_episodes=3, callback=policy.sb3_callback, return_episode_rewards=True, warn=False
    )
    assert rewards == evaluate(policy, Corridor, n_episodes=3).episode_rewards.tolist()


def test_static_cvar_threshold_moves_by_the_observed_reward(discrete_data):
    policy = _learned(DISCRETE["static"], discrete_data)
    env = Corridor()
    obs, _ = env.reset(seed=0)
    _, q0 = policy.predict(obs, episode_start=np.array([True]))
    obs, reward, *_ = env.step(1)
    policy.observe_reward(reward)
    _, q1 = policy.predict(obs, episode_start=np.array([False]))
    assert q1[0] == pytest.approx((q0[0] - reward) / GAMMA)


@pytest.mark.parametrize("kind", ["discrete", "continuous"])
def test_static_cvar_thresholds_beyond_the_range_act_as_at_its_edge(discrete_data, continuous_data, kind):
    """q drifts out of the trained range along long episodes (q <- (q - r) / gamma); the networks then see the
    edge's input, where W's maximiser is the one beyond the edge, instead of extrapolating (static_cvar)."""
    data, obs = (discrete_data, np.eye(4, dtype=np.float32)) if kind == "discrete" else (continuous_data, None)
    policy = _learned(CONTINUOUS["static"] if kind == "continuous" else DISCRETE["static"], data)
    if obs is None:
        obs = np.stack([np.array([x, 1.0], np.float32) for x in (0.0, 0.5, 1.0, 1.5)])
    obs = torch.as_tensor(obs)
    low, high = policy.scaler.low, policy.scaler.high
    for edge, beyond in ((high, high + 1e4), (low, low - 1e4)):
        at_edge, far = torch.full((len(obs),), edge), torch.full((len(obs),), beyond)
        if kind == "continuous":
            actions = policy._act(obs, at_edge)
            assert torch.equal(policy._act(obs, far), actions)
            assert torch.equal(policy._quantiles(obs, far, actions), policy._quantiles(obs, at_edge, actions))
        else:
            assert torch.equal(policy._quantiles(obs, far), policy._quantiles(obs, at_edge))
    inside = torch.full((len(obs),), (low + high) / 2)
    assert not torch.equal(policy.scaler.augment(obs, inside), policy.scaler.augment(obs, far))


def test_static_cvar_reward_fn_replaces_observe_reward(discrete_data):
    base = _learned(DISCRETE["static"], discrete_data)
    policy = StaticCVaRPolicy(
        base.critic,
        tuple(base._kwargs["threshold_range"]),
        GAMMA,
        0.1,
        n_quantiles=8,
        reward_fn=lambda obs, actions: np.full(len(obs), -2.0),
    )
    obs = np.eye(4, dtype=np.float32)[[0, 1]]
    _, q0 = policy.predict(obs, episode_start=np.array([True, True]))
    policy.observe_reward(np.array([100.0, 100.0]))  # env rewards are ignored: q follows reward_fn
    _, q1 = policy.predict(obs, episode_start=np.array([False, True]))
    assert q1[0] == pytest.approx((q0[0] + 2.0) / GAMMA) and q1[1] == pytest.approx(q0[1])


def test_parallel_evaluation_of_a_torch_policy_equals_serial(discrete_data):
    policy = _learned(DISCRETE["static"], discrete_data)
    serial = evaluate(policy, Corridor, n_episodes=6, seed=2)
    parallel = evaluate(policy, Corridor, n_episodes=6, seed=2, n_workers=2)
    assert np.array_equal(serial.episode_rewards, parallel.episode_rewards)
    assert np.array_equal(serial.episode_lengths, parallel.episode_lengths)
