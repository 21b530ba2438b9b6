"""MazeWaypointPolicy: the risky variant crosses the risky cells, the averse one goes around, both reach the goal."""

from __future__ import annotations

import gymnasium as gym
import numpy as np
import pytest

import risky_envs  # noqa: F401  (registers the envs)
from risky_envs.maps import FREE, MAP_SETS, RISKY, START
from risky_envs.policies import make_policy
from risky_envs.policies.maze_waypoints import MazeWaypointPolicy


def _episode(env: gym.Env, policy, seed: int, start_cell=None) -> tuple[bool, int, float]:
    """(reached the goal, steps, steps in the risky region) of one episode."""
    obs, _ = env.reset(seed=seed, options={"start_cell": start_cell})
    policy.reset()
    steps, risky_steps = 0, 0.0
    while True:
        obs, _, terminated, truncated, info = env.step(policy.predict(obs)[0])
        steps, risky_steps = steps + 1, risky_steps + info["cost"]
        if terminated or truncated:
            return terminated, steps, risky_steps


@pytest.mark.parametrize(("maps", "layout"), [(m, k) for m in sorted(MAP_SETS) for k in sorted(MAP_SETS[m])])
def test_risky_policy_crosses_the_region_and_averse_one_avoids_it(maps, layout):
    env = gym.make(f"RiskyPointMaze-{maps}", layout=layout)
    risky, averse = make_policy(env, "risky", seed=0), make_policy(env, "risk_averse", seed=0)
    assert isinstance(risky, MazeWaypointPolicy) and risky.risky and not averse.risky
    for seed in (0, 1):
        reached, steps, risky_steps = _episode(env, risky, seed)
        assert reached and risky_steps / steps >= 0.15
        reached_averse, steps_averse, risky_steps_averse = _episode(env, averse, seed)
        assert reached_averse and risky_steps_averse == 0.0
        assert steps < steps_averse  # the risky path is the shorter one


@pytest.mark.parametrize("variant", ["risky", "risk_averse"])
@pytest.mark.parametrize(("maps", "layout"), [("v0", 3), ("v1", 1)])
def test_reaches_the_goal_from_every_cell(variant, maps, layout):
    # The plan is made from whatever cell the ball is in, so a kick into another cell cannot strand it.
    env = gym.make(f"RiskyPointMaze-{maps}", layout=layout)
    policy = make_policy(env, variant)
    for k, cell in enumerate(MAP_SETS[maps][layout].cells(FREE, RISKY, START)):
        reached, _, _ = _episode(env, policy, seed=k, start_cell=cell)
        assert reached, f"{variant} policy did not reach the goal from {cell}"


def test_averse_policy_leaves_a_risky_start_by_the_safe_side():
    env = gym.make("RiskyPointMaze-v0", layout=1, start_noise_range=0.0)
    policy = make_policy(env, "risk_averse")
    reached, steps, risky_steps = _episode(env, policy, seed=0, start_cell=(5, 6))
    # out of the risky cell to the free side, then around: not on through (5, 7) and (4, 7) to the goal
    assert reached and 0 < risky_steps < 40 and steps > 250


def test_predict_is_deterministic_clipped_and_batched():
    env = gym.make("RiskyPointMaze-v0", layout=2)
    policy = make_policy(env, "risky")
    obs, _ = env.reset(seed=0)
    action, state = policy.predict(obs, deterministic=True)
    assert state is None and action.dtype == np.float32 and env.action_space.contains(action)
    assert np.array_equal(action, policy.predict(obs)[0])
    fast = np.array([obs[0], obs[1], -5.0, 5.0])
    batch, _ = policy.predict(np.stack([obs, fast]))
    assert batch.shape == (2, 2) and np.array_equal(batch[0], action)
    assert np.all(np.abs(batch[1]) <= 1.0) and np.any(np.abs(batch[1]) == 1.0)


@pytest.mark.parametrize("layout", [1, 2, 3])
def test_seeded_noisy_episodes_meet_the_behaviour_targets(layout):
    """The dataset behaviour (default noise 0.05 and start noise 0.25, 600-step limit, env seed = episode): both
    variants reach the goal in >= 60% of 20 episodes; the risky one spends >= 15% of its steps in the risky region,
    the risk-averse one <= 2% (the targets the datasets were built to)."""
    env = gym.make("RiskyPointMaze-v0", layout=layout)
    for variant, in_region in (("risky", lambda f: f >= 0.15), ("risk_averse", lambda f: f <= 0.02)):
        policy = make_policy(env, variant, seed=0)
        episodes = [_episode(env, policy, seed) for seed in range(20)]
        success = np.mean([reached for reached, _, _ in episodes])
        fraction = sum(r for _, _, r in episodes) / sum(s for _, s, _ in episodes)
        assert success >= 0.6 and in_region(fraction), (layout, variant, success, fraction)
    env.close()
