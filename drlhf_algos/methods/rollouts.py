"""What a paper method records around evaluation: the evaluated paths and the learned reward map."""

from __future__ import annotations

import gymnasium as gym
import numpy as np

from drlhf_algos.benchmark.api import RewardMap
from drlhf_algos.preferences import PreferenceData


def task_geometry(env: gym.Env) -> dict | None:
    """The env's ``task_geometry()`` (walls, risky regions, start, goal) when it offers one, else None."""
    geometry = getattr(env.unwrapped, "task_geometry", None)
    return geometry() if callable(geometry) else None


def _position(obs: np.ndarray, geometry: dict | None) -> list[float]:
    if geometry is not None and geometry.get("kind") == "grid":
        row, col = divmod(int(np.argmax(obs)), int(geometry["n_cols"]))
        return [col + 0.5, row + 0.5]
    return [float(obs[0]), float(obs[1])]


class PathRecorder:
    """An ``on_step`` hook for :func:`drlhf_algos.evaluate` keeping the (x, y) path of the first ``n`` episodes
    (cell centres on grids, the first two observation dims elsewhere) and where every episode ended."""

    def __init__(self, n: int, geometry: dict | None):
        self.paths: list[list[list[float]]] = [[] for _ in range(n)]
        self.ends: dict[int, list[float]] = {}
        self.geometry = geometry

    def __call__(self, episode: int, obs, info: dict) -> None:
        position = _position(np.asarray(obs), self.geometry)
        self.ends[episode] = position
        if episode < len(self.paths):
            self.paths[episode].append(position)

    def failed_ends(self, successes) -> list[list[float]] | None:
        """Where the episodes that did not reach the goal ended, in episode order; None where the env reports no
        success."""
        if successes is None:
            return None
        return [self.ends[e] for e in sorted(self.ends) if not successes[e]]


def reward_map(data: PreferenceData, mean: np.ndarray, std: np.ndarray) -> RewardMap | None:
    """Learned reward per discrete state (one-hot observations), or None for continuous observations.

    Per state: the mean of the per-step means over the transitions from it, and the model's own spread there,
    ``sqrt(mean(std^2))``. The spread of the means across those transitions (different actions and contexts) is
    left out on purpose, so a point model shows no spread and the map shows only what the model is unsure of.
    """
    obs = data.observations
    if not (np.isin(obs, (0.0, 1.0)).all() and (obs.sum(1) == 1).all()):
        return None
    states = obs.argmax(1)
    unique, inverse = np.unique(states, return_inverse=True)
    count = np.bincount(inverse)
    mu = np.bincount(inverse, mean) / count
    variance = np.bincount(inverse, std.astype(np.float64) ** 2) / count
    return RewardMap(unique.tolist(), mu.tolist(), np.sqrt(variance).tolist(), count.tolist())
