"""Deterministic shortest-path behaviour policies for RiskyGridworld (the paper's pi_2 risky and pi_1 risk-averse)."""

from __future__ import annotations

from typing import Any

import numpy as np

from risky_envs.envs.gridworld import RiskyGridworldEnv
from risky_envs.maps import MOVES


class GridPathPolicy:
    """Follow a shortest path to the goal from whatever cell the agent is in.

    ``risky=True`` takes the shortest path, which crosses the risky cells. ``risky=False`` takes the
    shortest path that enters no risky cell (:meth:`Layout.shortest_path` with ``avoid_risky=True``); from a
    risky cell whose every way out crosses more risky cells (never reached from the start, since this policy
    never enters the region and noise acts only inside it) it falls back to the plain shortest path.
    Ties are broken by the action order, as in :mod:`risky_envs.maps`, so the policy is deterministic and
    ``seed`` is accepted only for the common behaviour-policy signature.

    ``predict`` takes one observation or a batch (leading axis) in any ``observation_mode`` of the env.
    """

    def __init__(self, env: RiskyGridworldEnv, risky: bool, seed: int | None = None):
        env = getattr(env, "unwrapped", env)
        if not isinstance(env, RiskyGridworldEnv):
            raise ValueError(f"env must be a RiskyGridworldEnv, got {type(env).__name__}")
        self.risky = bool(risky)
        self.observation_mode = env.observation_mode
        self.n_cols = env.n_cols
        self.observation_space = env.observation_space
        self._actions = _action_table(env, avoid_risky=not self.risky)  # (n_cells,) int64

    def reset(self) -> None:
        """Nothing to reset: the policy is a function of the current cell."""

    def predict(
        self, observation: Any, state: Any = None, episode_start: Any = None, deterministic: bool = True
    ) -> tuple[np.ndarray, None]:
        """Return ``(action, None)``: an ``np.int64`` for one observation, an ``(B,)`` array for a batch."""
        cells = self._cells(observation)
        return self._actions[cells], None

    def _cells(self, observation: Any) -> np.ndarray | np.intp:
        """Cell indices of one observation (a scalar) or a batch (shape ``(B,)``)."""
        obs = np.asarray(observation)
        single_ndim = len(self.observation_space.shape)
        if obs.ndim not in (single_ndim, single_ndim + 1):
            raise ValueError(
                f"observation must have shape {self.observation_space.shape} or (B, *{self.observation_space.shape}), "
                f"got {obs.shape}"
            )
        if self.observation_mode == "discrete":
            return obs.astype(np.intp)
        if self.observation_mode == "onehot":
            return obs.argmax(axis=-1)
        rows_cols = np.rint(obs).astype(np.intp)  # (..., 2)
        return rows_cols[..., 0] * self.n_cols + rows_cols[..., 1]


def _action_table(env: RiskyGridworldEnv, avoid_risky: bool) -> np.ndarray:
    """The first action of the chosen shortest path from every cell (0 on walls and at the goal)."""
    layout = env.layout
    actions = np.zeros(env.n_rows * env.n_cols, dtype=np.int64)
    for cell in np.ndindex(layout.shape):
        if layout.is_wall(cell) or cell == layout.goal:
            continue
        try:
            path = layout.shortest_path(avoid_risky, start=cell)
        except ValueError:  # no risk-free way out of this risky cell
            path = layout.shortest_path(False, start=cell)
        step = (path[1][0] - cell[0], path[1][1] - cell[1])
        actions[env.cell_index(cell)] = MOVES.index(step)
    return actions
