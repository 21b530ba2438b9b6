"""RiskyGridworld-v0: dynamics, risky-cell noise, observation forms, argument checks and rendering."""

from __future__ import annotations

import math
import warnings

import gymnasium as gym
import numpy as np
import pytest
from gymnasium.utils.env_checker import check_env

import risky_envs  # noqa: F401  (registers the envs)
from risky_envs.envs.gridworld import CELL_PIXELS, COLOURS, RiskyGridworldEnv
from risky_envs.maps import LAYOUTS, MOVES

LAYOUT_IDS = sorted(LAYOUTS)


def _free_cells(layout_id: int) -> list[tuple[int, int]]:
    layout = LAYOUTS[layout_id]
    return [cell for cell in np.ndindex(layout.shape) if not layout.is_wall(cell)]


def _pixel(frame: np.ndarray, cell: tuple[int, int], offset: int | None = None) -> tuple[int, ...]:
    """The pixel at ``offset`` (default: the centre) inside ``cell`` of an rgb_array frame."""
    offset = CELL_PIXELS // 2 if offset is None else offset
    return tuple(int(v) for v in frame[cell[0] * CELL_PIXELS + offset, cell[1] * CELL_PIXELS + offset])


@pytest.mark.parametrize("layout_id", LAYOUT_IDS)
def test_random_action_rate_is_p_inside_the_risky_region_and_zero_outside(layout_id):
    """Random walks from random cells: the replacement rate in risky cells is 0.1 within 4 binomial sigmas."""
    env = RiskyGridworldEnv(layout=layout_id)
    cells, rng = _free_cells(layout_id), np.random.default_rng(layout_id)
    obs, info = env.reset(seed=layout_id)
    inside, outside = [], []
    for step in range(30_000):
        if step % 10 == 0:  # restart often, from risky cells half the time, to visit the region a lot
            risky_now = step % 20 == 0
            pool = LAYOUTS[layout_id].risky_cells if risky_now else cells
            obs, info = env.reset(options={"start_cell": pool[rng.integers(len(pool))]})
        started_risky = info["in_risky_region"]
        obs, _, terminated, _, info = env.step(int(rng.integers(4)))
        (inside if started_risky else outside).append(info["random_action"])
        if terminated:
            obs, info = env.reset()
    n = len(inside)
    assert n > 3000 and len(outside) > 3000
    assert abs(np.mean(inside) - 0.1) <= 4 * math.sqrt(0.1 * 0.9 / n)
    assert not any(outside)


@pytest.mark.parametrize("prob", [0.0, 1.0])
def test_random_action_prob_extremes(prob):
    env = RiskyGridworldEnv(layout=3, random_action_prob=prob)
    env.reset(seed=0)
    flags = []
    for _ in range(200):
        env.reset(options={"start_cell": (4, 4)})  # risky, all four neighbours free
        flags.append(env.step(0)[4]["random_action"])
    assert all(f == bool(prob) for f in flags)


def test_random_replacement_is_uniform_over_the_four_moves_and_otherwise_the_chosen_move():
    env = RiskyGridworldEnv(layout=3)
    centre = (4, 4)
    targets = [env.cell_index((centre[0] + dr, centre[1] + dc)) for dr, dc in MOVES]
    env.reset(seed=5)
    random_moves, chosen_moves = [], []
    for _ in range(40_000):
        env.reset(options={"start_cell": centre})
        obs, *_, info = env.step(0)  # always "up"
        (random_moves if info["random_action"] else chosen_moves).append(targets.index(obs))
    assert set(chosen_moves) == {0}
    n = len(random_moves)
    freq = np.bincount(random_moves, minlength=4) / n
    assert n > 3000
    np.testing.assert_array_less(np.abs(freq - 0.25), 4 * math.sqrt(0.25 * 0.75 / n))


@pytest.mark.parametrize("layout_id", LAYOUT_IDS)
def test_moves_follow_the_map_and_walls_block(layout_id):
    """Without noise every (cell, action) lands on the neighbour, or stays put when the neighbour is a wall."""
    layout = LAYOUTS[layout_id]
    env = RiskyGridworldEnv(layout=layout_id, random_action_prob=0.0)
    env.reset(seed=0)
    blocked = 0
    for cell in _free_cells(layout_id):
        for action, (dr, dc) in enumerate(MOVES):
            env.reset(options={"start_cell": cell})
            obs, reward, terminated, truncated, info = env.step(action)
            target = (cell[0] + dr, cell[1] + dc)
            expected = cell if layout.is_wall(target) else target
            blocked += layout.is_wall(target)
            assert env.cell_coords(obs) == expected == env.agent_cell
            assert terminated == (expected == layout.goal) and reward == float(terminated) and not truncated
            assert info["in_risky_region"] == layout.is_risky(expected) and info["cost"] == float(
                layout.is_risky(expected)
            )
    assert blocked > 0


def test_reaching_the_goal_pays_one_and_terminates():
    env = RiskyGridworldEnv(layout=1)
    obs, info = env.reset(seed=0, options={"start_cell": (2, 7)})  # just above the goal (3, 7)
    assert info == {
        "cost": 0.0,
        "in_risky_region": False,
        "reward_goal": 0.0,
        "random_action": False,
        "success": False,
    }
    obs, reward, terminated, truncated, info = env.step(2)
    assert (reward, terminated, truncated, info["reward_goal"]) == (1.0, True, False, 1.0)
    assert info["success"] is True
    assert env.cell_coords(obs) == LAYOUTS[1].goal


def test_time_limit_truncates_at_50_steps_without_reward():
    env = gym.make("RiskyGridworld-v0")
    env.reset(seed=0)
    for t in range(1, 51):
        _, reward, terminated, truncated, _ = env.step(3)  # left from the start: into the wall
        assert reward == 0.0 and not terminated and truncated == (t == 50)


def test_info_keys_and_types_are_identical_at_reset_and_step():
    env = RiskyGridworldEnv(layout=2)
    _, reset_info = env.reset(seed=0)
    _, _, _, _, step_info = env.step(0)
    keys = {"cost", "in_risky_region", "reward_goal", "random_action", "success"}
    assert reset_info.keys() == step_info.keys() == keys
    assert step_info["success"] is False  # one step from the start is not the goal
    for key in reset_info:
        assert type(reset_info[key]) is type(step_info[key])


def test_observation_modes_agree_on_the_cell_and_lie_in_their_spaces():
    envs = {mode: RiskyGridworldEnv(layout=3, observation_mode=mode) for mode in ("discrete", "onehot", "coords")}
    actions = np.random.default_rng(0).integers(4, size=300)
    observations = {mode: [env.reset(seed=9)[0]] for mode, env in envs.items()}
    for action in actions:
        for mode, env in envs.items():
            observations[mode].append(env.step(int(action))[0])
    assert isinstance(observations["discrete"][0], int)
    for t, cell in enumerate(observations["discrete"]):
        onehot, coords = observations["onehot"][t], observations["coords"][t]
        for mode in envs:
            assert envs[mode].observation_space.contains(observations[mode][t])
        assert onehot.dtype == np.float32 and onehot.sum() == 1.0 and int(onehot.argmax()) == cell
        assert coords.dtype == np.float32 and tuple(coords.astype(int)) == envs["discrete"].cell_coords(cell)
    assert len(set(observations["discrete"])) > 5


def test_box_observations_are_fresh_arrays():
    env = RiskyGridworldEnv(observation_mode="onehot")
    first, _ = env.reset(seed=0)
    first[:] = 7.0
    second, _ = env.reset(seed=0)
    assert second.sum() == 1.0


@pytest.mark.parametrize(
    ("kwargs", "name"),
    [
        ({"layout": 0}, "layout"),
        ({"layout": 4}, "layout"),
        ({"layout": "1"}, "layout"),
        ({"layout": True}, "layout"),
        ({"random_action_prob": -0.1}, "random_action_prob"),
        ({"random_action_prob": 1.5}, "random_action_prob"),
        ({"random_action_prob": float("nan")}, "random_action_prob"),
        ({"random_action_prob": "high"}, "random_action_prob"),
        ({"observation_mode": "pixels"}, "observation_mode"),
        ({"render_mode": "human"}, "render_mode"),
    ],
)
def test_invalid_arguments_raise_value_error_naming_the_argument(kwargs, name):
    with pytest.raises(ValueError, match=name):
        RiskyGridworldEnv(**kwargs)


def test_invalid_action_and_start_cell_raise_value_error():
    env = RiskyGridworldEnv()
    env.reset(seed=0)
    for action in (4, -1):
        with pytest.raises(ValueError, match="action"):
            env.step(action)
    assert env.agent_cell == LAYOUTS[1].start
    env.step(0)
    for cell in [(0, 0), (99, 1), "12", (1,), 3.5]:
        with pytest.raises(ValueError, match="start_cell"):
            env.reset(options={"start_cell": cell})
    assert env.agent_cell == (4, 1)  # a refused reset leaves the episode as it was


@pytest.mark.parametrize("render_mode", ["rgb_array", "ansi"])
def test_check_env_with_rendering(render_mode):
    with warnings.catch_warnings():
        warnings.simplefilter("error")
        check_env(gym.make("RiskyGridworld-v1", render_mode=render_mode).unwrapped)


@pytest.mark.parametrize("layout_id", LAYOUT_IDS)
def test_rgb_frame_shows_risky_cells_red_and_the_agent_moving(layout_id):
    layout = LAYOUTS[layout_id]
    env = RiskyGridworldEnv(layout=layout_id, random_action_prob=0.0, render_mode="rgb_array")
    env.reset(seed=0)
    frame = env.render()
    assert frame.shape == (layout.shape[0] * CELL_PIXELS, layout.shape[1] * CELL_PIXELS, 3) and frame.dtype == np.uint8
    for cell in layout.risky_cells:
        red, green, blue = _pixel(frame, cell)
        assert red >= 180 and green <= 80 and blue <= 80, cell
    assert _pixel(frame, layout.goal) == COLOURS["G"]
    assert _pixel(frame, layout.cells("#")[0]) == COLOURS["#"]
    start_centre = _pixel(frame, layout.start)
    assert _pixel(frame, layout.start, offset=3) == COLOURS["S"] != start_centre  # agent disc over the start
    action = next(
        a for a, (dr, dc) in enumerate(MOVES) if not layout.is_wall((layout.start[0] + dr, layout.start[1] + dc))
    )
    env.step(action)
    moved = env.render()
    assert _pixel(moved, layout.start) == COLOURS["S"]
    assert _pixel(moved, env.agent_cell) == start_centre


def test_ansi_render_is_the_map_with_the_agent():
    env = RiskyGridworldEnv(layout=1, random_action_prob=0.0, render_mode="ansi")
    env.reset(seed=0)
    rows = LAYOUTS[1].rows
    assert env.render() == "\n".join([*rows[:5], "#@....xx#", rows[6]]) + "\n"
    env.step(0)  # up
    lines = env.render().splitlines()
    assert lines[4] == "#@#.#.#x#" and lines[5] == "#S....xx#"


def test_render_without_mode_warns_and_returns_none():
    env = RiskyGridworldEnv()
    env.reset(seed=0)
    with pytest.warns(UserWarning, match="render_mode"):
        assert env.render() is None
