"""RiskyPointMaze: gymnasium-robotics' PointMaze on the Gridworld layouts, noisy in the risky cells (Section 6.2)."""

from __future__ import annotations

import math
import os
import xml.etree.ElementTree as ET
from typing import Any

import gymnasium as gym
import mujoco
import numpy as np
from gymnasium import spaces
from gymnasium.utils.ezpickle import EzPickle
from gymnasium_robotics.envs.maze.maps import GOAL as MAZE_GOAL
from gymnasium_robotics.envs.maze.maps import RESET as MAZE_RESET
from gymnasium_robotics.envs.maze.maze_v4 import MazeEnv
from gymnasium_robotics.envs.maze.point_maze import PointMazeEnv

from risky_envs._validation import check_box_action, check_choice, check_int, check_range
from risky_envs.maps import FREE, GOAL, MAP_SETS, RISKY, START, WALL, Layout

REWARD_TYPES = ("sparse", "dense")
RENDER_MODES = ("human", "rgb_array", "depth_array")

GOAL_RADIUS = 0.45
"""Distance to the goal centre that counts as reached (gymnasium-robotics' fixed threshold)."""
MAX_NOISE_STD = 0.1
"""Largest ``noise_std``: beyond it, kicks in the 1 m corridors would be truncated at the walls too often to be
Gaussian (see the class docstring, Risky regions)."""
MAX_SPEED = 10.0
"""Bound of the observed velocity components; the state is clipped to it after each step. This never changes the
dynamics (upstream clips the velocity to 5 before each physics step) and is seldom reached (at most 7 was seen in
90 wall-slamming episodes at the largest noise), but it gives the observation space finite bounds."""
MAX_START_NOISE = 0.4
"""Largest ``start_noise_range``: the ball (radius 0.1) then starts inside its 1 x 1 start cell."""
MAX_FRAME_SKIP = 50
"""Largest ``frame_skip``: half a second per decision."""

TILE_RGBA = "0.86 0.12 0.12 1"
"""Colour of the risky tiles; the goal marker is recoloured blue so that red only ever means risk."""
GOAL_RGBA = "0.16 0.35 0.86 0.7"
TILE_HALF_HEIGHT, GROUND_Z = 0.002, -0.1
TOP_DOWN_CAMERA = {"distance": 11.5, "elevation": -90.0, "azimuth": 90.0, "lookat": np.zeros(3)}


class _NotGoalConditioned:
    """Hides an inherited goal-env method: reading it raises AttributeError, so ``hasattr`` is False.

    SB3's ``check_env`` (and other tools) treat an env with ``compute_reward`` as goal-conditioned and then require
    a Dict observation with ``achieved_goal``/``desired_goal``; this env's observation is flat and its goal fixed.
    """

    def __set_name__(self, owner, name):
        self.name = name

    def __get__(self, obj, owner=None):
        raise AttributeError(f"RiskyPointMaze is not goal-conditioned: it has no {self.name}() (the goal is fixed)")


def to_maze_map(layout: Layout) -> list[list[int | str]]:
    """The layout in gymnasium-robotics' encoding: 1 wall, 0 free (risky cells too), ``"r"`` start, ``"g"`` goal."""
    code = {WALL: 1, START: MAZE_RESET, GOAL: MAZE_GOAL}
    return [[code.get(ch, 0) for ch in row] for row in layout.rows]


class _MazeWithRiskyTiles(MazeEnv):
    """MazeEnv that adds the risky cells as visual-only tiles to the MJCF it generates.

    ``PointMazeEnv.__init__`` calls ``super().__init__`` (this class, by the MRO of :class:`RiskyPointMazeEnv`),
    then compiles the generated file; so the tiles are in the model from the start, in every render mode,
    and the physics is untouched (``contype = conaffinity = 0``: they never collide).
    """

    layout: Layout

    def __init__(self, **kwargs):
        super().__init__(**kwargs)
        tree = ET.parse(self.tmp_xml_file_path)
        worldbody = tree.find(".//worldbody")
        half = 0.5 * self.maze.maze_size_scaling
        for row, col in self.layout.risky_cells:
            x, y = self.maze.cell_rowcol_to_xy(np.array([row, col]))
            ET.SubElement(
                worldbody,
                "geom",
                name=f"risky_{row}_{col}",
                type="box",
                pos=f"{x} {y} {GROUND_Z + TILE_HALF_HEIGHT}",
                size=f"{half} {half} {TILE_HALF_HEIGHT}",
                contype="0",
                conaffinity="0",
                rgba=TILE_RGBA,
            )
        tree.find(".//site[@name='target']").set("rgba", GOAL_RGBA)
        tree.write(self.tmp_xml_file_path)


class RiskyPointMazeEnv(PointMazeEnv, _MazeWithRiskyTiles):
    """Steer a force-actuated ball through a maze, by a short path over noisy cells or a longer quiet one.

    ## Description
    The Risky PointMaze of Section 6.2 and Appendix C.2 of *Uncertainty-Aware Preference Alignment*: the
    Gridworld layouts (:mod:`risky_envs.maps`; ``RiskyPointMaze-v2`` and ``-v1`` the ``"v1"`` maps of
    ``RiskyGridworld-v1``, ``RiskyPointMaze-v0`` the ``"v0"`` maps of ``RiskyGridworld-v0``) as continuous mazes,
    built and simulated by gymnasium-robotics' ``PointMazeEnv`` (its maze builder, MJCF and physics are reused
    unchanged).
    Each map cell is a 1 x 1 m square; cell ``(row, col)`` has its centre at
    ``x = col + 0.5 - n_cols / 2``, ``y = n_rows / 2 - row - 0.5`` (row 0 at the top, as in the map text).
    The ball has radius 0.1 m. One MuJoCo step lasts 0.01 s; one env step holds the action for ``frame_skip`` of
    them: 10 in ``RiskyPointMaze-v2`` (10 decisions per second, the rate upstream's docstring states), 1 in v1 and
    v0 (100 per second, upstream's actual rate).

    **Why v2 decides every 0.1 s.** At 100 decisions per second the goal is 200-360 decisions from the start, and
    its sparse reward must be backed up that many times before the critic of an offline learner sees it near the
    start: at the quick preset's 2 000 updates (a target network that moves 0.5% per update) it has not, the critic's
    values of the dataset's actions do not fall with the distance to the goal, and the actor follows little more than
    the behaviour data (``results/README.md``, PointMaze). With 22-50 decisions per episode,
    as many as the Gridworld's, CQL on the true rewards reaches the goal on every layout. The physics, the noise
    (drawn at every MuJoCo step, as in v1) and the maps are v1's.

    ## Action Space
    ``Box(-1, 1, (2,), float32)``: the force on the ball along x and y (gear 100 N; the ball weighs 4.2 kg). A
    non-finite action is refused with a ``ValueError`` naming the env and the value (MuJoCo would run it as zero).

    ## Observation Space
    ``Box(low, high, (4,), float64)``: ``(x, y, vx, vy)``, the ball's position (m) and velocity (m/s), with
    ``high = (n_cols / 2, n_rows / 2, 10, 10) = -low`` (the maze's outer extent; velocity, see :data:`MAX_SPEED`).
    The observation is flat, with no goal entries, so offline learners need no dict handling: the goal is fixed
    per layout (see Starting State), so it is part of the task, not of the state. The env is therefore not
    goal-conditioned: upstream's ``compute_reward``/``compute_terminated``/``compute_truncated`` are not exposed
    (SB3's ``check_env`` would take it for a goal env otherwise).

    ## Rewards
    ``reward_type="sparse"`` (default, as in the paper's Gridworld, PointMaze upstream and D4RL's maze2d that
    Uni-RLHF uses): ``reward = reward_goal``, ``reward_goal = 1.0 if d <= 0.45 else 0.0``, where ``d`` is the
    distance from the ball to the goal centre after the step. Since the episode ends there, the return is 1 for
    a success and 0 otherwise; a discount ``gamma`` makes it ``gamma^T``, which favours the shorter path.

    ``reward_type="dense"`` (upstream's): ``reward = reward_distance``, ``reward_distance = exp(-d)``. Note that
    with the episode ending at the goal this pays for lingering; it is offered for comparison with upstream.

    ## Starting State
    Position: the centre of the ``S`` cell plus ``U(-start_noise_range, start_noise_range)`` on x and y
    (default 0.25, upstream's ``position_noise_range``); velocity zero. ``reset(options={"start_cell": (r, c)})``
    starts from another free cell instead (same noise). The goal is always the exact centre of the ``G`` cell:
    upstream's goal noise is not applied, since a moving goal absent from the observation would make the task
    partially observed.

    ## Episode End
    - Termination: the ball is within 0.45 of the goal centre (``continuing_task=False`` upstream).
    - Termination is checked after every MuJoCo step: a held action ends its env step early at the goal.
    - Truncation: 6 s, the paper's 600 MuJoCo steps (the ``TimeLimit`` of ``gym.make``: 60 steps in v2, 600 in v1
      and v0).

    ## Arguments
    ```python
    gym.make("RiskyPointMaze-v2", layout=1, noise_std=0.05, reward_type="sparse", start_noise_range=0.25)
    ```
    - ``layout`` (int, 1-3): which map.
    - ``maps`` (``"v0"`` | ``"v1"``): the map set, set by the env id; the class's own default is ``"v0"``.
    - ``frame_skip`` (int, 1-50): MuJoCo steps per env step, set by the env id (v2: 10); the class's default is 1.
    - ``noise_std`` (float in [0, 0.1], paper: 0.05): std of the transition noise in the risky regions.
    - ``reward_type`` (``"sparse"`` | ``"dense"``): see Rewards.
    - ``start_noise_range`` (float in [0, 0.4]): half-width of the uniform start noise, m.
    - ``render_mode`` (``None`` | ``"human"`` | ``"rgb_array"`` | ``"depth_array"``): frames are a top-down
      view; risky cells are red tiles, the goal a blue sphere, the ball green.

    ## Risky regions
    The union of the squares of the layout's ``x`` cells (:attr:`risky_boxes`); the ball is inside when its
    centre is. When a step STARTS inside (the state the policy observed), the env follows the paper's
    ``s' = f(s, a) + N(0, noise_std)`` on the full state: after the physics step it adds independent
    ``N(0, noise_std^2)`` noise to x, y, vx and vy (drawn from ``self.np_random``), writes the state back
    and computes observation, reward and termination from the perturbed state. A position kick
    of 0.05 m is as large as one full-speed step, so the noise is felt. Near walls the kick is truncated: MuJoCo
    loses the contact direction once the ball's centre is inside a wall box and lets the ball fall through, so
    a position kick that would put the centre in a wall cell is dropped (the velocity kick stays) and one that
    lands in a free cell is clipped to one ball radius off that cell's walls. Away from walls (more than
    ``0.1 + |kick|`` from them) the noise is exactly Gaussian.

    Every ``reset`` and ``step`` info holds ``cost`` (1.0 when the returned observation is inside, else 0.0),
    ``in_risky_region`` (the same as a bool), the reward term (0.0 at reset) and upstream's ``success``
    (``d <= 0.45``), always these four keys. Episode violations = the sum of ``cost`` over the steps. A v2 step's
    cost is that of the state it returns, so v2's violations count decisions (about a tenth of v1's counts).

    ## Version History
    - v2: one decision every 10 MuJoCo steps (``frame_skip=10``, 60 steps per episode); v1's maps and physics.
    - v1: the ``"v1"`` maps of :mod:`risky_envs.maps` (an open risky area on the short path); physics unchanged.
    - v0: Initial version (gymnasium-robotics 1.4 ``PointMazeEnv``, i.e. PointMaze v3 physics).
    """

    metadata = {"render_modes": list(RENDER_MODES), "render_fps": 100}  # dt = 0.01 s (upstream says 50)
    # Upstream's GoalEnv methods take (achieved_goal, desired_goal); step computes reward and termination itself.
    compute_reward = _NotGoalConditioned()
    compute_terminated = _NotGoalConditioned()
    compute_truncated = _NotGoalConditioned()

    def __init__(
        self,
        layout: int = 1,
        noise_std: float = 0.05,
        reward_type: str = "sparse",
        start_noise_range: float = 0.25,
        render_mode: str | None = None,
        maps: str = "v0",
        frame_skip: int = 1,
    ):
        self.maps = check_choice("maps", maps, tuple(MAP_SETS))
        layouts = MAP_SETS[self.maps]
        self.layout_id = check_int("layout", layout, min(layouts), max(layouts))
        self.noise_std = check_range("noise_std", noise_std, 0.0, MAX_NOISE_STD)
        check_choice("reward_type", reward_type, REWARD_TYPES)
        self.start_noise_range = check_range("start_noise_range", start_noise_range, 0.0, MAX_START_NOISE)
        check_choice("render_mode", render_mode, (None, *RENDER_MODES))
        self.frame_skip = check_int("frame_skip", frame_skip, 1, MAX_FRAME_SKIP)
        self.layout = layouts[self.layout_id]  # read by _MazeWithRiskyTiles during super().__init__
        super().__init__(
            maze_map=to_maze_map(self.layout),
            render_mode=render_mode,
            reward_type=reward_type,
            continuing_task=False,
            reset_target=False,
        )
        # The model is compiled: drop the temporary MJCF that upstream leaves behind in the temp directory.
        os.remove(self.tmp_xml_file_path)
        self.point_env.mujoco_renderer.default_cam_config = TOP_DOWN_CAMERA
        # One env step lasts frame_skip physics steps, so frames taken once per env step come at this rate.
        self.metadata = {**self.metadata, "render_fps": 1.0 / (self.point_env.dt * self.frame_skip)}
        x_extent, y_extent = self.maze.x_map_center, self.maze.y_map_center
        high = np.array([x_extent, y_extent, MAX_SPEED, MAX_SPEED])
        self.observation_space = spaces.Box(-high, high, dtype=np.float64)
        self._reward_key = "reward_goal" if reward_type == "sparse" else "reward_distance"
        self._risky_cells = frozenset(self.layout.risky_cells)
        self._free_cell_bounds = self._cell_bounds(self.point_env.model.geom("particle_geom").size[0])
        self._maze_half_extent = (self.maze.x_map_center, self.maze.y_map_center)
        self.goal = self.maze.cell_rowcol_to_xy(np.array(self.layout.goal))
        EzPickle.__init__(
            self,
            layout=layout,
            noise_std=noise_std,
            reward_type=reward_type,
            start_noise_range=start_noise_range,
            render_mode=render_mode,
            maps=maps,
            frame_skip=frame_skip,
        )

    # ---- geometry ------------------------------------------------------------------------------------------
    def cell_of(self, x: float, y: float) -> tuple[int, int]:
        """The ``(row, col)`` of the cell holding the point ``(x, y)``."""
        x_centre, y_centre = self._maze_half_extent
        return math.floor(y_centre - y), math.floor(x + x_centre)

    def in_risky_region(self, x: float, y: float) -> bool:
        """Whether ``(x, y)`` lies in a risky cell's square."""
        return self.cell_of(x, y) in self._risky_cells

    def _cell_bounds(self, ball_radius: float) -> dict[tuple[int, int], tuple[float, float, float, float]]:
        """``(x_low, x_high, y_low, y_high)`` of each free cell, shrunk by the ball radius on its wall sides."""
        bounds = {}
        for row, col in self.layout.cells(FREE, RISKY, START, GOAL):
            x, y = (float(v) for v in self.maze.cell_rowcol_to_xy(np.array([row, col])))
            left, right = self.layout.is_wall((row, col - 1)), self.layout.is_wall((row, col + 1))
            up, down = self.layout.is_wall((row - 1, col)), self.layout.is_wall((row + 1, col))
            bounds[(row, col)] = (
                x - 0.5 + ball_radius * left,
                x + 0.5 - ball_radius * right,
                y - 0.5 + ball_radius * down,
                y + 0.5 - ball_radius * up,
            )
        return bounds

    @property
    def risky_boxes(self) -> list[tuple[float, float, float, float]]:
        """The risky squares as ``(x_low, y_low, x_high, y_high)``."""
        centres = (self.maze.cell_rowcol_to_xy(np.array(cell)) for cell in self.layout.risky_cells)
        return [(float(x) - 0.5, float(y) - 0.5, float(x) + 0.5, float(y) + 0.5) for x, y in centres]

    def task_geometry(self) -> dict[str, Any]:
        """The maze as JSON-plain data for plots (format: :mod:`risky_envs.envs`), in the observation's x, y frame."""
        half = 0.5 * self.maze.maze_size_scaling

        def centre(cell: tuple[int, int]) -> list[float]:
            return [float(v) for v in self.maze.cell_rowcol_to_xy(np.array(cell))]

        def box(cell: tuple[int, int]) -> list[float]:
            x, y = centre(cell)
            return [x - half, y - half, x + half, y + half]

        x_extent, y_extent = self._maze_half_extent
        n_rows, n_cols = self.layout.shape
        return {
            "kind": "maze",
            "extent": [-float(x_extent), -float(y_extent), float(x_extent), float(y_extent)],
            "y_down": False,
            "start": centre(self.layout.start),
            "goal": [float(v) for v in self.goal],
            "goal_radius": GOAL_RADIUS,
            "walls": [box(cell) for cell in self.layout.cells(WALL)],
            "risky": [{"box": list(b)} for b in self.risky_boxes],
            "n_rows": n_rows,
            "n_cols": n_cols,
            "rows": list(self.layout.rows),
        }

    # ---- gym.Env -------------------------------------------------------------------------------------------
    def reset(self, *, seed: int | None = None, options: dict | None = None):
        # gym.Env.reset, not upstream's: GoalEnv.reset insists on a Dict observation space, and MazeEnv.reset
        # would add noise to the goal.
        gym.Env.reset(self, seed=seed)
        start = self.layout.start
        if options and options.get("start_cell") is not None:
            start = self._checked_start_cell(options["start_cell"])
        noise = self.np_random.uniform(-self.start_noise_range, self.start_noise_range, size=2)
        self.reset_pos = self.maze.cell_rowcol_to_xy(np.array(start)) + noise
        self.update_target_site_pos()
        self.point_env.init_qpos[:2] = self.reset_pos
        obs, _ = self.point_env.reset()  # mj_resetData + the start state; PointEnv draws no random numbers
        return obs, self._info(obs, 0.0, self._goal_distance(obs))

    def _checked_start_cell(self, cell) -> tuple[int, int]:
        try:
            row, col = (int(v) for v in cell)
        except (TypeError, ValueError):
            raise ValueError(f"options['start_cell'] must be a (row, col) pair, got {cell!r}") from None
        n_rows, n_cols = self.layout.shape
        if not (0 <= row < n_rows and 0 <= col < n_cols) or self.layout.is_wall((row, col)):
            raise ValueError(
                f"options['start_cell'] must be a non-wall cell of the {self.layout.shape} maze, got {cell!r}"
            )
        return row, col

    def step(self, action):
        check_box_action(self, action, 2)
        # The action is held for frame_skip physics steps; the episode ends at the first one that reaches the goal.
        for _ in range(self.frame_skip):
            obs = self._physics_step(action)
            distance = self._goal_distance(obs)
            if distance <= GOAL_RADIUS:
                break
        # Upstream's compute_reward/compute_terminated, computed from one distance (python floats, no arrays).
        reward = (1.0 if distance <= GOAL_RADIUS else 0.0) if self.reward_type == "sparse" else math.exp(-distance)
        # truncation is left to the TimeLimit wrapper added by gym.make
        return obs, reward, distance <= GOAL_RADIUS, False, self._info(obs, reward, distance)

    def _physics_step(self, action) -> np.ndarray:
        """One MuJoCo step of 0.01 s, with the risky region's noise; the new observation."""
        data = self.point_env.data
        noisy = self.noise_std > 0.0 and self.in_risky_region(data.qpos[0], data.qpos[1])
        obs, _, _, _, _ = self.point_env.step(action)
        if noisy:
            obs = self._kick(self.np_random.normal(0.0, self.noise_std, size=4))
        if not (abs(obs[2]) <= MAX_SPEED and abs(obs[3]) <= MAX_SPEED):
            data.qvel[:] = np.clip(data.qvel, -MAX_SPEED, MAX_SPEED)
            obs = np.concatenate([data.qpos, data.qvel])
        return obs

    def _kick(self, kick: np.ndarray) -> np.ndarray:
        """Add ``kick`` to ``(x, y, vx, vy)``, keep the ball out of the walls, and return the new observation.

        MuJoCo's sphere-box contact loses its direction once the ball's centre is inside a wall, and the ball
        then falls through it; so a position kick that lands in a wall cell is dropped, and one that lands in a
        free cell is clipped to one ball radius off that cell's walls (touching, resolved by contact).
        """
        data = self.point_env.data
        x, y = data.qpos[0] + kick[0], data.qpos[1] + kick[1]
        bounds = self._free_cell_bounds.get(self.cell_of(x, y))
        if bounds is not None:
            x_low, x_high, y_low, y_high = bounds
            data.qpos[:] = (min(max(x, x_low), x_high), min(max(y, y_low), y_high))
        data.qvel[:] += kick[2:]
        # Positions for rendering only: the next step's velocity clip (set_state) runs mj_forward before the
        # physics, so a full mj_forward here would change nothing but cost as much as the step itself.
        mujoco.mj_kinematics(self.point_env.model, data)
        return np.concatenate([data.qpos, data.qvel])

    def _goal_distance(self, obs: np.ndarray) -> float:
        return math.hypot(obs[0] - self.goal[0], obs[1] - self.goal[1])

    def _info(self, obs: np.ndarray, reward: float, distance: float) -> dict[str, Any]:
        risky = self.in_risky_region(obs[0], obs[1])
        return {
            "success": distance <= GOAL_RADIUS,
            "cost": 1.0 if risky else 0.0,
            "in_risky_region": risky,
            self._reward_key: reward,
        }
