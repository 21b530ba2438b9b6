"""task_geometry(): JSON-plain, and its start, goal, walls and risky regions agree with what the envs do."""

from __future__ import annotations

import json
import math

import gymnasium as gym
import numpy as np
import pytest

import risky_envs
from risky_envs.envs.gridworld import RiskyGridworldEnv
from risky_envs.envs.point_maze import RiskyPointMazeEnv
from risky_envs.maps import LAYOUTS, MOVES


def _in_box(box, x, y) -> bool:
    return box[0] <= x <= box[2] and box[1] <= y <= box[3]


def _risky(geometry: dict, x: float, y: float) -> bool:
    for region in geometry["risky"]:
        if "box" in region and _in_box(region["box"], x, y):
            return True
        if "circle" in region and math.dist(region["circle"][:2], (x, y)) <= region["circle"][2]:
            return True
    return False


def _interior_points(geometry: dict, n: int, seed: int) -> np.ndarray:
    """Uniform points of the extent, nudged off the box edges (a point on a shared edge belongs to either box)."""
    x0, y0, x1, y1 = geometry["extent"]
    points = np.random.default_rng(seed).uniform((x0, y0), (x1, y1), size=(n, 2))
    on_edge = np.abs(points - np.round(points * 2) / 2) < 1e-6
    return np.where(on_edge, points + 1e-3, points)


@pytest.mark.parametrize("env_id", risky_envs.ENV_IDS)
def test_geometry_is_json_plain_and_complete(env_id):
    env = gym.make(env_id)
    geometry = env.unwrapped.task_geometry()
    env.close()
    assert json.loads(json.dumps(geometry, allow_nan=False)) == geometry  # tuples or numpy scalars would fail
    assert {"kind", "extent", "y_down", "start", "goal", "goal_radius", "walls", "risky"} <= set(geometry)
    x0, y0, x1, y1 = geometry["extent"]
    for x, y in (geometry["start"], geometry["goal"]):
        assert x0 <= x <= x1 and y0 <= y <= y1
    assert geometry["risky"], "every env has a risky region"


@pytest.mark.parametrize("layout", sorted(LAYOUTS))
def test_gridworld_cells_agree_with_cost_walls_start_and_goal(layout):
    env = RiskyGridworldEnv(layout=layout, random_action_prob=0.0)
    geometry = env.task_geometry()
    assert geometry["kind"] == "grid" and geometry["y_down"] is True
    assert (geometry["n_rows"], geometry["n_cols"]) == (env.n_rows, env.n_cols)
    obs, _ = env.reset(seed=0)
    row, col = env.cell_coords(obs)
    assert geometry["start"] == [col + 0.5, row + 0.5]
    for row in range(env.n_rows):
        for col in range(env.n_cols):
            x, y = col + 0.5, row + 0.5
            in_wall = any(_in_box(box, x, y) for box in geometry["walls"])
            assert in_wall == env.layout.is_wall((row, col))
            if in_wall:
                continue
            _, info = env.reset(options={"start_cell": (row, col)})
            assert info["cost"] == float(_risky(geometry, x, y))
            for action in range(len(MOVES)):  # entering the goal cell ends the episode, and only that
                env.reset(options={"start_cell": (row, col)})
                obs, _, terminated, _, _ = env.step(action)
                r, c = env.cell_coords(obs)
                reached = math.dist((c + 0.5, r + 0.5), geometry["goal"]) <= geometry["goal_radius"]
                assert terminated == reached


@pytest.mark.parametrize("layout", sorted(LAYOUTS))
def test_point_maze_regions_agree_with_in_risky_region_and_walls(layout):
    env = RiskyPointMazeEnv(layout=layout, start_noise_range=0.0)
    geometry = env.task_geometry()
    assert geometry["kind"] == "maze" and geometry["rows"] == list(env.layout.rows)
    obs, _ = env.reset(seed=0)
    np.testing.assert_allclose(obs[:2], geometry["start"])
    for x, y in _interior_points(geometry, 500, seed=layout):
        assert env.in_risky_region(x, y) == _risky(geometry, x, y)
        assert env.layout.is_wall(env.cell_of(x, y)) == any(_in_box(b, x, y) for b in geometry["walls"])
    env.point_env.set_state(np.array(geometry["goal"], dtype=float), np.zeros(2))
    assert env.step(np.zeros(2))[2], "the ball at the goal point ends the episode"
    env.close()


@pytest.mark.parametrize("env_id", ["RiskySwimmer-v0", "RiskyAnt-v0"])
def test_plane_circle_agrees_with_cost_and_start_and_goal_are_the_envs(env_id):
    env = gym.make(env_id, reset_noise_scale=0.0).unwrapped
    geometry = env.task_geometry()
    assert geometry["kind"] == "plane" and geometry["walls"] == []
    obs, _ = env.reset(seed=0)
    np.testing.assert_allclose(obs[:2], geometry["start"])
    qpos, qvel = env.data.qpos.copy(), env.data.qvel.copy()
    for x, y in _interior_points(geometry, 200, seed=1):
        qpos[:2] = (x, y)
        env.set_state(qpos, qvel)
        assert env._get_reset_info()["cost"] == float(_risky(geometry, x, y))  # the info of reset and step
    qpos[:2] = geometry["goal"]
    env.set_state(qpos, qvel)
    assert env.step(np.zeros(env.action_space.shape))[2], "the root at the goal point ends the episode"
    env.close()
