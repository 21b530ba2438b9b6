"""Behaviour policies: plain objects with SB3's ``predict(obs, deterministic=True) -> (action, state)``.

Each env has a ``risky`` policy (short path through the risky region) and a ``risk_averse`` one (longer
path around it). The table maps ``(env id, variant)`` to a string entry point, so importing this package
stays cheap; :func:`make_policy` builds one for a concrete env.
"""

from __future__ import annotations

import importlib
from typing import Any, Protocol

import gymnasium as gym

VARIANTS = ("risky", "risk_averse")

_POLICIES = {
    "RiskyGridworld-v0": "risky_envs.policies.grid_planner:GridPathPolicy",
    "RiskyGridworld-v1": "risky_envs.policies.grid_planner:GridPathPolicy",
    "RiskyPointMaze-v0": "risky_envs.policies.maze_waypoints:MazeWaypointPolicy",
    "RiskyPointMaze-v1": "risky_envs.policies.maze_waypoints:MazeWaypointPolicy",
    "RiskyPointMaze-v2": "risky_envs.policies.maze_waypoints:MazeWaypointPolicy",
    "RiskySwimmer-v0": "risky_envs.policies.swimmer_gait:SwimmerGaitPolicy",
    "RiskyAnt-v0": "risky_envs.policies.ant_mpc:AntMPCPolicy",
}


class BehaviourPolicy(Protocol):
    """What the dataset builder needs of a policy (SB3 models satisfy it too)."""

    def predict(self, observation: Any, state: Any = None, episode_start: Any = None, deterministic: bool = True): ...


def make_policy(env: gym.Env, variant: str, seed: int | None = None) -> BehaviourPolicy:
    """Build the ``variant`` behaviour policy for ``env`` (its unwrapped instance supplies the geometry)."""
    if variant not in VARIANTS:
        raise ValueError(f"variant must be one of {list(VARIANTS)}, got {variant!r}")
    env_id = env.spec.id if env.spec is not None else None
    if env_id not in _POLICIES:
        raise ValueError(f"no behaviour policy for env {env_id!r}; known: {sorted(_POLICIES)}")
    module, _, name = _POLICIES[env_id].partition(":")
    cls = getattr(importlib.import_module(module), name)
    return cls(env.unwrapped, risky=(variant == "risky"), seed=seed)


__all__ = ["VARIANTS", "BehaviourPolicy", "make_policy"]
