"""Roll out a behaviour policy and record each episode as a Minari ``EpisodeBuffer`` (Procedure 3.1).

We build the buffers ourselves instead of using Minari's ``DataCollector``: it needs jax and copies every step
through tree maps. An episode holds T+1 observations and T+1 infos (reset included), T actions, rewards,
terminations and truncations. Minari needs the same info keys and shapes at every step: a step whose info keys
differ from the reset's raises an error naming the step and the keys.
"""

from __future__ import annotations

from dataclasses import dataclass
from typing import Any

import gymnasium as gym
import numpy as np


@dataclass(frozen=True)
class Episode:
    """One collected episode, arrays stacked over time."""

    seed: int
    observations: Any  # (T+1, *obs_shape), or a dict / tuple of such arrays for Dict / Tuple spaces
    actions: Any  # (T, *act_shape)
    rewards: np.ndarray  # (T,) float64
    terminations: np.ndarray  # (T,) bool
    truncations: np.ndarray  # (T,) bool
    infos: dict  # key -> (T+1, ...) array; infos[k][0] is the reset info

    def __len__(self) -> int:
        return len(self.rewards)

    def to_buffer(self, episode_id: int):
        """Minari ``EpisodeBuffer`` with id ``episode_id``."""
        from minari.data_collector import EpisodeBuffer

        return EpisodeBuffer(
            id=episode_id,
            seed=self.seed,
            observations=self.observations,
            actions=self.actions,
            rewards=self.rewards,
            terminations=self.terminations,
            truncations=self.truncations,
            infos=self.infos,
        )


def stack(space: gym.Space, items: list) -> Any:
    """Stack per-step values of ``space`` along a new first axis, keeping Dict / Tuple structure."""
    if isinstance(space, gym.spaces.Dict):
        return {key: stack(sub, [item[key] for item in items]) for key, sub in space.spaces.items()}
    if isinstance(space, gym.spaces.Tuple):
        return tuple(stack(sub, [item[i] for item in items]) for i, sub in enumerate(space.spaces))
    return np.asarray(items, dtype=space.dtype)


def _stack_infos(infos: list[dict]) -> dict:
    keys = list(infos[0])
    for t, info in enumerate(infos):
        if set(info) != set(keys):
            raise ValueError(
                f"info keys at step {t} {sorted(info)} differ from the reset's {sorted(keys)}: Minari needs the "
                "same info keys at every step (put every key in the reset info too)"
            )
    return {key: np.asarray([info[key] for info in infos]) for key in keys}


def run_episode(env: gym.Env, policy, seed: int) -> Episode:
    """One episode from ``env.reset(seed=seed)`` until termination or truncation, actions from ``policy``."""
    if hasattr(policy, "reset"):
        policy.reset()
    obs, info = env.reset(seed=seed)
    observations, infos = [obs], [info]
    actions, rewards, terminations, truncations = [], [], [], []
    terminated = truncated = False
    episode_start = True
    while not (terminated or truncated):
        action, _ = policy.predict(obs, episode_start=episode_start, deterministic=True)
        episode_start = False
        obs, reward, terminated, truncated, info = env.step(action)
        observations.append(obs)
        infos.append(info)
        actions.append(action)
        rewards.append(reward)
        terminations.append(terminated)
        truncations.append(truncated)
    return Episode(
        seed=seed,
        observations=stack(env.observation_space, observations),
        actions=stack(env.action_space, actions),
        rewards=np.asarray(rewards, dtype=np.float64),
        terminations=np.asarray(terminations, dtype=bool),
        truncations=np.asarray(truncations, dtype=bool),
        infos=_stack_infos(infos),
    )
