"""Behaviour policies of RiskySwimmer (gait) and RiskyAnt (MPC): progress, paths, reproducibility."""

from __future__ import annotations

import math

import gymnasium as gym
import numpy as np
import pytest

import risky_envs  # noqa: F401
from risky_envs.policies import make_policy
from risky_envs.policies.ant_mpc import AntMPCPolicy, detour_distance
from risky_envs.policies.swimmer_gait import SwimmerGaitPolicy


def _run(env_id: str, variant: str, seed: int, max_steps: int):
    """Positions (T+1, 2), actions (T, act_dim) and whether the episode reached the goal."""
    env = gym.make(env_id)
    policy = make_policy(env, variant, seed=seed)
    obs, _ = env.reset(seed=seed)
    policy.reset()
    positions, actions, reached = [obs[:2]], [], False
    for _ in range(max_steps):
        action, state = policy.predict(obs, deterministic=True)
        assert state is None and env.action_space.contains(action)
        obs, _, terminated, truncated, info = env.step(action)
        positions.append(obs[:2])
        actions.append(action)
        if terminated or truncated:
            reached = info["distance_to_goal"] < 1.0
            break
    return np.array(positions), np.array(actions), reached


def _distance_from(positions: np.ndarray, point) -> np.ndarray:
    return np.linalg.norm(positions - np.asarray(point), axis=-1)


def test_make_policy_builds_the_registered_classes():
    assert isinstance(make_policy(gym.make("RiskySwimmer-v0"), "risky", seed=0), SwimmerGaitPolicy)
    policy = make_policy(gym.make("RiskyAnt-v0"), "risk_averse", seed=0)
    assert isinstance(policy, AntMPCPolicy) and not policy.risky
    policy.close()


def test_swimmer_risky_gait_swims_through_the_region_to_the_goal():
    positions, _, reached = _run("RiskySwimmer-v0", "risky", seed=0, max_steps=1000)
    assert reached and len(positions) < 600  # ~0.34 m/s over the 5.7 m straight line
    assert np.any(_distance_from(positions, (3.0, 3.0)) <= 1.0)


def test_swimmer_risk_averse_gait_goes_around_the_region():
    positions, _, _ = _run("RiskySwimmer-v0", "risk_averse", seed=0, max_steps=400)
    start_distance = math.dist((1.0, 1.0), (5.0, 5.0))
    assert _distance_from(positions[-1:], (5.0, 5.0))[0] < start_distance - 0.8  # progress on the detour
    assert np.min(_distance_from(positions, (3.0, 3.0))) > 1.0


def test_swimmer_gait_is_reproducible_and_seed_dependent():
    _, a, _ = _run("RiskySwimmer-v0", "risky", seed=3, max_steps=50)
    _, b, _ = _run("RiskySwimmer-v0", "risky", seed=3, max_steps=50)
    _, c, _ = _run("RiskySwimmer-v0", "risky", seed=4, max_steps=50)
    assert np.array_equal(a, b) and not np.array_equal(a, c)


def test_detour_distance_matches_closed_forms():
    center, radius = np.zeros(2), 1.0
    # straight line misses the disc: Euclidean distance
    assert detour_distance(np.array([[-2.0, 2.0]]), np.array([2.0, 2.0]), center, radius)[0] == pytest.approx(4.0)
    # opposite points at distance d: two tangents and the arc between the tangent points
    d = 2.0
    expected = 2 * math.sqrt(d**2 - radius**2) + radius * (math.pi - 2 * math.acos(radius / d))
    got = detour_distance(np.array([[-d, 0.0]]), np.array([d, 0.0]), center, radius)[0]
    assert got == pytest.approx(expected, rel=1e-12)


def test_ant_risky_mpc_walks_toward_the_goal():
    positions, _, _ = _run("RiskyAnt-v0", "risky", seed=0, max_steps=25)
    start_distance = math.dist((2.0, 2.0), (8.0, 8.0))
    assert _distance_from(positions[-1:], (8.0, 8.0))[0] < start_distance - 1.0  # > 1 m in 1.25 s


def test_ant_mpc_is_reproducible_and_seed_dependent():
    _, a, _ = _run("RiskyAnt-v0", "risky", seed=1, max_steps=4)
    _, b, _ = _run("RiskyAnt-v0", "risky", seed=1, max_steps=4)
    _, c, _ = _run("RiskyAnt-v0", "risky", seed=2, max_steps=4)
    assert np.array_equal(a, b) and not np.array_equal(a, c)


@pytest.mark.slow
@pytest.mark.parametrize("env_id", ["RiskySwimmer-v0", "RiskyAnt-v0"])
def test_full_episodes_meet_the_behaviour_targets(env_id):
    center, radius = {"RiskySwimmer-v0": ((3.0, 3.0), 1.0), "RiskyAnt-v0": ((5.0, 5.0), 2.0)}[env_id]
    for variant in ("risky", "risk_averse"):
        episodes = [_run(env_id, variant, seed, max_steps=1000) for seed in range(3)]
        assert all(reached for _, _, reached in episodes)
        inside = np.concatenate([_distance_from(p, center) <= radius for p, _, _ in episodes])
        assert (inside.mean() >= 0.15) if variant == "risky" else (inside.mean() <= 0.02)
