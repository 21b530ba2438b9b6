"""What a method needs around the learners at evaluation time: learned rewards online, paths, reward maps."""

from __future__ import annotations

import gymnasium as gym
import numpy as np
import torch

from drlhf_algos.preferences import PreferenceData


class OnlineRewardFn:
    """A learned reward model's per-step mean, step by step along one episode.

    Transformers see the same context as in relabelling: windows of ``context_length`` steps starting at
    multiples of it (stride = length), so step t is scored with steps ``(t // T) * T .. t`` as context. Call
    :meth:`reset` at each episode start.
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


class ResettingPolicy:
    """A policy plus an :class:`OnlineRewardFn` reset together at each episode start (for ``evaluate``)."""

    def __init__(self, policy, reward_fn: OnlineRewardFn):
        self.policy, self.reward_fn = policy, reward_fn

    def reset(self) -> None:
        self.reward_fn.reset()
        self.policy.reset()

    def predict(self, observation, state=None, episode_start=None, deterministic=True):
        return self.policy.predict(observation, state, episode_start, deterministic)

    def observe_reward(self, reward) -> None:
        self.policy.observe_reward(reward)


def make_env(env_id: str, env_kwargs: dict) -> gym.Env:
    """The evaluation env with flat observations, as the datasets store them (Discrete cells one-hot)."""
    return gym.wrappers.FlattenObservation(gym.make(env_id, **env_kwargs))


def task_geometry(env: gym.Env) -> dict | None:
    """The env's ``task_geometry()`` (walls, risky regions, start, goal) when it offers one, else None."""
    geometry = getattr(env.unwrapped, "task_geometry", None)
    return geometry() if callable(geometry) else None


def _position(obs: np.ndarray, geometry: dict | None) -> list[float]:
    if geometry is not None and geometry.get("kind") == "grid":
        row, col = divmod(int(np.argmax(obs)), int(geometry["n_cols"]))
        return [col + 0.5, row + 0.5]
    return [float(obs[0]), float(obs[1])]


def record_paths(policy, env_id: str, env_kwargs: dict, n_episodes: int, seed: int) -> list[list[list[float]]]:
    """(x, y) paths of ``n_episodes`` greedy episodes (cell centres on grids, the first two obs dims elsewhere)."""
    env = make_env(env_id, env_kwargs)
    geometry = task_geometry(env)
    paths = []
    try:
        for episode in range(n_episodes):
            torch.manual_seed(seed + episode)
            if hasattr(policy, "reset"):
                policy.reset()
            obs, _ = env.reset(seed=seed + episode)
            path, start, done = [_position(obs, geometry)], True, False
            while not done:
                action, _ = policy.predict(obs, episode_start=np.array([start]), deterministic=True)
                obs, reward, terminated, truncated, _ = env.step(action)
                if hasattr(policy, "observe_reward"):
                    policy.observe_reward(reward)
                path.append(_position(obs, geometry))
                start, done = False, terminated or truncated
            paths.append(path)
    finally:
        env.close()
    return paths


def reward_map(data: PreferenceData, mean: np.ndarray, std: np.ndarray) -> dict | None:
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
    return {
        "state": unique.tolist(),
        "mean": mu.tolist(),
        "std": np.sqrt(variance).tolist(),
        "count": count.tolist(),
    }
