"""Goal navigation past a circular risky region, shared by the planar MuJoCo robots (Swimmer, Ant).

:class:`RiskyNavigationMixin` sits in front of a Gymnasium MuJoCo env in the MRO. It replaces the parent's
``step`` (the parent's reward, termination and info are not wanted, and recomputing them would cost time),
adds visual-only markers for the risky region and the goal to the model, and points a free camera at the
whole task. The robot's root must have its planar position in ``qpos[0:2]`` and planar velocity in
``qvel[0:2]`` (true for Swimmer's slider joints and Ant's free joint).
"""

from __future__ import annotations

import math

import mujoco
import numpy as np

from risky_envs._validation import check_box_action, check_point, check_range

REGION_RGBA = (0.9, 0.1, 0.1, 0.6)
GOAL_RGBA = (0.1, 0.8, 0.2, 0.8)
_MARKER_HEIGHT = 0.002  # half-height of the flat discs (m)


class RiskyNavigationMixin:
    """Reach ``goal`` from ``start``; a disc of radius ``risky_radius`` around ``risky_center`` is risky.

    Subclasses call :meth:`_init_navigation` before the MuJoCo parent's ``__init__`` (the model is built
    there) and :meth:`_place_start` after it, and set ``_floor_z`` (height of the floor surface).
    """

    _floor_z: float = 0.0

    def _init_navigation(self, start, goal, goal_radius, risky_center, risky_radius, noise_std, speed_weight) -> None:
        self._start = check_point("start", start)
        self._goal = check_point("goal", goal)
        self._goal_radius = check_range("goal_radius", goal_radius, 0.0, open_low=True)
        self._risky_center = check_point("risky_center", risky_center)
        self._risky_radius = check_range("risky_radius", risky_radius, 0.0)
        self._noise_std = check_range("noise_std", noise_std, 0.0)
        self._speed_weight = check_range("speed_weight", speed_weight, 0.0)
        if math.dist(self._start, self._goal) <= self._goal_radius:
            raise ValueError(
                f"start must be farther than goal_radius={self._goal_radius} from goal={self._goal}, got {self._start}"
            )

    # read-only task geometry, for behaviour policies, oracles and plots
    start = property(lambda self: self._start, doc="Initial root position (x, y).")
    goal = property(lambda self: self._goal, doc="Goal position (x, y).")
    goal_radius = property(lambda self: self._goal_radius, doc="Success / termination distance to the goal.")
    risky_center = property(lambda self: self._risky_center, doc="Centre (x, y) of the risky circle.")
    risky_radius = property(lambda self: self._risky_radius, doc="Radius of the risky circle.")
    noise_std = property(lambda self: self._noise_std, doc="Std of the position noise inside the circle.")

    def task_geometry(self) -> dict:
        """The task as JSON-plain data for plots (format: :mod:`risky_envs.envs`), in the root's x, y frame."""
        points = [self._start, self._goal]
        (cx, cy), r = self._risky_center, self._risky_radius
        margin = 1.0 + self._goal_radius
        x_low = min(cx - r, *(p[0] for p in points)) - margin
        y_low = min(cy - r, *(p[1] for p in points)) - margin
        x_high = max(cx + r, *(p[0] for p in points)) + margin
        y_high = max(cy + r, *(p[1] for p in points)) + margin
        return {
            "kind": "plane",
            "extent": [x_low, y_low, x_high, y_high],
            "y_down": False,
            "start": list(self._start),
            "goal": list(self._goal),
            "goal_radius": self._goal_radius,
            "walls": [],
            "risky": [{"circle": [cx, cy, r]}],
        }

    def _place_start(self) -> None:
        """Move the initial root position (which reset noise perturbs) to ``start``."""
        self.init_qpos[0:2] = self._start

    def _camera_config(self) -> dict:
        """A free camera looking down at the midpoint of start and goal, far enough to see both and the region."""
        points = np.array([self._start, self._goal, self._risky_center])
        low = np.minimum(points.min(axis=0), np.subtract(self._risky_center, self._risky_radius))
        high = np.maximum(points.max(axis=0), np.add(self._risky_center, self._risky_radius))
        center = (low + high) / 2
        span = float(np.max(high - low)) + 3.0
        return {
            "lookat": np.array([center[0], center[1], self._floor_z]),
            "distance": 1.5 * span,
            "elevation": -60.0,
            "azimuth": 90.0,
        }

    # MujocoEnv hook: the same model as the parent's, plus visual-only markers (no collisions, no mass).
    def _initialize_simulation(self):
        spec = mujoco.MjSpec.from_file(self.fullpath)
        disc = mujoco.mjtGeom.mjGEOM_CYLINDER
        z = self._floor_z + _MARKER_HEIGHT
        for name, center, radius, rgba, height in (
            ("risky_region", self._risky_center, self._risky_radius, REGION_RGBA, _MARKER_HEIGHT),
            ("goal", self._goal, self._goal_radius, GOAL_RGBA, 2 * _MARKER_HEIGHT),
        ):
            spec.worldbody.add_geom(
                name=name,
                type=disc,
                size=[max(radius, 1e-3), height, 0.0],
                pos=[center[0], center[1], z + height],
                rgba=list(rgba),
                contype=0,
                conaffinity=0,
            )
        model = spec.compile()
        model.vis.global_.offwidth = max(model.vis.global_.offwidth, self.width)
        model.vis.global_.offheight = max(model.vis.global_.offheight, self.height)
        return model, mujoco.MjData(model)

    def _in_region(self, x: float, y: float) -> bool:
        dx, dy = x - self._risky_center[0], y - self._risky_center[1]
        return dx * dx + dy * dy <= self._risky_radius * self._risky_radius

    def _navigation_info(self, x: float, y: float, distance: float, reward_distance: float, reward_speed: float):
        inside = self._in_region(x, y)
        return {
            "cost": float(inside),
            "in_risky_region": inside,
            "reward_distance": reward_distance,
            "reward_speed": reward_speed,
            "x_position": x,
            "y_position": y,
            "distance_to_goal": distance,
            "success": distance < self._goal_radius,  # within the goal radius (the episode ends there)
        }

    def _terminated(self, distance: float) -> bool:
        return distance < self._goal_radius

    def step(self, action):
        check_box_action(self, action, self.model.nu)
        qpos = self.data.qpos
        noisy = self._noise_std > 0.0 and self._in_region(float(qpos[0]), float(qpos[1]))
        self.do_simulation(action, self.frame_skip)
        if noisy:
            # Transition noise: displace the root in the plane after the physics step; recompute the
            # kinematics so that renders and body positions agree (velocities are untouched).
            qpos[0:2] += self.np_random.normal(0.0, self._noise_std, size=2)
            mujoco.mj_kinematics(self.model, self.data)
        x, y = float(qpos[0]), float(qpos[1])
        vx, vy = float(self.data.qvel[0]), float(self.data.qvel[1])
        distance = math.hypot(self._goal[0] - x, self._goal[1] - y)
        reward_distance = -distance
        reward_speed = self._speed_weight * math.hypot(vx, vy)
        reward = reward_distance + reward_speed
        info = self._navigation_info(x, y, distance, reward_distance, reward_speed)
        if self.render_mode == "human":
            self.render()
        # truncation is left to the TimeLimit wrapper that gym.make adds
        return self._get_obs(), reward, self._terminated(distance), False, info

    def _get_reset_info(self):
        x, y = float(self.data.qpos[0]), float(self.data.qpos[1])
        return self._navigation_info(x, y, math.hypot(self._goal[0] - x, self._goal[1] - y), 0.0, 0.0)
