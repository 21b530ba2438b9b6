"""RiskyAnt's closed-loop gait (``risky_envs.policies.ant_gait``): a function of the observation, its detour
geometry, its parameter file, and (slow) the behaviour targets of the two variants."""

from __future__ import annotations

import math

import gymnasium as gym
import numpy as np
import pytest

import risky_envs  # noqa: F401
from risky_envs.policies import make_policy
from risky_envs.policies.ant_gait import N_PARAMS, AntGaitPolicy, detour_target, load_params
from risky_envs.policies.ant_mpc import AntMPCPolicy

GOAL, CENTER = np.array([8.0, 8.0]), np.array([5.0, 5.0])


def _episode(variant: str, seed: int, max_steps: int = 400):
    env = gym.make("RiskyAnt-v0")
    policy = make_policy(env, variant, seed=seed, behaviour="gait")
    obs, _ = env.reset(seed=seed)
    positions, actions, info = [obs[:2]], [], {}
    for _ in range(max_steps):
        action, state = policy.predict(obs)
        assert state is None and env.action_space.contains(action)
        obs, _, terminated, truncated, info = env.step(action)
        positions.append(obs[:2])
        actions.append(action)
        if terminated or truncated:
            break
    env.close()
    return np.array(positions), np.array(actions), bool(info.get("success", False))


def test_families_pick_the_policy_class_and_mpc_stays_the_default():
    env = gym.make("RiskyAnt-v0")
    assert isinstance(make_policy(env, "risky", seed=0, behaviour="gait"), AntGaitPolicy)
    default = make_policy(env, "risky", seed=0)
    assert isinstance(default, AntMPCPolicy)
    default.close()
    with pytest.raises(ValueError, match="no policy family 'cpg'; known: \\['mpc', 'gait'\\]"):
        make_policy(env, "risky", behaviour="cpg")


def test_the_action_is_a_function_of_the_observation():
    env = gym.make("RiskyAnt-v0")
    obs, _ = env.reset(seed=0)
    for _ in range(7):
        obs, *_ = env.step(env.action_space.sample())
    first, second = AntGaitPolicy(env.unwrapped, risky=True), AntGaitPolicy(env.unwrapped, risky=True, seed=9)
    action = first.predict(obs)[0]
    for _ in range(3):
        first.predict(env.observation_space.sample())  # no memory of earlier calls
    assert np.array_equal(first.predict(obs)[0], action) and np.array_equal(second.predict(obs)[0], action)


def test_detour_target_is_the_goal_in_sight_else_a_tangent_point_on_the_left():
    assert np.array_equal(detour_target([8.0, 4.0], GOAL, CENTER, 2.8), GOAL)  # x = 8 misses the disc
    target = detour_target([2.0, 2.0], GOAL, CENTER, 2.8)
    offset, sight = target - CENTER, target - np.array([2.0, 2.0])
    assert np.linalg.norm(offset) == pytest.approx(2.8) and offset @ sight == pytest.approx(0.0, abs=1e-9)
    assert target[1] > target[0]  # left of the line from the centre to the goal
    right = detour_target([3.0, 1.0], GOAL, CENTER, 2.8)  # 1.41 m right of that line: pass on the right
    assert right[0] > right[1] and np.linalg.norm(right - CENTER) == pytest.approx(2.8)


def test_the_shipped_parameters_load_and_a_bad_file_is_refused_naming_it(tmp_path):
    assert load_params().shape == (N_PARAMS,)
    bad = tmp_path / "gait.npz"
    np.savez(bad, params=np.zeros(3))
    with pytest.raises(ValueError, match="gait.npz: params must be 50 finite numbers"):
        load_params(bad)


def test_the_risky_gait_walks_toward_the_goal():
    positions, _, _ = _episode("risky", seed=0, max_steps=40)
    assert np.linalg.norm(positions[-1] - GOAL) < math.dist((2.0, 2.0), GOAL) - 1.5


@pytest.mark.slow
@pytest.mark.parametrize("variant", ["risky", "risk_averse"])
def test_each_gait_reaches_the_goal_on_its_route(variant):
    episodes = [_episode(variant, seed) for seed in range(20)]
    assert np.mean([reached for *_, reached in episodes]) >= 0.9
    crossed = [np.any(np.linalg.norm(p - CENTER, axis=1) <= 2.0) for p, *_ in episodes]
    assert np.mean(crossed) >= 0.9 if variant == "risky" else np.mean(crossed) <= 0.1
