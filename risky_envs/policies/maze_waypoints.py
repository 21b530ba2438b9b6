"""Waypoint controller for RiskyPointMaze: follow the grid's shortest path, through or around the risky cells."""

from __future__ import annotations

import math

import numpy as np

from risky_envs.maps import FREE, GOAL, RISKY, START

# A plan entry per cell: the next waypoint (x, y) and the straight path length (m) from it to the next turn.
Plan = dict[tuple[int, int], tuple[float, float, float]]


class MazeWaypointPolicy:
    """Deterministic behaviour policy for ``RiskyPointMaze-v0`` (Procedure 3.1, Appendix B.2 of the paper).

    The ``risky`` variant follows the shortest grid path (:meth:`risky_envs.maps.Layout.shortest_path`), which
    crosses the risky cells; the risk-averse one the shortest path that avoids them. Every step re-plans from
    the cell the ball is in, so a kick from the noise into another cell never strands it (the paths from all
    cells are computed once, at construction: the same plans, without a search per step). From a cell with no
    risk-free way to the goal (e.g. a free pocket between risky cells) the averse variant takes the shortest one.

    Control: aim at the centre of the next cell of the path with a speed that lets the ball brake to rest at the
    next turn (``sqrt(2 * braking * distance to the turn)``, at most ``max_speed``), and push with a force
    proportional to the velocity error (``gain``), clipped to the action space. The force is what
    gymnasium-robotics' point ball takes: ``action * 100 N`` on a 4.2 kg ball.

    Args:
        env: the (unwrapped) :class:`~risky_envs.envs.point_maze.RiskyPointMazeEnv` that supplies the layout.
        risky: the risky (True) or the risk-averse (False) path.
        seed: unused (the policy is deterministic); accepted for the common policy signature.
        max_speed: cruising speed, m/s (upstream clips the ball's velocity to 5).
        braking: deceleration planned for before turns, m/s^2 (the ball can do about 24).
        gain: action per m/s of velocity error.
    """

    def __init__(
        self,
        env,
        risky: bool,
        seed: int | None = None,
        max_speed: float = 4.0,
        braking: float = 6.0,
        gain: float = 1.0,
    ):
        self.env = env
        self.risky = bool(risky)
        self.max_speed, self.braking, self.gain = float(max_speed), float(braking), float(gain)
        self._plan = self._make_plan()
        self._cell = env.layout.start

    def _make_plan(self) -> Plan:
        layout, plan = self.env.layout, {}
        for cell in layout.cells(FREE, RISKY, START, GOAL):
            try:
                path = layout.shortest_path(avoid_risky=not self.risky, start=cell)
            except ValueError:  # no risk-free way from this cell
                path = layout.shortest_path(avoid_risky=False, start=cell)
            plan[cell] = (*self._centre(path[min(1, len(path) - 1)]), float(_straight_run(path)))
        return plan

    def _centre(self, cell: tuple[int, int]) -> tuple[float, float]:
        x, y = self.env.maze.cell_rowcol_to_xy(np.array(cell))
        return float(x), float(y)

    def reset(self) -> None:
        """Forget the last cell (the policy is otherwise stateless)."""
        self._cell = self.env.layout.start

    def predict(self, observation, state=None, episode_start=None, deterministic: bool = True):
        """SB3-style: the action for an ``(x, y, vx, vy)`` observation (or a batch of them), and ``None``."""
        obs = np.asarray(observation, dtype=np.float64)
        if obs.ndim == 2:
            return np.stack([self._act(row) for row in obs]), None
        return self._act(obs), None

    def _act(self, obs: np.ndarray) -> np.ndarray:
        x, y, vx, vy = (float(v) for v in obs)
        cell = self.env.cell_of(x, y)
        if cell in self._plan:  # else the ball's centre touches a wall cell: keep the last plan
            self._cell = cell
        target_x, target_y, run = self._plan[self._cell]
        dx, dy = target_x - x, target_y - y
        distance = math.hypot(dx, dy)
        if distance < 1e-9:
            return np.zeros(2, dtype=np.float32)
        speed = min(self.max_speed, math.sqrt(2.0 * self.braking * (distance + run)))
        ax = self.gain * (speed * dx / distance - vx)
        ay = self.gain * (speed * dy / distance - vy)
        return np.clip(np.array([ax, ay], dtype=np.float32), -1.0, 1.0)


def _straight_run(path: list[tuple[int, int]]) -> int:
    """Cells from ``path[1]`` to the first turn (or the end) after it: how far the ball may go before braking."""
    run = 0
    for k in range(2, len(path)):
        before = (path[k - 1][0] - path[k - 2][0], path[k - 1][1] - path[k - 2][1])
        after = (path[k][0] - path[k - 1][0], path[k][1] - path[k - 1][1])
        if after != before:
            break
        run += 1
    return run
