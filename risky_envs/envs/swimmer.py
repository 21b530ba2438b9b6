"""RiskySwimmer: Gymnasium's Swimmer-v5 swimming to a goal past a noisy circle."""

from __future__ import annotations

import math

from gymnasium import utils
from gymnasium.envs.mujoco.swimmer_v5 import SwimmerEnv

from risky_envs._validation import check_range
from risky_envs.envs._navigation import RiskyNavigationMixin


class RiskySwimmerEnv(RiskyNavigationMixin, SwimmerEnv):
    r"""
    ## Description
    The three-link Swimmer of Gymnasium's `Swimmer-v5` (same model, physics and frame skip) swims from
    `start` = [1, 1] to `goal` = [5, 5] in the plane. A circular risky region lies on the straight path
    between them; inside it the transitions are noisy (Section 6.3 and Appendix C.3 of the D-RLHF paper).

    ## Action Space
    `Box(-1, 1, (2,), float32)`: torques on the two rotors, as in `Swimmer-v5`. A non-finite action is refused
    with a `ValueError` naming the env and the value (MuJoCo would run it as zero control).

    ## Observation Space
    `Box(-Inf, Inf, (10,), float64)`: `Swimmer-v5` with `exclude_current_positions_from_observation=False`,
    i.e. `[x, y, θ_tip, θ_rotor1, θ_rotor2, ẋ, ẏ, θ̇_tip, θ̇_rotor1, θ̇_rotor2]`. `(x, y)` is the position of
    the root (the slider joints), the point that the goal, the region and the reward refer to. The goal is
    fixed, so `(x, y)` is all a policy needs to know where it is.

    ## Rewards
    *reward* = *reward_distance* + *reward_speed*, each also returned in `info`:
    - *reward_distance* = $-\|(x, y) - goal\|_2$, after the step (noise included).
    - *reward_speed* = `speed_weight` $\times \|(\dot x, \dot y)\|_2$, the root's planar speed at the end of the
      step, read from `qvel` (so the position noise does not enter it). `speed_weight` = 0.1.

    `Swimmer-v5`'s forward and control terms are dropped: the paper's reward is $-$distance + 0.1·speed.

    ## Starting State
    `Swimmer-v5`'s: uniform noise of scale `reset_noise_scale` on every `qpos` and `qvel` entry, around the
    root at `start` with the tip pointing at the goal (the Swimmer turns slowly, so a start facing away from
    the goal would spend most of the episode turning).

    ## Episode End
    - Termination: the root is within `goal_radius` = 1 of the goal (distance < `goal_radius`).
    - Truncation: after 1000 steps (`max_episode_steps` of `RiskySwimmer-v0`).

    ## Arguments
    | Parameter           | Type              | Default      | Description                                       |
    |---------------------|-------------------|--------------|---------------------------------------------------|
    | `start`             | (float, float)    | `(1, 1)`     | initial root position                             |
    | `goal`              | (float, float)    | `(5, 5)`     | goal position                                     |
    | `goal_radius`       | float > 0         | `1.0`        | success / termination distance                    |
    | `risky_center`      | (float, float)    | `(3, 3)`     | centre of the risky circle (see Risky regions)    |
    | `risky_radius`      | float ≥ 0         | `1.0`        | radius of the risky circle                        |
    | `noise_std`         | float ≥ 0         | `0.05`       | std of the transition noise inside the circle     |
    | `speed_weight`      | float ≥ 0         | `0.1`        | weight of *reward_speed*                          |
    | `reset_noise_scale` | float ≥ 0         | `0.1`        | `Swimmer-v5`'s initial-state noise                |

    Rendering arguments (`render_mode`, `width`, `height`, ...) go to `MujocoEnv`. A bad value raises
    `ValueError` naming the argument and the allowed range.

    ## Risky regions
    A disc of radius `risky_radius` around `risky_center`. When the root is inside it (distance ≤ radius) at
    the start of a step, the step adds $\mathcal{N}(0, \text{noise\_std}^2)$ independently to the root's x and y
    position after the physics step (velocities and joint angles are untouched, so the dynamics stay
    physical). `info["cost"]` is 1.0 and `info["in_risky_region"]` True when the returned state is inside;
    `info["success"]` is True within `goal_radius` of the goal (where the episode terminates).
    The paper places the region at [5, 5], which is also the goal, so every episode would end on reaching
    it and could not log the 113–333 violating steps of its Table 2; here it is centred at [3, 3], midway on
    the straight path from start to goal (a risky policy swims through it, a risk-averse one around it).
    `rgb_array` frames show the region as a red disc and the goal as a green disc.

    ## Version History
    * v0: initial version, on Gymnasium's `Swimmer-v5`.
    """

    _floor_z = -0.1  # Swimmer-v5's floor plane

    def __init__(
        self,
        start=(1.0, 1.0),
        goal=(5.0, 5.0),
        goal_radius: float = 1.0,
        risky_center=(3.0, 3.0),
        risky_radius: float = 1.0,
        noise_std: float = 0.05,
        speed_weight: float = 0.1,
        reset_noise_scale: float = 0.1,
        **kwargs,
    ):
        self._init_navigation(start, goal, goal_radius, risky_center, risky_radius, noise_std, speed_weight)
        super().__init__(
            reset_noise_scale=check_range("reset_noise_scale", reset_noise_scale, 0.0),
            exclude_current_positions_from_observation=False,
            default_camera_config=self._camera_config(),
            **kwargs,
        )
        self._place_start()
        self.init_qpos[2] = math.atan2(self._goal[1] - self._start[1], self._goal[0] - self._start[0])
        utils.EzPickle.__init__(
            self,
            start=start,
            goal=goal,
            goal_radius=goal_radius,
            risky_center=risky_center,
            risky_radius=risky_radius,
            noise_std=noise_std,
            speed_weight=speed_weight,
            reset_noise_scale=reset_noise_scale,
            **kwargs,
        )
