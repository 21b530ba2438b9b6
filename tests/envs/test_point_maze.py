"""RiskyPointMaze: noise only inside the risky cells, walls hold, rewards, termination, arguments, rendering."""

from __future__ import annotations

import math
import os

import gymnasium as gym
import numpy as np
import pytest
from gymnasium_robotics.envs.maze.point_maze import PointMazeEnv

import risky_envs  # noqa: F401  (registers the envs)
from risky_envs.envs.point_maze import GOAL_RADIUS, RiskyPointMazeEnv, to_maze_map
from risky_envs.maps import FREE, LAYOUTS, START

NOISE_STD = 0.05


def _centre(env: RiskyPointMazeEnv, cell) -> np.ndarray:
    return env.maze.cell_rowcol_to_xy(np.array(cell))


def _paired_step(noisy: RiskyPointMazeEnv, reference: RiskyPointMazeEnv, qpos, qvel, action) -> np.ndarray:
    """Step both envs from the same state with the same action; return the difference of the observations."""
    for env in (noisy, reference):
        env.point_env.set_state(np.asarray(qpos, dtype=np.float64), np.asarray(qvel, dtype=np.float64))
    obs_noisy = noisy.step(action)[0]
    obs_reference = reference.step(action)[0]
    return obs_noisy - obs_reference


@pytest.mark.parametrize("layout", sorted(LAYOUTS))
def test_noise_is_gaussian_inside_and_absent_outside(layout):
    noisy, reference = RiskyPointMazeEnv(layout, noise_std=NOISE_STD), RiskyPointMazeEnv(layout, noise_std=0.0)
    noisy.reset(seed=0)
    reference.reset(seed=0)
    rng = np.random.default_rng(layout)
    inside, outside = noisy.layout.risky_cells, noisy.layout.cells(FREE, START)

    def sample(cells, n):
        for k in range(n):
            # well inside the cell: the kicks are never truncated at a wall
            qpos = _centre(noisy, cells[k % len(cells)]) + rng.uniform(-0.15, 0.15, 2)
            yield qpos, rng.uniform(-1, 1, 2), rng.uniform(-1, 1, 2).astype(np.float32)

    deviations = np.array([_paired_step(noisy, reference, *s) for s in sample(inside, 300)])  # (300, 4)
    assert np.all(deviations != 0.0)
    # the deviation IS the kick, N(0, 0.05^2) on each of x, y, vx, vy: 1200 draws, std error of the std ~2%
    assert abs(deviations.std() / NOISE_STD - 1.0) < 0.1
    assert np.all(np.abs(deviations.mean(axis=0)) < 4 * NOISE_STD / math.sqrt(len(deviations)))
    for s in sample(outside, 200):
        assert np.array_equal(_paired_step(noisy, reference, *s), np.zeros(4))


def test_noise_follows_the_state_at_the_start_of_the_step():
    noisy, reference = RiskyPointMazeEnv(1, noise_std=NOISE_STD), RiskyPointMazeEnv(1, noise_std=0.0)
    noisy.reset(seed=0)
    reference.reset(seed=0)
    x_edge = _centre(noisy, (5, 6))[0] - 0.5  # between free (5, 5) and risky (5, 6)
    y = _centre(noisy, (5, 6))[1]
    zero = np.zeros(2, dtype=np.float32)
    # starts outside, ends inside: noise-free, yet the returned state is inside (cost 1)
    assert np.array_equal(_paired_step(noisy, reference, [x_edge - 0.02, y], [4.0, 0.0], zero), np.zeros(4))
    noisy.point_env.set_state(np.array([x_edge - 0.02, y]), np.array([4.0, 0.0]))
    info = noisy.step(zero)[4]
    assert info["in_risky_region"] is True and info["cost"] == 1.0
    # starts inside, ends outside: noisy
    assert np.all(_paired_step(noisy, reference, [x_edge + 0.02, y], [-4.0, 0.0], zero) != 0.0)


@pytest.mark.parametrize("layout", sorted(LAYOUTS))
def test_kicks_never_carry_the_ball_into_a_wall(layout):
    # Full-force pushes in random directions from the risky cells, at the largest noise: without the
    # truncation of kicks at walls, the ball escapes the maze within a few such episodes.
    env = RiskyPointMazeEnv(layout, noise_std=0.1)
    rng = np.random.default_rng(layout)
    for episode, cell in enumerate(env.layout.risky_cells):
        obs, _ = env.reset(seed=episode, options={"start_cell": cell})
        for t in range(300):
            if t % 40 == 0:
                action = np.sign(rng.uniform(-1, 1, 2)).astype(np.float32)
            obs, _, terminated, _, _ = env.step(action)
            assert not env.layout.is_wall(env.cell_of(obs[0], obs[1]))
            assert env.observation_space.contains(obs)
            if terminated:
                break


def test_noise_free_dynamics_are_upstream_point_maze():
    # The risky tiles are visual only: with noise 0 the physics is gymnasium-robotics' bit for bit.
    ours = RiskyPointMazeEnv(2, noise_std=0.0)
    upstream = PointMazeEnv(maze_map=to_maze_map(LAYOUTS[2]), continuing_task=False)
    os.remove(upstream.tmp_xml_file_path)  # upstream leaves its generated MJCF in the temp directory
    ours.reset(seed=0)
    upstream.reset(seed=0)
    assert ours.model.ngeom == upstream.model.ngeom + len(LAYOUTS[2].risky_cells)
    start = _centre(ours, LAYOUTS[2].start)
    for env in (ours, upstream):
        env.point_env.set_state(start, np.zeros(2))
    rng = np.random.default_rng(0)
    for _ in range(300):
        action = rng.uniform(-1, 1, 2).astype(np.float32)
        obs = ours.step(action)[0]
        assert np.array_equal(obs, upstream.step(action)[0]["observation"])


def test_reset_start_noise_and_fixed_goal():
    env = RiskyPointMazeEnv(1, start_noise_range=0.25)
    start = _centre(env, env.layout.start)
    first = [env.reset(seed=s)[0] for s in range(20)]
    assert all(np.array_equal(a, env.reset(seed=s)[0]) for s, a in enumerate(first))
    offsets = np.array([obs[:2] - start for obs in first])
    assert np.all(np.abs(offsets) <= 0.25) and offsets.std() > 0.05
    assert all(np.array_equal(obs[2:], np.zeros(2)) for obs in first)
    assert np.array_equal(env.goal, _centre(env, env.layout.goal))
    obs, _ = RiskyPointMazeEnv(1, start_noise_range=0.0).reset(seed=3)
    assert np.array_equal(obs[:2], start)


def test_info_keys_identical_at_reset_and_step():
    env = gym.make("RiskyPointMaze-v0", layout=3)
    obs, info = env.reset(seed=0)
    assert info == {"success": False, "cost": 0.0, "in_risky_region": False, "reward_goal": 0.0}
    assert obs.dtype == np.float64 and env.observation_space.contains(obs)
    _, reward, _, _, step_info = env.step(env.action_space.sample())
    assert list(step_info) == list(info)
    assert type(reward) is float and type(step_info["success"]) is bool


@pytest.mark.parametrize("reward_type, key", [("sparse", "reward_goal"), ("dense", "reward_distance")])
def test_reward_terms_and_termination_at_the_goal(reward_type, key):
    env = RiskyPointMazeEnv(1, reward_type=reward_type)
    env.reset(seed=0)
    goal = env.goal
    zero = np.zeros(2, dtype=np.float32)
    for offset, reached in ((GOAL_RADIUS + 0.05, False), (GOAL_RADIUS - 0.05, True)):
        env.point_env.set_state(goal - np.array([0.0, offset]), np.zeros(2))  # below the goal, at rest
        obs, reward, terminated, truncated, info = env.step(zero)
        distance = math.hypot(*(obs[:2] - goal))
        expected = (1.0 if reached else 0.0) if reward_type == "sparse" else math.exp(-distance)
        assert reward == info[key] == pytest.approx(expected, abs=1e-12)
        assert sum(v for k, v in info.items() if k.startswith("reward_")) == reward
        assert terminated is reached and info["success"] is reached and truncated is False


def test_episode_truncates_at_600_steps():
    env = gym.make("RiskyPointMaze-v0")
    env.reset(seed=0)
    zero = np.zeros(2, dtype=np.float32)
    steps = 1
    while not env.step(zero)[3]:
        steps += 1
    assert steps == 600


def test_v2_holds_each_action_for_ten_physics_steps_of_v1():
    """A v2 step is ten v1 steps with the same action, bitwise, noise included (the ball crosses the risky area)."""
    v1 = gym.make("RiskyPointMaze-v1", layout=1).unwrapped
    v2 = gym.make("RiskyPointMaze-v2", layout=1)
    assert v2.spec.max_episode_steps == 60 and v2.unwrapped.frame_skip == 10 and v2.metadata["render_fps"] == 10
    obs1, obs2 = v1.reset(seed=7)[0], v2.reset(seed=7)[0]
    push = np.array([0.6, 0.05], dtype=np.float32)  # right along the start row, through the risky area
    costs = []
    for _ in range(12):
        for _ in range(10):
            obs1, reward1, terminated1, _, info1 = v1.step(push)
        obs2, reward2, terminated2, _, info2 = v2.step(push)
        assert np.array_equal(obs1, obs2) and info1 == info2 and reward1 == reward2 == 0.0
        costs.append(info2["cost"])
    assert 0.0 < sum(costs) < len(costs)  # the noisy cells were entered and left


def test_v2_ends_its_step_at_the_first_physics_step_that_reaches_the_goal():
    v1 = RiskyPointMazeEnv(1, maps="v1", start_noise_range=0.0)
    v2 = RiskyPointMazeEnv(1, maps="v1", start_noise_range=0.0, frame_skip=10)
    start = (4, 8)  # next to the goal (4, 9)
    v1.reset(seed=0, options={"start_cell": start})
    v2.reset(seed=0, options={"start_cell": start})
    push = np.array([1.0, 0.0], dtype=np.float32)
    physics_steps = 1
    while not v1.step(push)[2]:
        physics_steps += 1
    decisions = 1
    while not (step := v2.step(push))[2]:
        decisions += 1
    assert physics_steps % 10 != 0 and decisions == math.ceil(physics_steps / 10)
    obs, reward, _, _, info = step
    assert reward == 1.0 and info["success"] and np.array_equal(obs, v1.point_env.state_vector())


@pytest.mark.parametrize(
    "kwargs, name",
    [
        ({"layout": 0}, "layout"),
        ({"layout": 4}, "layout"),
        ({"layout": True}, "layout"),
        ({"layout": "1"}, "layout"),
        ({"noise_std": -0.01}, "noise_std"),
        ({"noise_std": 0.2}, "noise_std"),
        ({"noise_std": "big"}, "noise_std"),
        ({"noise_std": float("nan")}, "noise_std"),
        ({"reward_type": "shaped"}, "reward_type"),
        ({"start_noise_range": 0.5}, "start_noise_range"),
        ({"start_noise_range": -1}, "start_noise_range"),
        ({"render_mode": "rgb"}, "render_mode"),
        ({"frame_skip": 0}, "frame_skip"),
        ({"frame_skip": 51}, "frame_skip"),
        ({"frame_skip": 2.5}, "frame_skip"),
    ],
)
def test_invalid_arguments_name_the_argument(kwargs, name):
    with pytest.raises(ValueError, match=name):
        RiskyPointMazeEnv(**kwargs)


def test_start_cell_option():
    env = RiskyPointMazeEnv(1, start_noise_range=0.0)
    assert np.array_equal(env.reset(seed=0, options={"start_cell": (1, 4)})[0][:2], _centre(env, (1, 4)))
    assert np.array_equal(env.reset(seed=0, options={"start_cell": None})[0][:2], _centre(env, env.layout.start))


@pytest.mark.parametrize("cell", [(0, 0), (4, 2), (9, 1), "a", (1,)])
def test_invalid_start_cell_is_refused(cell):
    env = RiskyPointMazeEnv(1)
    with pytest.raises(ValueError, match="start_cell"):
        env.reset(seed=0, options={"start_cell": cell})


def _egl_available() -> str | None:
    try:
        from mujoco.egl import GLContext

        GLContext(8, 8).free()
    except Exception as error:  # noqa: BLE001 (any failure to make a context means: no EGL here)
        return f"EGL rendering unavailable: {error!r}"
    return None


def _red_pixels(frame: np.ndarray) -> int:
    r, g, b = (frame[..., i].astype(int) for i in range(3))
    return int(np.sum((r > 150) & (g < 80) & (b < 80)))


def test_rgb_array_draws_the_risky_regions_red(monkeypatch):
    monkeypatch.setenv("MUJOCO_GL", "egl")
    reason = _egl_available()
    if reason:
        pytest.skip(reason)
    env = RiskyPointMazeEnv(3, render_mode="rgb_array")
    env.reset(seed=0)
    frame = env.render()
    tiles = [i for i in range(env.model.ngeom) if (env.model.geom(i).name or "").startswith("risky_")]
    assert len(tiles) == len(env.layout.risky_cells)
    env.model.geom_rgba[tiles, 3] = 0.0  # hide the tiles: the red must go with them
    hidden = env.render()
    env.close()
    assert frame.shape == (480, 480, 3) and frame.dtype == np.uint8
    assert _red_pixels(frame) > 0.05 * 480 * 480  # 7 of the 72 cells are risky
    assert _red_pixels(hidden) < 0.01 * _red_pixels(frame)
