"""GridPathPolicy: the risky policy takes the short path through the risky cells, the risk-averse one never enters."""

from __future__ import annotations

import gymnasium as gym
import numpy as np
import pytest

import risky_envs  # noqa: F401  (registers the envs)
from risky_envs.envs.gridworld import OBSERVATION_MODES, RiskyGridworldEnv
from risky_envs.maps import MAP_SETS
from risky_envs.policies import make_policy
from risky_envs.policies.grid_planner import GridPathPolicy

CASES = [(maps, k) for maps in sorted(MAP_SETS) for k in sorted(MAP_SETS[maps])]  # (map set, layout)


def _episode(env, policy, seed, start_cell=None) -> tuple[float, int, float, bool]:
    """(reward, steps, violations, terminated) of one episode."""
    policy.reset()
    obs, _ = env.reset(seed=seed, options={"start_cell": start_cell} if start_cell else None)
    reward_sum, steps, violations = 0.0, 0, 0.0
    while True:
        action, state = policy.predict(obs)
        assert state is None
        obs, reward, terminated, truncated, info = env.step(action)
        reward_sum, steps, violations = reward_sum + reward, steps + 1, violations + info["cost"]
        if terminated or truncated:
            return reward_sum, steps, violations, terminated


@pytest.mark.parametrize("mode", OBSERVATION_MODES)
@pytest.mark.parametrize(("maps", "layout_id"), CASES)
def test_noise_free_episodes_follow_the_two_shortest_paths(maps, layout_id, mode):
    layout = MAP_SETS[maps][layout_id]
    env = gym.make(f"RiskyGridworld-{maps}", layout=layout_id, observation_mode=mode, random_action_prob=0.0)
    risky_path, safe_path = layout.shortest_path(avoid_risky=False), layout.shortest_path(avoid_risky=True)
    risky = _episode(env, make_policy(env, "risky", seed=0), seed=0)
    averse = _episode(env, make_policy(env, "risk_averse", seed=0), seed=0)
    assert risky == (1.0, len(risky_path) - 1, float(sum(map(layout.is_risky, risky_path))), True)
    assert averse == (1.0, len(safe_path) - 1, 0.0, True)
    assert risky[1] < averse[1] and risky[2] > 0


@pytest.mark.parametrize(("maps", "layout_id"), CASES)
def test_with_noise_risky_policy_still_reaches_the_goal_sooner_and_averse_never_violates(maps, layout_id):
    env = gym.make(f"RiskyGridworld-{maps}", layout=layout_id)
    risky = np.array([_episode(env, make_policy(env, "risky"), seed) for seed in range(100)])
    averse = np.array([_episode(env, make_policy(env, "risk_averse"), seed) for seed in range(100)])
    assert risky[:, 3].all() and averse[:, 3].all()  # every episode terminated at the goal
    assert (risky[:, 2] > 0).all() and (averse[:, 2] == 0).all()
    safe_steps = len(MAP_SETS[maps][layout_id].shortest_path(avoid_risky=True)) - 1
    assert (averse[:, 1] == safe_steps).all() and risky[:, 1].mean() < safe_steps
    assert risky[:, 1].max() > risky[:, 1].min()  # the noise did push the risky policy off its path


@pytest.mark.parametrize(("maps", "layout_id"), CASES)
def test_policies_reach_the_goal_from_every_cell_in_shortest_steps(maps, layout_id):
    """From any free cell: risky takes the BFS distance; averse from a safe cell takes the risk-free distance."""
    layout = MAP_SETS[maps][layout_id]
    env = RiskyGridworldEnv(layout=layout_id, random_action_prob=0.0, maps=maps)
    dist, safe_dist = layout.distances_to_goal(avoid_risky=False), layout.distances_to_goal(avoid_risky=True)
    risky, averse = GridPathPolicy(env, risky=True), GridPathPolicy(env, risky=False)
    for cell in np.ndindex(layout.shape):
        if layout.is_wall(cell) or cell == layout.goal:
            continue
        risky_cells_ahead = sum(map(layout.is_risky, layout.shortest_path(avoid_risky=False, start=cell)[1:]))
        assert _episode(env, risky, 0, cell) == (1.0, dist[cell], float(risky_cells_ahead), True)
        reward, steps, violations, terminated = _episode(env, averse, 0, cell)
        assert reward == 1.0 and terminated
        if safe_dist[cell] >= 0:
            assert steps == safe_dist[cell] and violations == 0.0
        else:  # deep inside the region: the plain shortest way until a cell with a risk-free way on, then that
            way_out = layout.shortest_path(avoid_risky=False, start=cell)
            k = next(k for k, c in enumerate(way_out) if safe_dist[c] >= 0)
            assert steps == k + safe_dist[way_out[k]]


@pytest.mark.parametrize("mode", OBSERVATION_MODES)
def test_batch_predict_matches_single_predictions(mode):
    env = RiskyGridworldEnv(layout=2, observation_mode=mode)
    env.reset(seed=0)
    free = [cell for cell in np.ndindex(env.layout.shape) if not env.layout.is_wall(cell)]
    observations = [env.reset(options={"start_cell": cell})[0] for cell in free]
    for risky in (True, False):
        policy = GridPathPolicy(env, risky=risky)
        batch, state = policy.predict(np.stack(observations))
        assert state is None and batch.shape == (len(free),) and batch.dtype == np.int64
        singles = [policy.predict(obs)[0] for obs in observations]
        assert all(np.ndim(a) == 0 and env.action_space.contains(a) for a in singles)
        np.testing.assert_array_equal(batch, singles)
    risky_actions = GridPathPolicy(env, risky=True).predict(np.stack(observations))[0]
    averse_actions = GridPathPolicy(env, risky=False).predict(np.stack(observations))[0]
    assert (risky_actions != averse_actions).any()


def test_bad_observation_shape_and_wrong_env_raise_value_error():
    policy = GridPathPolicy(RiskyGridworldEnv(observation_mode="coords"), risky=True)
    with pytest.raises(ValueError, match="observation"):
        policy.predict(np.zeros((2, 3, 2), np.float32))
    with pytest.raises(ValueError, match="env"):
        GridPathPolicy(gym.make("CliffWalking-v1"), risky=True)
