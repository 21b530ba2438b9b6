"""Gridworld layouts shared by RiskyGridworld and RiskyPointMaze (Figure 6 of the paper).

A layout is data: rows of characters, one per cell.

``#`` wall, ``.`` free, ``x`` free but risky, ``S`` start, ``G`` goal.

Each layout has a short path from ``S`` to ``G`` through the risky cells and a longer
path around them (the paper's risky and risk-averse behaviour). The figures of the paper
give no exact coordinates, so these maps follow their shape: the risky path is shorter by
4, 10 and 4 steps in layouts 1, 2 and 3.
"""

from __future__ import annotations

from dataclasses import dataclass

WALL, FREE, RISKY, START, GOAL = "#", ".", "x", "S", "G"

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
