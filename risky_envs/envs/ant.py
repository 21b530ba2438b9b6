"""RiskyAnt: Gymnasium's Ant-v5 walking to a goal past a noisy circle."""

from __future__ import annotations

from gymnasium import utils
from gymnasium.envs.mujoco.ant_v5 import AntEnv

from risky_envs._validation import check_choice, check_point, check_range
from risky_envs.envs._navigation import RiskyNavigationMixin


class RiskyAntEnv(RiskyNavigationMixin, AntEnv):
    r"""
    ## Description
    The quadruped of Gymnasium's `Ant-v5` (same model, physics and frame skip) walks from `start` = [2, 2]
    to `goal` = [8, 8]. A circular risky region of radius 2 centred at [5, 5] lies on the straight path
    between them; inside it the transitions are noisy (Section 6.3 and Appendix C.3 of the D-RLHF paper,
    after CODAC's risky Ant).

    ## Action Space
    `Box(-1, 1, (8,), float32)`: torques on the eight hinges, as in `Ant-v5`. A non-finite action is refused
    with a `ValueError` naming the env and the value (MuJoCo would run it as zero control).

    ## Observation Space
    `Box(-Inf, Inf, (107,), float64)`: `Ant-v5` with `exclude_current_positions_from_observation=False`:
    torso `x, y` (2), the rest of `qpos` (13), `qvel` (14) and the clipped contact forces `cfrc_ext` (78).
    The paper's 113 dimensions are Ant-v4's contact-force observation plus `x, y`; Gymnasium v5 dropped the
    world body's forces from it, hence 107. With `include_cfrc_ext_in_observation=False` it is 29.

    ## Rewards
    *reward* = *reward_distance* + *reward_speed*, each also returned in `info`:
    - *reward_distance* = $-\|(x, y) - goal\|_2$ of the torso after the step (noise included).
    - *reward_speed* = `speed_weight` $\times \|(\dot x, \dot y)\|_2$, the torso's planar speed at the end of
      the step, read from `qvel` (so the position noise does not enter it). `speed_weight` = 0.1.

    `Ant-v5`'s healthy reward, control cost and contact cost are dropped: the paper's reward is
    $-$distance + 0.1·speed (as in CODAC's risky Ant).

    ## Starting State
    `Ant-v5`'s: torso 0.75 m up, uniform noise of scale `reset_noise_scale` on `qpos`, Gaussian on `qvel`,
    with the torso at `start`.

    ## Episode End
    - Termination: the torso is within `goal_radius` = 1 of the goal (distance < `goal_radius`); and, only
      if `terminate_when_unhealthy=True`, when `Ant-v5` calls the Ant unhealthy (torso z outside
      `healthy_z_range`). Off by default: every reward is negative, so ending the episode by falling over
      would pay, and the paper names goal and time limit as the only ends.
    - Truncation: after 400 steps (`max_episode_steps` of `RiskyAnt-v0`).

    ## Arguments
    | Parameter                         | Type           | Default      | Description                                 |
    |-----------------------------------|----------------|--------------|---------------------------------------------|
    | `start`                           | (float, float) | `(2, 2)`     | initial torso position                      |
    | `goal`                            | (float, float) | `(8, 8)`     | goal position                               |
    | `goal_radius`                     | float > 0      | `1.0`        | success / termination distance              |
    | `risky_center`                    | (float, float) | `(5, 5)`     | centre of the risky circle                  |
    | `risky_radius`                    | float ≥ 0      | `2.0`        | radius of the risky circle                  |
    | `noise_std`                       | float ≥ 0      | `0.05`       | std of the transition noise inside          |
    | `speed_weight`                    | float ≥ 0      | `0.1`        | weight of *reward_speed*                    |
    | `terminate_when_unhealthy`        | bool           | `False`      | also end when `Ant-v5` would                |
    | `healthy_z_range`                 | (float, float) | `(0.2, 1.0)` | `Ant-v5`'s healthy torso heights            |
    | `include_cfrc_ext_in_observation` | bool           | `True`       | contact forces in the observation           |
    | `reset_noise_scale`               | float ≥ 0      | `0.1`        | `Ant-v5`'s initial-state noise              |

    Rendering arguments (`render_mode`, `width`, `height`, ...) go to `MujocoEnv`. A bad value raises
    `ValueError` naming the argument and the allowed range.

    ## Risky regions
    A disc of radius `risky_radius` around `risky_center`. When the torso is inside it (distance ≤ radius) at
    the start of a step, the step adds $\mathcal{N}(0, \text{noise\_std}^2)$ independently to the torso's x and y
    position after the physics step (a displacement of the free joint; orientation, joint angles and
    velocities are untouched, so the state stays physical). `info["cost"]` is 1.0 and
    `info["in_risky_region"]` True when the returned state is inside; `info["success"]` is True within
    `goal_radius` of the goal (not for an unhealthy termination). `rgb_array` frames show the region as a
    red disc on the floor and the goal as a green disc.

    ## Version History
    * v0: initial version, on Gymnasium's `Ant-v5`.
    """

    _floor_z = 0.0

    def __init__(
        self,
        start=(2.0, 2.0),
        goal=(8.0, 8.0),
        goal_radius: float = 1.0,
        risky_center=(5.0, 5.0),
        risky_radius: float = 2.0,
        noise_std: float = 0.05,
        speed_weight: float = 0.1,
        terminate_when_unhealthy: bool = False,
        healthy_z_range=(0.2, 1.0),
        include_cfrc_ext_in_observation: bool = True,
        reset_noise_scale: float = 0.1,
        **kwargs,
    ):
        self._init_navigation(start, goal, goal_radius, risky_center, risky_radius, noise_std, speed_weight)
        low, high = check_point("healthy_z_range", healthy_z_range)
        if low >= high:
            raise ValueError(f"healthy_z_range must be (low, high) with low < high, got {healthy_z_range!r}")
        super().__init__(
            terminate_when_unhealthy=check_choice("terminate_when_unhealthy", terminate_when_unhealthy, (False, True)),
            healthy_z_range=(low, high),
            include_cfrc_ext_in_observation=check_choice(
                "include_cfrc_ext_in_observation", include_cfrc_ext_in_observation, (False, True)
            ),
            reset_noise_scale=check_range("reset_noise_scale", reset_noise_scale, 0.0),
            exclude_current_positions_from_observation=False,
            default_camera_config=self._camera_config(),
            **kwargs,
        )
        self._place_start()
        utils.EzPickle.__init__(
            self,
            start=start,
            goal=goal,
            goal_radius=goal_radius,
            risky_center=risky_center,
            risky_radius=risky_radius,
            noise_std=noise_std,
            speed_weight=speed_weight,
            terminate_when_unhealthy=terminate_when_unhealthy,
            healthy_z_range=healthy_z_range,
            include_cfrc_ext_in_observation=include_cfrc_ext_in_observation,
            reset_noise_scale=reset_noise_scale,
            **kwargs,
        )

    def _terminated(self, distance: float) -> bool:
        return distance < self._goal_radius or (self._terminate_when_unhealthy and not self.is_healthy)
