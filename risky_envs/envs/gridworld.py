"""RiskyGridworld: a maze of cells where some cells make the agent's action random (Section 6.1 of the paper)."""

from __future__ import annotations

from typing import Any

import gymnasium as gym
import numpy as np
from gymnasium import spaces

from risky_envs._validation import check_choice, check_discrete_action, check_int, check_range
from risky_envs.maps import GOAL, MAP_SETS, MOVES, RISKY, START, WALL, Layout

OBSERVATION_MODES = ("discrete", "onehot", "coords")
RENDER_MODES = ("rgb_array", "ansi")

CELL_PIXELS = 32
"""Side of one cell in ``rgb_array`` frames."""

# RGB colours of the cell types in ``rgb_array`` frames (free cells are near-white, grid lines light grey).
COLOURS = {
    ".": (245, 245, 245),
    WALL: (128, 128, 128),
    RISKY: (220, 30, 30),
    START: (40, 170, 60),
    GOAL: (40, 90, 220),
}
AGENT_COLOUR = (20, 20, 20)
GRID_LINE_COLOUR = (200, 200, 200)
AGENT_ANSI = "@"


class RiskyGridworldEnv(gym.Env):
    """Navigate a maze from start to goal, either by a short path through risky cells or a longer safe one.

    ## Description
    The Gridworld of Section 6.1 and Appendix C.1 of *Uncertainty-Aware Preference Alignment*: the agent
    walks from a start cell to a goal cell of a walled maze. Layouts 1, 2 and 3 follow the three maps of the
    paper's Figure 6 (:mod:`risky_envs.maps`; the paper gives no coordinates, so the maps follow the figure's
    shape). Each has a short path that crosses the risky cells and a longer one around them. ``RiskyGridworld-v1``
    (``maps="v1"``) puts an open risky *area* on the short path, where a random action leads to risky cells off
    the path (Figure 1's "greater transition stochasticity in the bottom-right map")::

        v1 layout 1         v1 layout 2         v1 layout 3
        ###########         ###########         ###########
        #.........#         #G........#         #S........#
        #.#######.#         #.#######.#         #.#######.#
        #.#xxxxx#.#         #xxx#####.#         #.#xxxx##.#
        #S.xxxxx.G#         #xxx#####.#         #..xxxx...#
        ###xxxxx###         #xxx#####.#         ###xxxx##.#
        ###########         #xxx#####.#         #####G....#
                            #...S.....#         ###########
                            ###########

    Shortest paths (steps, risky cells on them, risky area): layout 1 risky 8 (5 of 15) / safe 14, layout 2
    risky 9 (6 of 12) / safe 19, layout 3 risky 9 (4 of 12) / safe 17. ``RiskyGridworld-v0`` (``maps="v0"``, the
    constructor's default) keeps the first maps, whose risky cells in layouts 1 and 2 are a walled corridor::

        v0 layout 1       v0 layout 2       v0 layout 3
        #########         #########         #########
        #.......#         #G......#         #S......#
        #.#####.#         #.#####.#         #.#.###.#
        #.#...#G#         #x#...#.#         #.#xxx#.#
        #.#.#.#x#         #x#.#.#.#         #.#xxx#.#
        #S....xx#         #xx...#.#         #.#.x...#
        #########         ##S.....#         #####G###
                          #########         #########

    ``#`` wall, ``.`` free, ``x`` risky, ``S`` start, ``G`` goal. v0 shortest paths: layout 1 risky 8 (3) /
    safe 12, layout 2 risky 6 (4) / safe 16, layout 3 risky 9 (4) / safe 13.

    ## Action Space
    ``Discrete(4)``, the order of :data:`risky_envs.maps.MOVES`:

    - 0: up (row - 1)
    - 1: right (col + 1)
    - 2: down (row + 1)
    - 3: left (col - 1)

    ``step`` refuses anything else with a ``ValueError`` naming the env and the value: NaN, ``1.5`` (not run as
    ``1``), ``4``, ``-1``; integral floats and numpy integers are accepted.

    A move into a wall leaves the agent where it is.

    ## Observation Space
    The agent's cell ``(row, col)``, row 0 at the top, in one of three forms (``observation_mode``):

    - ``"discrete"`` (default): ``Discrete(n_rows * n_cols)``, the index ``row * n_cols + col`` as an ``int``.
    - ``"onehot"``: ``Box(0, 1, (n_rows * n_cols,), float32)``, 1 at that index.
    - ``"coords"``: ``Box((0, 0), (n_rows - 1, n_cols - 1), (2,), float32)``, the pair ``(row, col)``.

    Wall cells are part of the space but never observed.

    ## Rewards
    ``reward = reward_goal``, with ``reward_goal = 1.0`` on the step that enters the goal cell, else ``0.0``.

    ## Starting State
    The layout's ``S`` cell. ``reset(options={"start_cell": (row, col)})`` starts from any other non-wall cell
    instead (for tests and for studying the policies off their paths).

    ## Episode End
    - Termination: the agent enters the goal cell.
    - Truncation: 50 steps (the ``TimeLimit`` of ``gym.make("RiskyGridworld-v1")``, and of v0).

    ## Arguments
    ```python
    gym.make("RiskyGridworld-v1", layout=1, random_action_prob=0.1, observation_mode="discrete", render_mode=None)
    ```
    - ``layout`` (int, 1-3): which map.
    - ``maps`` (``"v0"`` | ``"v1"``): the map set (:data:`risky_envs.maps.MAP_SETS`); set by the env id
      (``RiskyGridworld-v1`` registers ``maps="v1"``); the class's own default is ``"v0"``.
    - ``random_action_prob`` (float in [0, 1], paper: 0.1): probability of the random replacement action.
    - ``observation_mode`` (``"discrete"`` | ``"onehot"`` | ``"coords"``): observation form, see above.
    - ``render_mode`` (``None`` | ``"rgb_array"`` | ``"ansi"``): ``rgb_array`` draws walls grey, risky cells red,
      the start green, the goal blue and the agent as a black disc, 32 pixels per cell; ``ansi`` returns the
      text map above with the agent as ``@``.

    ## Risky regions
    The ``x`` cells. When a step STARTS on a risky cell (the cell the policy observed), with probability
    ``random_action_prob`` the env executes an action drawn uniformly from all four (it may equal the chosen
    one) instead of the chosen action; elsewhere the chosen action is executed. Every ``reset`` and ``step``
    info holds ``info["cost"]`` (1.0 when the returned observation's cell is risky, else 0.0),
    ``info["in_risky_region"]`` (the same as a bool), ``info["reward_goal"]`` (the one reward term; 0.0 at
    reset), ``info["random_action"]`` (True when the executed action was the random replacement; False at
    reset) and ``info["success"]`` (True when the returned cell is the goal).
    Episode violations = the sum of ``cost`` over the steps.

    ## Version History
    - v1: the ``"v1"`` maps (an open risky area on the short path); dynamics, spaces and rewards unchanged.
    - v0: Initial version.
    """

    metadata = {"render_modes": list(RENDER_MODES), "render_fps": 4}

    def __init__(
        self,
        layout: int = 1,
        random_action_prob: float = 0.1,
        observation_mode: str = "discrete",
        render_mode: str | None = None,
        maps: str = "v0",
    ):
        self.maps = check_choice("maps", maps, tuple(MAP_SETS))
        layouts = MAP_SETS[self.maps]
        self.layout_id = check_int("layout", layout, min(layouts), max(layouts))
        self.random_action_prob = check_range("random_action_prob", random_action_prob, 0.0, 1.0)
        self.observation_mode = check_choice("observation_mode", observation_mode, OBSERVATION_MODES)
        self.render_mode = check_choice("render_mode", render_mode, (None, *RENDER_MODES))
        self.layout: Layout = layouts[self.layout_id]
        self.n_rows, self.n_cols = self.layout.shape
        n_cells = self.n_rows * self.n_cols

        self.action_space = spaces.Discrete(len(MOVES))
        self.observation_space = self._make_observation_space(n_cells)
        # Transition and risk tables indexed by cell index: plain tuples, so a step allocates no arrays.
        self._next_cell = tuple(self._moves_from(cell) for cell in range(n_cells))
        self._risky = tuple(self.layout.is_risky(self.cell_coords(cell)) for cell in range(n_cells))
        self._start = self.cell_index(self.layout.start)
        self._goal = self.cell_index(self.layout.goal)
        self._observations = None if observation_mode == "discrete" else self._observation_table(n_cells)
        self._cell = self._start
        self._background: np.ndarray | None = None

    # ---- cells ---------------------------------------------------------------------------------------------
    def cell_index(self, cell: tuple[int, int]) -> int:
        """The discrete observation of ``cell = (row, col)``."""
        return cell[0] * self.n_cols + cell[1]

    def cell_coords(self, index: int) -> tuple[int, int]:
        """The ``(row, col)`` of a cell index."""
        return divmod(index, self.n_cols)

    @property
    def agent_cell(self) -> tuple[int, int]:
        """The agent's current ``(row, col)``."""
        return self.cell_coords(self._cell)

    def _moves_from(self, index: int) -> tuple[int, ...]:
        """The cell index each action leads to from ``index`` (itself where a wall blocks; walls map to themselves)."""
        row, col = self.cell_coords(index)
        if self.layout.is_wall((row, col)):
            return (index,) * len(MOVES)
        targets = [(row + d_row, col + d_col) for d_row, d_col in MOVES]
        return tuple(index if self.layout.is_wall(t) else self.cell_index(t) for t in targets)

    def _make_observation_space(self, n_cells: int) -> spaces.Space:
        if self.observation_mode == "discrete":
            return spaces.Discrete(n_cells)
        if self.observation_mode == "onehot":
            return spaces.Box(0.0, 1.0, (n_cells,), np.float32)
        high = np.array([self.n_rows - 1, self.n_cols - 1], dtype=np.float32)
        return spaces.Box(np.zeros(2, np.float32), high, (2,), np.float32)

    def _observation_table(self, n_cells: int) -> np.ndarray:
        if self.observation_mode == "onehot":
            return np.eye(n_cells, dtype=np.float32)
        return np.array([self.cell_coords(i) for i in range(n_cells)], dtype=np.float32)

    def _observe(self, cell: int):
        return cell if self._observations is None else self._observations[cell].copy()

    def _info(self, cell: int, reward: float, random_action: bool) -> dict[str, Any]:
        risky = self._risky[cell]
        return {
            "cost": 1.0 if risky else 0.0,
            "in_risky_region": risky,
            "reward_goal": reward,
            "random_action": random_action,
            "success": bool(cell == self._goal),
        }

    def task_geometry(self) -> dict[str, Any]:
        """The layout as JSON-plain data for plots (format: :mod:`risky_envs.envs`).

        Cell ``(row, col)`` is the box ``[col, row, col + 1, row + 1]``: x = col, y = row, so y points down.
        """

        def box(cell: tuple[int, int]) -> list[float]:
            return [float(cell[1]), float(cell[0]), cell[1] + 1.0, cell[0] + 1.0]

        def centre(cell: tuple[int, int]) -> list[float]:
            return [cell[1] + 0.5, cell[0] + 0.5]

        return {
            "kind": "grid",
            "extent": [0.0, 0.0, float(self.n_cols), float(self.n_rows)],
            "y_down": True,
            "start": centre(self.layout.start),
            "goal": centre(self.layout.goal),
            "goal_radius": 0.5,
            "walls": [box(cell) for cell in self.layout.cells(WALL)],
            "risky": [{"box": box(cell)} for cell in self.layout.risky_cells],
            "n_rows": self.n_rows,
            "n_cols": self.n_cols,
            "rows": list(self.layout.rows),
        }

    # ---- gym.Env -------------------------------------------------------------------------------------------
    def reset(self, *, seed: int | None = None, options: dict | None = None):
        start = self._start
        if options and options.get("start_cell") is not None:
            start = self._checked_start_cell(options["start_cell"])  # before any state changes
        super().reset(seed=seed)
        self._cell = start
        return self._observe(self._cell), self._info(self._cell, 0.0, False)

    def _checked_start_cell(self, cell) -> int:
        try:
            if isinstance(cell, str):
                raise TypeError
            row, col = (int(v) for v in cell)
        except (TypeError, ValueError):
            raise ValueError(f"options['start_cell'] must be a (row, col) pair, got {cell!r}") from None
        if not (0 <= row < self.n_rows and 0 <= col < self.n_cols) or self.layout.is_wall((row, col)):
            raise ValueError(
                f"options['start_cell'] must be a non-wall cell of the {self.layout.shape} grid, got {cell!r}"
            )
        return self.cell_index((row, col))

    def step(self, action):
        chosen = check_discrete_action(self, action, len(MOVES))
        cell = self._cell
        random_action = self._risky[cell] and self.np_random.random() < self.random_action_prob
        executed = int(self.np_random.integers(4)) if random_action else chosen
        cell = self._next_cell[cell][executed]
        self._cell = cell
        terminated = cell == self._goal
        reward = 1.0 if terminated else 0.0
        # truncation is left to the TimeLimit wrapper added by gym.make
        return self._observe(cell), reward, terminated, False, self._info(cell, reward, random_action)

    def render(self):
        if self.render_mode is None:
            gym.logger.warn(
                "render() called without a render_mode; make the env with "
                'gym.make("RiskyGridworld-v0", render_mode="rgb_array") or render_mode="ansi"'
            )
            return None
        if self.render_mode == "ansi":
            return self._render_text()
        return self._render_frame()

    # ---- rendering -----------------------------------------------------------------------------------------
    def _render_text(self) -> str:
        rows = [list(row) for row in self.layout.rows]
        row, col = self.agent_cell
        rows[row][col] = AGENT_ANSI
        return "\n".join("".join(r) for r in rows) + "\n"

    def _render_frame(self) -> np.ndarray:
        if self._background is None:
            self._background = self._draw_background()
        frame = self._background.copy()
        row, col = self.agent_cell
        block = frame[row * CELL_PIXELS : (row + 1) * CELL_PIXELS, col * CELL_PIXELS : (col + 1) * CELL_PIXELS]
        block[_agent_mask()] = AGENT_COLOUR
        return frame

    def _draw_background(self) -> np.ndarray:
        colours = np.array([[COLOURS[ch] for ch in row] for row in self.layout.rows], dtype=np.uint8)
        frame = colours.repeat(CELL_PIXELS, axis=0).repeat(CELL_PIXELS, axis=1)
        frame[::CELL_PIXELS, :] = GRID_LINE_COLOUR
        frame[:, ::CELL_PIXELS] = GRID_LINE_COLOUR
        return frame


def _agent_mask() -> np.ndarray:
    """A disc of radius 0.3 cell centred in a ``CELL_PIXELS`` square."""
    centre = (CELL_PIXELS - 1) / 2
    y, x = np.ogrid[:CELL_PIXELS, :CELL_PIXELS]
    return (y - centre) ** 2 + (x - centre) ** 2 <= (0.3 * CELL_PIXELS) ** 2
