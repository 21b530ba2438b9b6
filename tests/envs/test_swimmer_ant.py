"""RiskySwimmer and RiskyAnt: noise, reward terms, termination, arguments, observations, rendering."""

from __future__ import annotations

import os

os.environ.setdefault("MUJOCO_GL", "egl")  # before mujoco is imported: offscreen rendering without a display

import math
import pickle

import gymnasium as gym
import numpy as np
import pytest

import risky_envs  # noqa: F401
from risky_envs.envs.ant import RiskyAntEnv
from risky_envs.envs.swimmer import RiskySwimmerEnv

ENVS = {"RiskySwimmer-v0": RiskySwimmerEnv, "RiskyAnt-v0": RiskyAntEnv}
# index of (x_dot, y_dot) in the observation: after x, y and the rest of qpos
QVEL_XY = {"RiskySwimmer-v0": slice(5, 7), "RiskyAnt-v0": slice(15, 17)}


def _copy_state(src, dst) -> None:
    """Put ``dst`` into exactly ``src``'s physics state (qpos, qvel, warm start, ...)."""
    import mujoco

    spec = mujoco.mjtState.mjSTATE_INTEGRATION
    state = np.empty(mujoco.mj_stateSize(src.model, spec))
    mujoco.mj_getState(src.model, src.data, state, spec)
    mujoco.mj_setState(dst.model, dst.data, state, spec)
    mujoco.mj_forward(dst.model, dst.data)


def _twin_deviations(env_id: str, n_steps: int, **kwargs) -> tuple[np.ndarray, np.ndarray]:
    """Step a noisy env and a noise-free twin from the same state with the same action, ``n_steps`` times.

    Returns the (n, 2) deviations of the planar position and the (n, obs_dim - 2) of the rest of the obs.
    """
    noisy, twin = ENVS[env_id](**kwargs), ENVS[env_id](**{**kwargs, "noise_std": 0.0})
    noisy.reset(seed=0)
    twin.reset(seed=0)
    noisy.action_space.seed(0)
    xy, rest = [], []
    for _ in range(n_steps):
        _copy_state(noisy, twin)
        action = noisy.action_space.sample()
        obs_noisy, *_ = noisy.step(action)
        obs_twin, *_ = twin.step(action)
        xy.append(obs_noisy[:2] - obs_twin[:2])
        rest.append(obs_noisy[2:] - obs_twin[2:])
    return np.array(xy), np.array(rest)


@pytest.mark.parametrize("env_id", ENVS)
def test_noise_inside_region_has_noise_std_and_touches_only_the_position(env_id):
    start = {"RiskySwimmer-v0": (1.0, 1.0), "RiskyAnt-v0": (2.0, 2.0)}[env_id]
    # a region around the start, big enough that random actions never leave it
    xy, rest = _twin_deviations(env_id, 300, risky_center=start, risky_radius=50.0, noise_std=0.05)
    assert np.all(xy != 0.0)
    assert np.std(xy) == pytest.approx(0.05, rel=0.12)  # 600 draws: the sample std is within ~3% (1 sigma)
    assert abs(np.mean(xy)) < 4 * 0.05 / math.sqrt(xy.size)
    assert np.all(rest == 0.0)


@pytest.mark.parametrize("env_id", ENVS)
def test_no_noise_outside_region(env_id):
    xy, rest = _twin_deviations(env_id, 200)  # default region: random actions never reach it from the start
    assert np.all(xy == 0.0) and np.all(rest == 0.0)


def _swimmers_near_edge(center_dx: float):
    """A noisy and a noise-free Swimmer moving in +x at 2 m/s, a region of radius 0.5 centred ``center_dx`` ahead."""
    probe = RiskySwimmerEnv()
    probe.reset(seed=0)
    kwargs = {"risky_center": (probe.data.qpos[0] + center_dx, probe.data.qpos[1]), "risky_radius": 0.5}
    noisy, twin = RiskySwimmerEnv(**kwargs), RiskySwimmerEnv(**kwargs, noise_std=0.0)
    for env in (noisy, twin):
        env.reset(seed=0)
        qvel = env.data.qvel.copy()
        qvel[0:2] = (2.0, 0.0)
        env.set_state(env.data.qpos.copy(), qvel)
    return noisy, twin


# inside by 0.02 and leaving during the step -> noise; outside by 0.02 and entering -> no noise
@pytest.mark.parametrize("center_dx, noise_expected", [(-0.48, True), (0.52, False)])
def test_noise_follows_the_state_at_the_start_of_the_step(center_dx, noise_expected):
    noisy, twin = _swimmers_near_edge(center_dx)
    action = np.zeros(2, dtype=np.float32)
    obs_noisy, _, _, _, _ = noisy.step(action)
    obs_twin, _, _, _, info_twin = twin.step(action)
    assert info_twin["in_risky_region"] is (not noise_expected)  # the step crossed the edge
    assert bool(np.any(obs_noisy[:2] != obs_twin[:2])) is noise_expected


@pytest.mark.parametrize("env_id", ENVS)
def test_reward_terms_follow_their_formulas(env_id):
    env = gym.make(env_id, risky_center=(0.0, 0.0), risky_radius=50.0, speed_weight=0.3)  # noisy steps too
    env.action_space.seed(2)
    obs, info = env.reset(seed=2)
    assert info["reward_distance"] == 0.0 and info["reward_speed"] == 0.0
    reset_keys = set(info)
    goal = np.array(env.unwrapped.goal)
    for _ in range(50):
        obs, reward, _, _, info = env.step(env.action_space.sample())
        assert set(info) == reset_keys
        assert reward == info["reward_distance"] + info["reward_speed"]
        assert info["reward_distance"] == pytest.approx(-np.linalg.norm(obs[:2] - goal), abs=1e-12)
        assert info["reward_speed"] == pytest.approx(0.3 * np.linalg.norm(obs[QVEL_XY[env_id]]), abs=1e-12)
        assert (info["x_position"], info["y_position"]) == (obs[0], obs[1])
        assert all(type(v) is float for k, v in info.items() if k not in ("in_risky_region", "success"))
        assert info["success"] is (info["distance_to_goal"] < env.unwrapped.goal_radius)


def _place(env, xy) -> None:
    """Move the robot's root to ``xy`` at rest (keeping its posture)."""
    qpos = env.data.qpos.copy()
    qpos[0:2] = xy
    env.set_state(qpos, np.zeros_like(env.data.qvel))


@pytest.mark.parametrize("env_id", ENVS)
@pytest.mark.parametrize("distance, terminated", [(0.8, True), (1.3, False)])
def test_episode_terminates_within_goal_radius(env_id, distance, terminated):
    env = ENVS[env_id]()
    env.reset(seed=0)
    goal = np.array(env.goal)
    _place(env, goal - distance / math.sqrt(2))
    _, _, term, trunc, info = env.step(np.zeros(env.action_space.shape, dtype=np.float32))
    assert term is terminated and trunc is False
    assert (info["distance_to_goal"] < 1.0) is terminated
    assert info["success"] is terminated
    assert env.reset(seed=0)[1]["success"] is False  # in every reset info too (Minari needs the same keys)


def test_ant_unhealthy_termination_is_optional():
    for flag in (False, True):
        env = RiskyAntEnv(terminate_when_unhealthy=flag)
        env.reset(seed=0)
        qpos = env.data.qpos.copy()
        qpos[2] = 1.5  # torso far above healthy_z_range
        env.set_state(qpos, env.data.qvel.copy())
        _, _, terminated, _, info = env.step(np.zeros(8, dtype=np.float32))
        assert terminated is flag and info["success"] is False  # ending unhealthy is no success


@pytest.mark.parametrize(
    "cls, kwargs, name",
    [
        (RiskySwimmerEnv, {"goal_radius": 0.0}, "goal_radius"),
        (RiskySwimmerEnv, {"risky_radius": -1.0}, "risky_radius"),
        (RiskySwimmerEnv, {"noise_std": -0.01}, "noise_std"),
        (RiskySwimmerEnv, {"speed_weight": float("nan")}, "speed_weight"),
        (RiskySwimmerEnv, {"start": (1.0,)}, "start"),
        (RiskySwimmerEnv, {"goal": "far"}, "goal"),
        (RiskySwimmerEnv, {"risky_center": (1.0, float("inf"))}, "risky_center"),
        (RiskySwimmerEnv, {"start": (5.0, 5.5)}, "start"),  # already at the goal
        (RiskySwimmerEnv, {"reset_noise_scale": -1}, "reset_noise_scale"),
        (RiskyAntEnv, {"healthy_z_range": (1.0, 0.2)}, "healthy_z_range"),
        (RiskyAntEnv, {"terminate_when_unhealthy": "yes"}, "terminate_when_unhealthy"),
        (RiskyAntEnv, {"include_cfrc_ext_in_observation": None}, "include_cfrc_ext_in_observation"),
        (RiskyAntEnv, {"risky_radius": "2"}, None),  # numeric strings are accepted as numbers
    ],
)
def test_invalid_arguments_raise_value_error_naming_them(cls, kwargs, name):
    if name is None:
        cls(**kwargs).close()
        return
    with pytest.raises(ValueError, match=name):
        cls(**kwargs)


@pytest.mark.parametrize(
    "env_id, kwargs, dim",
    [
        ("RiskySwimmer-v0", {}, 10),
        ("RiskyAnt-v0", {}, 107),
        ("RiskyAnt-v0", {"include_cfrc_ext_in_observation": False}, 29),
    ],
)
def test_observation_has_position_and_documented_size(env_id, kwargs, dim):
    env = gym.make(env_id, **kwargs)
    obs, info = env.reset(seed=0)
    assert env.observation_space.shape == obs.shape == (dim,)
    start = np.array(env.unwrapped.start)
    assert np.all(np.abs(obs[:2] - start) <= 0.1)  # reset noise scale
    assert (obs[0], obs[1]) == (info["x_position"], info["y_position"])


@pytest.mark.parametrize("env_id", ENVS)
def test_pickle_keeps_constructor_arguments(env_id):
    env = gym.make(env_id, risky_center=[4.0, 3.5], noise_std=0.1)  # lists, as JSON gives them
    clone = pickle.loads(pickle.dumps(env))
    assert clone.unwrapped.risky_center == (4.0, 3.5) and clone.unwrapped.noise_std == 0.1


@pytest.fixture(scope="module")
def offscreen_gl():
    import mujoco

    try:
        ctx = mujoco.GLContext(64, 64)
        ctx.make_current()
        ctx.free()
    except Exception as exc:  # no EGL/OSMesa library or device on this machine
        pytest.skip(f"no offscreen OpenGL ({os.environ.get('MUJOCO_GL')}): {exc}")


def _colour_fraction(frame: np.ndarray, channel: int) -> float:
    """Fraction of pixels where ``channel`` dominates strongly (red = 0, green = 1)."""
    rgb = frame.astype(int)
    others = [c for c in range(3) if c != channel]
    return float(np.mean((rgb[..., channel] > 150) & np.all(rgb[..., others] < 100, axis=-1)))


@pytest.mark.parametrize("env_id", ENVS)
def test_rgb_array_frame_shows_region_and_goal(env_id, offscreen_gl):
    frames = {}
    for radius in (None, 0.0):
        kwargs = {} if radius is None else {"risky_radius": radius}
        env = gym.make(env_id, render_mode="rgb_array", width=160, height=160, **kwargs)
        env.reset(seed=0)
        frames[radius] = env.render()
        env.close()
    assert frames[None].shape == (160, 160, 3)
    assert _colour_fraction(frames[None], 0) > 0.03  # the red disc
    assert _colour_fraction(frames[0.0], 0) < 0.001  # gone with a zero radius
    assert _colour_fraction(frames[None], 1) > 0.005  # the green goal disc
