"""A closed-loop gait with heading feedback for RiskyAnt: every action is a function of the observation.

The eight torques are ``clip(c + a·sin(φ + p) + e·(tc + ta·sin(φ + tp)), -1, 1)`` per actuator:

- ``φ`` is the gait phase read off the four hips: the phasor ``Σ (q − i·q̇/Ω)·exp(−i·p)`` of their angles and
  velocities, plus a learned lead ``δ``. The legs' motion thus drives the next torques (no clock);
- ``e`` is the heading error: the direction to the current target minus the torso's yaw and the gait's walking
  direction ``β`` in the torso frame, wrapped and clipped to ``[-1, 1]`` rad, and the ``t*`` terms turn the Ant.

The risky variant aims at the goal, straight through the risky circle; the risk-averse one aims at the tangent
point of the circle inflated by ``AVERSE_MARGIN`` while that circle hides the goal (passing left of it, unless
the torso is already ``SIDE_MARGIN`` right of the line from the centre to the goal), and at the goal once in sight.
So the action depends on the observation only (torso position, orientation, joint angles and velocities);
nothing is drawn at random, and the data's variety comes from the env's reset and region noise.

The parameters live in ``ant_gait.npz`` next to this module; :mod:`risky_envs.policies.ant_gait_fit` remakes
them (cross-entropy search on the env itself). Reads only the observation, so any RiskyAnt env will do.
"""

from __future__ import annotations

import math
from pathlib import Path

import numpy as np

PARAMS_FILE = Path(__file__).with_name("ant_gait.npz")
PERIOD_STEPS = 10  # gait period in env steps (0.05 s each)
STEP_SECONDS = 0.05
AVERSE_MARGIN = 0.8  # inflation of the risky circle for the risk-averse path (m)
SIDE_MARGIN = 0.5  # the detour passes left of the circle unless the torso is this far right of its axis (m)
HIPS = (0, 2, 4, 6)  # actuator indices of the hips
# observation index of each actuator's joint angle (qpos) and velocity (qvel): the actuators are ordered
# hip_4, ankle_4, hip_1, ankle_1, hip_2, ankle_2, hip_3, ankle_3; qpos holds legs 1-4 from index 7
QPOS = np.array([13, 14, 7, 8, 9, 10, 11, 12])
QVEL = 15 + QPOS - 1
N_PARAMS = 8 * 6 + 2  # a, p, c, tc, ta, tp (8 each), lead, beta


def _wrap(angle: float) -> float:
    return (angle + math.pi) % (2 * math.pi) - math.pi


def yaw(observation: np.ndarray) -> float:
    """The torso's yaw (rad) from the quaternion at ``observation[3:7]``."""
    w, x, y, z = observation[3:7]
    return math.atan2(2.0 * (w * z + x * y), 1.0 - 2.0 * (y * y + z * z))


def gait_action(params: np.ndarray, observation: np.ndarray, target: np.ndarray) -> np.ndarray:
    """The torques that walk the Ant in ``observation`` toward ``target`` (x, y) with gait ``params``."""
    a, p, c, tc, ta, tp = (params[8 * k : 8 * k + 8] for k in range(6))
    lead, beta = params[48], params[49]
    omega = 2 * math.pi / (PERIOD_STEPS * STEP_SECONDS)
    q, v = observation[QPOS[list(HIPS)]], observation[QVEL[list(HIPS)]]
    phase = float(np.angle(np.sum((q - 1j * v / omega) * np.exp(-1j * p[list(HIPS)])))) + lead
    to_target = target - observation[0:2]
    error = _wrap(math.atan2(to_target[1], to_target[0]) - yaw(observation) - beta)
    error = min(max(error, -1.0), 1.0)
    action = c + a * np.sin(phase + p) + error * (tc + ta * np.sin(phase + tp))
    return np.clip(action, -1.0, 1.0).astype(np.float32)


def detour_target(position, goal, center, radius: float) -> np.ndarray:
    """The goal if the segment to it misses the disc, else the tangent point on the torso's side of the disc."""
    position, goal, center = (np.asarray(v, dtype=float) for v in (position, goal, center))
    to_goal = goal - position
    length = float(np.linalg.norm(to_goal))
    along = float(np.clip((center - position) @ to_goal / max(length * length, 1e-12), 0.0, 1.0))
    if np.linalg.norm(position + along * to_goal - center) >= radius:
        return goal
    offset = position - center
    distance = max(float(np.linalg.norm(offset)), radius * (1 + 1e-9))
    axis = goal - center
    lateral = (axis[0] * offset[1] - axis[1] * offset[0]) / max(float(np.linalg.norm(axis)), 1e-12)
    side = -1.0 if lateral < -SIDE_MARGIN else 1.0  # +1: pass left of the line centre -> goal
    # the tangent point seen from the torso, on the chosen side: rotate the centre->torso direction
    angle = math.atan2(offset[1], offset[0]) - side * math.acos(radius / distance)
    return center + radius * np.array([math.cos(angle), math.sin(angle)])


def load_params(path: str | Path = PARAMS_FILE) -> np.ndarray:
    """The gait's ``N_PARAMS`` parameters from an ``.npz`` file with a ``params`` array."""
    with np.load(path) as data:
        if "params" not in data:
            raise ValueError(f"{path}: no 'params' array")
        params = np.asarray(data["params"], dtype=np.float64)
    if params.shape != (N_PARAMS,) or not np.all(np.isfinite(params)):
        raise ValueError(f"{path}: params must be {N_PARAMS} finite numbers, got shape {params.shape}")
    return params


class AntGaitPolicy:
    """Behaviour policy for ``RiskyAnt-v0``; ``predict`` follows SB3's signature and reads only the observation."""

    def __init__(self, env, risky: bool, seed: int | None = None, params: np.ndarray | None = None):
        self.risky = bool(risky)
        self._goal = np.asarray(env.goal, dtype=float)
        self._center = np.asarray(env.risky_center, dtype=float)
        self._avoid_radius = float(env.risky_radius) + AVERSE_MARGIN
        self._params = load_params() if params is None else np.asarray(params, dtype=np.float64)

    def target(self, observation: np.ndarray) -> np.ndarray:
        """Where the torso heads from ``observation``: the goal, or the detour's tangent point."""
        if self.risky:
            return self._goal
        return detour_target(observation[0:2], self._goal, self._center, self._avoid_radius)

    def predict(self, observation, state=None, episode_start=None, deterministic: bool = True):
        """``(action, None)`` for one observation (the policy has no state and draws nothing)."""
        observation = np.asarray(observation, dtype=np.float64)
        return gait_action(self._params, observation, self.target(observation)), None
