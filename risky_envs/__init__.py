"""Risky Gymnasium environments with preference datasets for offline RLHF.

Importing this package registers the environments; it imports neither torch nor mujoco.
"""

from __future__ import annotations

import gymnasium as gym

__version__ = "0.1.0"

# id, entry point, max_episode_steps. Kwargs defaults live in the env constructors.
_ENVS = (
    ("RiskyGridworld-v0", "risky_envs.envs.gridworld:RiskyGridworldEnv", 50),
    ("RiskyPointMaze-v0", "risky_envs.envs.point_maze:RiskyPointMazeEnv", 600),
    ("RiskySwimmer-v0", "risky_envs.envs.swimmer:RiskySwimmerEnv", 1000),
    ("RiskyAnt-v0", "risky_envs.envs.ant:RiskyAntEnv", 400),
)

ENV_IDS: tuple[str, ...] = tuple(env_id for env_id, _, _ in _ENVS)

for _env_id, _entry_point, _max_steps in _ENVS:
    if _env_id not in gym.registry:
        gym.register(id=_env_id, entry_point=_entry_point, max_episode_steps=_max_steps)

__all__ = ["ENV_IDS", "__version__"]
