"""Invariants every registered risky env must satisfy (the env data contract of ARCHITECTURE.md)."""

from __future__ import annotations

import pickle
import warnings

import gymnasium as gym
import numpy as np
import pytest
from gymnasium.utils.env_checker import check_env

import risky_envs

ENV_IDS = risky_envs.ENV_IDS


def _rollout(env: gym.Env, seed: int, n_steps: int):
    """Seeded rollout with seeded random actions; returns everything that should be bit-identical."""
    env.action_space.seed(seed)
    obs, info = env.reset(seed=seed)
    trace = [np.asarray(obs).tobytes(), info["cost"], info["in_risky_region"]]
    for _ in range(n_steps):
        obs, reward, terminated, truncated, info = env.step(env.action_space.sample())
        trace += [np.asarray(obs).tobytes(), reward, terminated, truncated, info["cost"]]
        if terminated or truncated:
            obs, info = env.reset()
            trace.append(np.asarray(obs).tobytes())
    return trace


@pytest.mark.parametrize("env_id", ENV_IDS)
def test_check_env_passes_without_warnings(env_id):
    env = gym.make(env_id).unwrapped
    with warnings.catch_warnings():
        warnings.simplefilter("error")
        # Positions and velocities of the MuJoCo bodies are unbounded, as in Gymnasium's own Ant-v5/Swimmer-v5.
        warnings.filterwarnings("ignore", message=r".*Box observation space (minimum|maximum) value is -?infinity")
        check_env(env, skip_render_check=True)
    env.close()


@pytest.mark.parametrize("env_id", ENV_IDS)
def test_stable_baselines3_check_env_passes_without_warnings(env_id):
    """SB3 users run its checker before training; it also decides whether an env is goal-conditioned."""
    from stable_baselines3.common.env_checker import check_env as sb3_check_env  # the `test` extra has SB3

    env = gym.make(env_id)
    assert not hasattr(env.unwrapped, "compute_reward")  # none is goal-conditioned: flat observations
    with warnings.catch_warnings():
        warnings.simplefilter("error")
        sb3_check_env(env, warn=True, skip_render_check=True)
    env.close()


@pytest.mark.parametrize("env_id", ENV_IDS)
def test_seeded_rollouts_are_bitwise_identical(env_id):
    a, b = gym.make(env_id), gym.make(env_id)
    assert _rollout(a, 7, 200) == _rollout(b, 7, 200)


@pytest.mark.parametrize("env_id", ENV_IDS)
def test_info_contract_and_reward_terms_sum_exactly(env_id):
    env = gym.make(env_id)
    env.action_space.seed(1)
    _, info = env.reset(seed=1)
    assert isinstance(info["cost"], float) and isinstance(info["in_risky_region"], bool)
    assert info["cost"] == float(info["in_risky_region"])
    for _ in range(300):
        _, reward, terminated, truncated, info = env.step(env.action_space.sample())
        terms = [v for k, v in info.items() if k.startswith("reward_")]
        assert terms, "no info['reward_*'] terms"
        assert sum(terms) == reward
        assert info["cost"] == float(info["in_risky_region"])
        if terminated or truncated:
            _, info = env.reset()


@pytest.mark.parametrize("env_id", ENV_IDS)
def test_pickled_env_continues_identically(env_id):
    env = gym.make(env_id)
    env.reset(seed=3)
    clone = pickle.loads(pickle.dumps(env))
    assert _rollout(env, 11, 50) == _rollout(clone, 11, 50)


@pytest.mark.parametrize("env_id", ENV_IDS)
def test_runs_under_make_vec(env_id):
    envs = gym.make_vec(env_id, num_envs=2, vectorization_mode="sync")
    obs, infos = envs.reset(seed=0)
    assert obs.shape[0] == 2 and "cost" in infos
    for _ in range(20):
        obs, rewards, terminated, truncated, infos = envs.step(envs.action_space.sample())
        assert np.all(np.isin(infos["cost"], (0.0, 1.0)))
    envs.close()


@pytest.mark.parametrize("env_id", ENV_IDS)
def test_prefixed_id_imports_the_package(env_id):
    env = gym.make(f"risky_envs:{env_id}")
    assert env.spec.id == env_id
