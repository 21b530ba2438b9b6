"""A travelling-wave gait with heading feedback for RiskySwimmer (risky and risk-averse variants).

The joints track ``A·[sin(ωt + φ), sin(ωt + φ − lag)] + b`` with PD torques; the common bias ``b`` bends the
body and steers it, proportional to the heading error. The heading is the low-pass-filtered mean angle of
the three segments (the gait makes it oscillate). The risky variant aims at the goal, straight through the
risky circle; the risk-averse one aims at the tangent of the circle inflated by a margin, always on the same
side, until the goal is in sight. A seeded random phase ``φ`` per episode varies the trajectories.

Reads privileged state from the env's MuJoCo data (joint angles, simulation time), so it needs the unwrapped
:class:`~risky_envs.envs.swimmer.RiskySwimmerEnv`.
"""

from __future__ import annotations

import math

import numpy as np

FREQUENCY_HZ = 0.75
AMPLITUDE = 1.0  # rad
PHASE_LAG = 0.79  # rad, second joint behind the first: the wave runs head to tail
KP, KD = 3.0, 0.3  # PD gains of the joint tracking
TURN_GAIN = 1.5  # bias per rad of heading error
HIDDEN_TURN_GAIN = 2.5  # stronger turning while the circle hides the goal
HIDDEN_MAX_BIAS = 0.6  # rad (0.7 and more slow the swim down)
MAX_BIAS = 0.5  # rad (more, on top of the amplitude, drives the joints into their limits)
HEADING_SMOOTHING = 0.05  # weight of the newest sample in the heading filter
AVERSE_MARGIN = 1.0  # inflation of the risky circle for the risk-averse path (m)
AVERSE_SIDE = 1.0  # +1: pass the circle counter-clockwise, -1: clockwise


def _wrap(angle: float) -> float:
    return (angle + math.pi) % (2 * math.pi) - math.pi


class SwimmerGaitPolicy:
    """Behaviour policy for ``RiskySwimmer-v0``; ``predict`` follows SB3's signature."""

    def __init__(self, env, risky: bool, seed: int | None = None):
        self._env = env
        self.risky = bool(risky)
        self._goal = np.asarray(env.goal, dtype=float)
        self._center = np.asarray(env.risky_center, dtype=float)
        self._avoid_radius = env.risky_radius + AVERSE_MARGIN
        self._rng = np.random.default_rng(seed)
        self._omega = 2 * math.pi * FREQUENCY_HZ
        self.reset()

    def reset(self) -> None:
        """Start a new episode: draw its gait phase and restart the heading filter."""
        self._phase = float(self._rng.uniform(0.0, 2 * math.pi))
        self._heading: float | None = None
        self._last_time = -1.0

    def _target_direction(self, position: np.ndarray) -> tuple[float, bool]:
        """Desired heading (rad) and whether the inflated circle hides the goal (risk-averse only)."""
        to_goal = self._goal - position
        if self.risky:
            return math.atan2(to_goal[1], to_goal[0]), False
        to_center = self._center - position
        dist = float(np.hypot(*to_center))
        # distance of the circle's centre from the segment position -> goal
        t = float(np.clip(np.dot(to_center, to_goal) / max(np.dot(to_goal, to_goal), 1e-12), 0.0, 1.0))
        hidden = float(np.hypot(*(to_center - t * to_goal))) < self._avoid_radius
        if not hidden:
            return math.atan2(to_goal[1], to_goal[0]), False
        # tangent of the inflated circle on the fixed side; inside it, swim along it (and outward)
        offset = math.asin(self._avoid_radius / dist) if dist > self._avoid_radius else math.pi / 2 + 0.3
        return math.atan2(to_center[1], to_center[0]) - AVERSE_SIDE * offset, True

    def predict(self, observation=None, state=None, episode_start=None, deterministic: bool = True):
        """Return ``(action, None)`` for the env's current state (the observation is not needed).

        ``deterministic`` is accepted for SB3 compatibility: the gait is deterministic given its seeded phase.
        """
        qpos, qvel = self._env.data.qpos, self._env.data.qvel
        time = float(self._env.data.time)
        if time <= self._last_time:  # the env was reset without reset() being called
            self._heading = None
        self._last_time = time
        angles = qpos[2] + (2 * qpos[3] + qpos[4]) / 3  # mean absolute angle of the three segments
        if self._heading is None:
            self._heading = float(angles)
        else:
            self._heading += HEADING_SMOOTHING * _wrap(float(angles) - self._heading)
        desired, hidden = self._target_direction(np.array(qpos[0:2]))
        gain, max_bias = (HIDDEN_TURN_GAIN, HIDDEN_MAX_BIAS) if hidden else (TURN_GAIN, MAX_BIAS)
        # a positive bias bends the body so that it turns clockwise
        bias = float(np.clip(-gain * _wrap(desired - self._heading), -max_bias, max_bias))
        wave = self._omega * time + self._phase
        target = AMPLITUDE * np.array([math.sin(wave), math.sin(wave - PHASE_LAG)]) + bias
        action = KP * (target - qpos[3:5]) - KD * qvel[3:5]
        return np.clip(action, -1.0, 1.0).astype(np.float32), None
