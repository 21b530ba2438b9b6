"""Risky environments, one class per module.

## Task geometry
Every env has ``env.unwrapped.task_geometry() -> dict``: the task's layout as JSON-plain data, so that a results
folder can carry it and plots need no env (``drlhf report`` draws trajectories and reward maps over it). Keys:

- ``"kind"``: ``"grid"`` (RiskyGridworld), ``"maze"`` (RiskyPointMaze) or ``"plane"`` (RiskySwimmer, RiskyAnt).
- ``"extent"``: ``[x_low, y_low, x_high, y_high]``, the area worth drawing.
- ``"y_down"``: True when y grows downwards on screen (the grid's rows), False for the usual upward y.
- ``"start"``, ``"goal"``: ``[x, y]``; ``"goal_radius"``: distance from ``goal`` that counts as reached
  (grid: 0.5, the goal cell's half-width).
- ``"walls"``: axis-aligned boxes ``[x_low, y_low, x_high, y_high]`` (empty on the plane).
- ``"risky"``: regions, each ``{"box": [x_low, y_low, x_high, y_high]}`` or ``{"circle": [cx, cy, r]}``; a point
  is risky when it lies in one (the env's ``info["cost"]`` is 1.0 there).
- grid and maze only: ``"n_rows"``, ``"n_cols"`` and ``"rows"`` (the layout strings of :mod:`risky_envs.maps`).

Coordinates are those of the observations: PointMaze, Swimmer and Ant use the agent's x, y (PointMaze's cell
``(row, col)`` is the unit box centred at ``x = col + 0.5 - n_cols / 2``, ``y = n_rows / 2 - row - 0.5``). The
Gridworld, whose observation is a cell, puts cell ``(row, col)`` at the box ``[col, row, col + 1, row + 1]`` (x =
col, y = row, so ``y_down``); a trajectory point of a Gridworld episode is the cell centre ``[col + 0.5, row + 0.5]``
and the discrete state of the cell is ``row * n_cols + col``.
"""
