"""Gridworld layouts shared by RiskyGridworld and RiskyPointMaze (Figures 1, 2 and 6 of the paper).

A layout is data: rows of characters, one per cell.

``#`` wall, ``.`` free, ``x`` free but risky, ``S`` start, ``G`` goal.

Each layout has a short path from ``S`` to ``G`` through the risky cells and a longer
path around them (the paper's risky and risk-averse behaviour). The figures of the paper
give no exact coordinates, so these maps follow their shape. Two map sets (:data:`MAP_SETS`):

- ``"v1"`` (:data:`LAYOUTS_V1`, used by ``RiskyGridworld-v1``, ``RiskyPointMaze-v1`` and ``-v2``): the short path
  crosses an open risky *area* (3 x 5, 4 x 3 and 3 x 4 cells) in which a random action leads to risky cells off the
  path, so the noise makes the risky policy's trajectories diverse, as in the paper's Figure 1; the safe path is a
  longer corridor that never enters it. Risky / safe path lengths: 8 / 14, 9 / 19, 9 / 17 steps.
- ``"v0"`` (:data:`LAYOUTS`, ``-v0`` envs and the ``*-v0`` datasets): the first maps, kept unchanged. Their risky
  region is a walled corridor of 3-4 cells (layouts 1 and 2), where a random action can only stay or step back, so
  the noise creates hardly any new states.
"""

from __future__ import annotations

from collections import deque
from dataclasses import dataclass

import numpy as np

WALL, FREE, RISKY, START, GOAL = "#", ".", "x", "S", "G"

# (d_row, d_col) of the four moves, in the Gridworld's action order: up, right, down, left.
MOVES: tuple[tuple[int, int], ...] = ((-1, 0), (0, 1), (1, 0), (0, -1))

_LAYOUT_TEXT = {
    1: """
#########
#.......#
#.#####.#
#.#...#G#
#.#.#.#x#
#S....xx#
#########
""",
    2: """
#########
#G......#
#.#####.#
#x#...#.#
#x#.#.#.#
#xx...#.#
##S.....#
#########
""",
    3: """
#########
#S......#
#.#.###.#
#.#xxx#.#
#.#xxx#.#
#.#.x...#
#####G###
#########
""",
}


_LAYOUT_TEXT_V1 = {
    1: """
###########
#.........#
#.#######.#
#.#xxxxx#.#
#S.xxxxx.G#
###xxxxx###
###########
""",
    2: """
###########
#G........#
#.#######.#
#xxx#####.#
#xxx#####.#
#xxx#####.#
#xxx#####.#
#...S.....#
###########
""",
    3: """
###########
#S........#
#.#######.#
#.#xxxx##.#
#..xxxx...#
###xxxx##.#
#####G....#
###########
""",
}


@dataclass(frozen=True)
class Layout:
    """A parsed layout. Cells are ``(row, col)`` with row 0 at the top."""

    rows: tuple[str, ...]

    @property
    def shape(self) -> tuple[int, int]:
        return len(self.rows), len(self.rows[0])

    def cells(self, *chars: str) -> list[tuple[int, int]]:
        return [(r, c) for r, row in enumerate(self.rows) for c, ch in enumerate(row) if ch in chars]

    @property
    def start(self) -> tuple[int, int]:
        return self.cells(START)[0]

    @property
    def goal(self) -> tuple[int, int]:
        return self.cells(GOAL)[0]

    @property
    def risky_cells(self) -> list[tuple[int, int]]:
        return self.cells(RISKY)

    def is_wall(self, cell: tuple[int, int]) -> bool:
        return self.rows[cell[0]][cell[1]] == WALL

    def is_risky(self, cell: tuple[int, int]) -> bool:
        return self.rows[cell[0]][cell[1]] == RISKY

    def distances_to_goal(self, avoid_risky: bool) -> np.ndarray:
        """Steps to the goal from every cell by breadth-first search (-1 where unreachable).

        With ``avoid_risky`` the search never enters a risky cell (but may start in one).
        """
        dist = np.full(self.shape, -1, dtype=np.int64)
        dist[self.goal] = 0
        queue = deque([self.goal])
        while queue:
            cell = queue.popleft()
            for d_row, d_col in MOVES:
                prev = (cell[0] + d_row, cell[1] + d_col)
                if self.is_wall(prev) or dist[prev] >= 0:
                    continue
                dist[prev] = dist[cell] + 1
                if not (avoid_risky and self.is_risky(prev)):
                    queue.append(prev)
        return dist

    def shortest_path(self, avoid_risky: bool, start: tuple[int, int] | None = None) -> list[tuple[int, int]]:
        """Cells from ``start`` (default: the layout's start) to the goal, both included.

        Ties are broken by the order of :data:`MOVES`, so the path is deterministic.
        """
        dist = self.distances_to_goal(avoid_risky)
        cell = self.start if start is None else start
        if dist[cell] < 0:
            raise ValueError(f"the goal cannot be reached from {cell} (avoid_risky={avoid_risky})")
        path = [cell]
        while cell != self.goal:
            cell = next(
                nxt
                for d_row, d_col in MOVES
                if dist[nxt := (cell[0] + d_row, cell[1] + d_col)] == dist[cell] - 1
                and not self.is_wall(nxt)
                and not (avoid_risky and self.is_risky(nxt) and nxt != self.goal)
            )
            path.append(cell)
        return path


def _parse(text: str) -> Layout:
    rows = tuple(line for line in text.strip().splitlines())
    widths = {len(r) for r in rows}
    if len(widths) != 1:
        raise ValueError(f"layout rows differ in width: {sorted(widths)}")
    layout = Layout(rows)
    if len(layout.cells(START)) != 1 or len(layout.cells(GOAL)) != 1:
        raise ValueError("a layout needs exactly one 'S' and one 'G'")
    return layout


LAYOUTS: dict[int, Layout] = {k: _parse(v) for k, v in _LAYOUT_TEXT.items()}
"""The ``"v0"`` maps (``RiskyGridworld-v0``, ``RiskyPointMaze-v0``)."""
LAYOUTS_V1: dict[int, Layout] = {k: _parse(v) for k, v in _LAYOUT_TEXT_V1.items()}
"""The ``"v1"`` maps (``RiskyGridworld-v1``, ``RiskyPointMaze-v1`` and ``-v2``): an open risky area on the short
path."""
MAP_SETS: dict[str, dict[int, Layout]] = {"v0": LAYOUTS, "v1": LAYOUTS_V1}
"""Map set name -> layouts; the envs take it as ``maps``."""
