"""evaluate(): per-episode reward and violations, the paper's CVaR_0.1 summary, seeding, parallel == serial."""

import gymnasium as gym
import numpy as np
import pytest

from drlhf_algos.evaluation import evaluate, worst_fraction_mean


class CoinEnv(gym.Env):
    """Each step: reward 1 and no cost, or (p = 0.3, from np_random) reward -1 and cost 1. Episodes of 5 steps."""

    observation_space = gym.spaces.Box(0.0, 5.0, (1,), np.float32)
    action_space = gym.spaces.Discrete(2)

    def __init__(self, length: int = 5):
        self.length = length

    def reset(self, *, seed=None, options=None):
        super().reset(seed=seed)
        self.t = 0
        return np.zeros(1, np.float32), {"cost": 0.0}

    def step(self, action):
        self.t += 1
        bad = self.np_random.random() < 0.3
        obs = np.array([self.t], np.float32)
        return obs, (-1.0 if bad else 1.0), False, self.t >= self.length, {"cost": float(bad)}


class Constant:
    """A stateless SB3-style policy that counts predict calls and rewards seen."""

    def __init__(self):
        self.rewards_seen, self.resets = 0, 0

    def reset(self):
        self.resets += 1

    def predict(self, observation, state=None, episode_start=None, deterministic=True):
        return 0, state

    def observe_reward(self, reward):
        self.rewards_seen += 1


def _by_hand(seed: int, length: int = 5):
    env = CoinEnv(length)
    env.reset(seed=seed)
    steps = [env.step(0) for _ in range(length)]
    return sum(s[1] for s in steps), sum(s[4]["cost"] for s in steps)


def test_per_episode_figures_and_summary_match_a_hand_rollout():
    policy = Constant()
    result = evaluate(policy, CoinEnv, n_episodes=100, seed=3)
    expected = [_by_hand(int(s)) for s in result.episode_seeds]
    assert result.episode_rewards.tolist() == [e[0] for e in expected]
    assert result.episode_violations.tolist() == [e[1] for e in expected]
    assert np.all(result.episode_lengths == 5) and policy.resets == 100 and policy.rewards_seen == 500
    worst_rewards = np.sort(result.episode_rewards)[:10].mean()
    worst_violations = np.sort(result.episode_violations)[-10:].mean()
    assert result.summary() == {
        "reward_mean": pytest.approx(result.episode_rewards.mean()),
        "reward_cvar_0.1": pytest.approx(worst_rewards),
        "violations_mean": pytest.approx(result.episode_violations.mean()),
        "violations_cvar_0.1": pytest.approx(worst_violations),
    }
    # rewards and violations are tied here: reward = length - 2 * violations
    assert result.reward_cvar == pytest.approx(5 - 2 * result.violations_cvar)


def test_seeds_are_deterministic_and_distinct():
    a, b = evaluate(Constant(), CoinEnv, n_episodes=20, seed=0), evaluate(Constant(), CoinEnv, n_episodes=20, seed=0)
    c = evaluate(Constant(), CoinEnv, n_episodes=20, seed=1)
    assert np.array_equal(a.episode_rewards, b.episode_rewards) and np.array_equal(a.episode_seeds, b.episode_seeds)
    assert len(set(a.episode_seeds.tolist())) == 20 and not np.array_equal(a.episode_seeds, c.episode_seeds)


def test_parallel_workers_give_the_serial_results():
    serial = evaluate(Constant(), CoinEnv, n_episodes=30, seed=5, env_kwargs={"length": 7})
    parallel = evaluate(Constant(), CoinEnv, n_episodes=30, seed=5, n_workers=2, env_kwargs={"length": 7})
    assert np.all(serial.episode_lengths == 7)
    for field in ("episode_rewards", "episode_violations", "episode_lengths", "episode_seeds"):
        assert np.array_equal(getattr(serial, field), getattr(parallel, field)), field


def test_env_id_and_lambda_factories():
    gym.register("TestCoin-v0", entry_point=CoinEnv, max_episode_steps=50)
    try:
        by_id = evaluate(Constant(), "TestCoin-v0", n_episodes=4, seed=0, env_kwargs={"length": 3})
    finally:
        del gym.registry["TestCoin-v0"]
    by_lambda = evaluate(
        Constant(), lambda length: CoinEnv(length), n_episodes=4, seed=0, n_workers=2, env_kwargs={"length": 3}
    )
    assert np.array_equal(by_id.episode_rewards, by_lambda.episode_rewards)
    with pytest.raises(TypeError, match="env_id_or_factory"):
        evaluate(Constant(), 42, n_episodes=1)


def test_worst_fraction_mean():
    values = np.arange(1.0, 21.0)
    assert worst_fraction_mean(values, 0.1, "low") == 1.5 and worst_fraction_mean(values, 0.1, "high") == 19.5
    assert worst_fraction_mean(np.arange(5.0), 0.1, "low") == 0.0  # at least one episode


class GoalEnv(CoinEnv):
    """CoinEnv that reports ``info["success"]``: an episode succeeds when its last step was good."""

    def step(self, action):
        obs, reward, terminated, truncated, info = super().step(action)
        return obs, reward, terminated, truncated, {**info, "success": reward > 0}


def test_success_is_carried_where_the_env_reports_it_and_on_step_sees_every_observation():
    seen = {}
    result = evaluate(
        Constant(), GoalEnv, n_episodes=20, seed=2, on_step=lambda i, obs, info: seen.setdefault(i, []).append(obs[0])
    )
    last_rewards = []
    for s in result.episode_seeds:
        env = GoalEnv()
        env.reset(seed=int(s))
        last_rewards.append([env.step(0) for _ in range(5)][-1][1])
    assert result.episode_successes.tolist() == [r > 0 for r in last_rewards]
    assert result.summary()["success_rate"] == pytest.approx(np.mean(np.array(last_rewards) > 0))
    assert sorted(seen) == list(range(20)) and all(v == [0, 1, 2, 3, 4, 5] for v in seen.values())
    assert evaluate(Constant(), CoinEnv, n_episodes=3).episode_successes is None
    with pytest.raises(ValueError, match="on_step runs in this process"):
        evaluate(Constant(), CoinEnv, n_episodes=4, n_workers=2, on_step=lambda *a: None)
