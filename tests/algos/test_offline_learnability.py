"""Known answer on a tiny fork MDP: from the same offline data, risk-neutral learners take the short risky path,
the static-CVaR learner takes the long safe one.

States (one-hot): S, R, A1..A4, and the terminal G and Pit. At S action 0 goes to R (risky), action 1 to A1.
From R (stochastic transition) the agent reaches G with probability 0.85 or falls into the Pit with 0.15.
A1 -> A2 -> A3 -> A4 -> G whatever the action. Every step costs -1; the Pit costs 10 more.
With gamma = 0.9: risky return -1.9 (p 0.85) or -10.9 (p 0.15), mean -3.25, CVaR_0.1 -10.9;
safe return -4.095 for sure. Expectation prefers risky, CVaR_0.1 prefers safe.
"""

import gymnasium as gym
import numpy as np
import pytest
import torch

from drlhf_algos.evaluation import evaluate
from drlhf_algos.offline import (
    CODACConfig,
    CQLConfig,
    FixedRewards,
    OfflineDataset,
    TrainConfig,
    learned_policy,
    make_learner,
    train,
)

S, R, A1, A4, G, PIT = 0, 1, 2, 5, 6, 7
N_STATES = 8
GAMMA = 0.9
P_FALL = 0.15


class ForkEnv(gym.Env):
    observation_space = gym.spaces.Box(0.0, 1.0, (N_STATES,), np.float32)
    action_space = gym.spaces.Discrete(2)

    def _obs(self):
        obs = np.zeros(N_STATES, np.float32)
        obs[self.state] = 1.0
        return obs

    def _info(self):
        return {"cost": float(self.state == R), "in_risky_region": self.state == R}

    def reset(self, *, seed=None, options=None):
        super().reset(seed=seed)
        self.state = S
        return self._obs(), self._info()

    def step(self, action):
        reward, terminated = -1.0, False
        if self.state == S:
            self.state = R if int(action) == 0 else A1
        elif self.state == R:
            self.state = PIT if self.np_random.random() < P_FALL else G
            reward, terminated = (-11.0 if self.state == PIT else -1.0), True
        elif self.state == A4:
            self.state, terminated = G, True
        else:
            self.state += 1
        return self._obs(), reward, terminated, False, self._info()


def fork_dataset(n_episodes: int = 300, seed: int = 0):
    """Half the episodes take the risky branch, half the safe one; other actions are uniform."""
    rng = np.random.default_rng(seed)
    env = ForkEnv()
    columns = {k: [] for k in ("obs", "act", "rew", "next", "term")}
    for episode in range(n_episodes):
        obs, _ = env.reset(seed=int(rng.integers(2**31)))
        done = False
        while not done:
            action = episode % 2 if env.state == S else int(rng.integers(2))
            nxt, reward, done, _, _ = env.step(action)
            for key, value in zip(columns, (obs, action, reward, nxt, done), strict=True):
                columns[key].append(value)
            obs = nxt
    dataset = OfflineDataset(
        np.array(columns["obs"]), np.array(columns["act"]), np.array(columns["next"]), np.array(columns["term"])
    )
    return dataset, FixedRewards(np.array(columns["rew"]))


SMALL = dict(hidden=(64, 64), gamma=GAMMA, critic_lr=1e-3, tau=0.02, cql_weight=0.1)
QUANTILES = dict(n_quantiles=16, n_target_quantiles=16)
TRAIN = TrainConfig(n_updates=1200, batch_size=64)


@pytest.fixture(scope="module")
def fork_data():
    torch.set_num_threads(1)
    return fork_dataset()


def _trained_policy(config, data):
    dataset, rewards = data
    learner = make_learner(config, dataset, rewards, seed=0)
    train(learner, dataset, rewards, TRAIN, seed=0)
    return learned_policy(learner)


def _first_action(policy) -> int:
    obs, _ = ForkEnv().reset(seed=0)
    action, _ = policy.predict(obs, episode_start=np.array([True]))
    return int(action)


@pytest.mark.parametrize(
    "config",
    [CQLConfig(**SMALL), CODACConfig(**SMALL, **QUANTILES, objective="expectation")],
    ids=["cql", "codac-expectation"],
)
def test_risk_neutral_learner_takes_the_short_risky_path(fork_data, config):
    policy = _trained_policy(config, fork_data)
    assert _first_action(policy) == 0
    result = evaluate(policy, ForkEnv, n_episodes=40, seed=1)
    assert np.all(result.episode_lengths == 2) and result.violations_mean == 1.0


def test_static_cvar_learner_takes_the_long_safe_path(fork_data):
    # The quantile TD loss is a mean over the 16 fractions (Eq. 12), its gradient per fraction bounded: the penalty
    # weight that leaves this calibrated distribution (not pushed below the data's returns) is SMALL's 0.1 / 16.
    config = CODACConfig(**{**SMALL, "cql_weight": 0.1 / 16}, **QUANTILES, objective="static_cvar", cvar_alpha=0.1)
    policy = _trained_policy(config, fork_data)
    assert _first_action(policy) == 1
    # q0 is the alpha-quantile of the safe return (-4.095) and then tracks the remaining return exactly.
    assert policy.threshold[0] == pytest.approx(-4.095, abs=0.5)
    result = evaluate(policy, ForkEnv, n_episodes=40, seed=1)
    assert np.all(result.episode_lengths == 5) and result.violations_cvar == 0.0
    assert result.reward_cvar == -5.0
