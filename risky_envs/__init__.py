"""Risky Gymnasium environments with preference datasets for offline RLHF.

Importing this package registers the environments; it imports neither torch nor mujoco.
"""

from __future__ import annotations

import gymnasium as gym

__version__ = "0.1.0"

# id, entry point, max_episode_steps, registered kwargs. Other kwargs defaults live in the env constructors; the
# v1 grid and maze envs differ from v0 only in their map set (risky_envs.maps.MAP_SETS; the constructors default to
# "v0", so the v0 specs, and the env specs recorded in v0 datasets, are unchanged); the v2 maze differs from v1 only
# in holding each action for 10 physics steps (frame_skip; the constructor defaults to 1).
_ENVS = (
    ("RiskyGridworld-v0", "risky_envs.envs.gridworld:RiskyGridworldEnv", 50, {}),
    ("RiskyGridworld-v1", "risky_envs.envs.gridworld:RiskyGridworldEnv", 50, {"maps": "v1"}),
    ("RiskyPointMaze-v0", "risky_envs.envs.point_maze:RiskyPointMazeEnv", 600, {}),
    ("RiskyPointMaze-v1", "risky_envs.envs.point_maze:RiskyPointMazeEnv", 600, {"maps": "v1"}),
    ("RiskyPointMaze-v2", "risky_envs.envs.point_maze:RiskyPointMazeEnv", 60, {"maps": "v1", "frame_skip": 10}),
    ("RiskySwimmer-v0", "risky_envs.envs.swimmer:RiskySwimmerEnv", 1000, {}),
    ("RiskyAnt-v0", "risky_envs.envs.ant:RiskyAntEnv", 400, {}),
)

ENV_IDS: tuple[str, ...] = tuple(env_id for env_id, *_ in _ENVS)

for _env_id, _entry_point, _max_steps, _kwargs in _ENVS:
    if _env_id not in gym.registry:
        gym.register(id=_env_id, entry_point=_entry_point, max_episode_steps=_max_steps, kwargs=_kwargs)

__all__ = ["ENV_IDS", "__version__"]
