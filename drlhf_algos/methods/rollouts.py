"""What a paper method needs around the learners at evaluation time: learned rewards online, paths, reward maps."""

from __future__ import annotations

import gymnasium as gym
import numpy as np
import torch

from drlhf_algos.benchmark.api import RewardMap
from drlhf_algos.preferences import PreferenceData


class OnlineRewardFn:
    """A learned reward model's per-step mean, step by step along one episode.

    Transformers see the same context as in relabelling: windows of ``context_length`` steps starting at
    multiples of it (stride = length), so step t is scored with steps ``(t // T) * T .. t`` as context. Call
    :meth:`reset` at each episode start (:class:`~drlhf_algos.offline.StaticCVaRPolicy` does, for its ``reward_fn``).
    """

    def __init__(self, model, num_actions: int | None):
        self.model, self.num_actions = model.eval(), num_actions
        self.reset()

    def reset(self) -> None:
        self._obs: list[np.ndarray] = []
        self._actions: list[np.ndarray] = []

    def _action_row(self, action) -> np.ndarray:
        if self.num_actions is None:
            return np.asarray(action, dtype=np.float32).reshape(-1)
        row = np.zeros(self.num_actions, dtype=np.float32)
        row[int(np.asarray(action).reshape(-1)[0])] = 1.0
        return row

    @torch.no_grad()
    def __call__(self, observations: np.ndarray, actions: np.ndarray) -> np.ndarray:
        """Reward of the step just taken in each env; this class tracks one env, so batches must have size 1."""
        observations = np.asarray(observations, dtype=np.float32).reshape(1, -1)
        self._obs.append(observations[0])
        self._actions.append(self._action_row(actions))
        length = self.model.context_length or 1
        begin = (len(self._obs) - 1) // length * length
        obs = torch.from_numpy(np.stack(self._obs[begin:]))[None]  # (1, t, obs_dim)
        act = torch.from_numpy(np.stack(self._actions[begin:]))[None]  # (1, t, act_dim)
        mean, _ = self.model.predict(obs, act)
        return mean[:, -1].double().numpy()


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
    (cell centres on grids, the first two observation dims elsewhere): the paths are of evaluated episodes."""

    def __init__(self, n: int, geometry: dict | None):
        self.paths: list[list[list[float]]] = [[] for _ in range(n)]
        self.geometry = geometry

    def __call__(self, episode: int, obs, info: dict) -> None:
        if episode < len(self.paths):
            self.paths[episode].append(_position(np.asarray(obs), self.geometry))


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
