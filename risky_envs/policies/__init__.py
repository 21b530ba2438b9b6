"""Behaviour policies: plain objects with SB3's ``predict(obs, deterministic=True) -> (action, state)``.

Each env has a ``risky`` policy (short path through the risky region) and a ``risk_averse`` one (longer
path around it). ``FAMILIES`` maps an env id to its policy families, each a string entry point (so importing
this package stays cheap), the first the default; :func:`make_policy` builds one for a concrete env. A dataset
recipe's ``behaviour`` field names the family.
"""

from __future__ import annotations

import importlib
from typing import Any, Protocol

import gymnasium as gym

VARIANTS = ("risky", "risk_averse")

_GRID = {"planner": "risky_envs.policies.grid_planner:GridPathPolicy"}
_MAZE = {"waypoints": "risky_envs.policies.maze_waypoints:MazeWaypointPolicy"}
FAMILIES = {
    "RiskyGridworld-v0": _GRID,
    "RiskyGridworld-v1": _GRID,
    "RiskyPointMaze-v0": _MAZE,
    "RiskyPointMaze-v1": _MAZE,
    "RiskyPointMaze-v2": _MAZE,
    "RiskySwimmer-v0": {"gait": "risky_envs.policies.swimmer_gait:SwimmerGaitPolicy"},
    # mpc: predictive sampling (risky/ant-v0); gait: a closed-loop gait whose action is a function of the
    # observation (risky/ant-v1)
    "RiskyAnt-v0": {
        "mpc": "risky_envs.policies.ant_mpc:AntMPCPolicy",
        "gait": "risky_envs.policies.ant_gait:AntGaitPolicy",
    },
}


class BehaviourPolicy(Protocol):
    """What the dataset builder needs of a policy (SB3 models satisfy it too)."""

    def predict(self, observation: Any, state: Any = None, episode_start: Any = None, deterministic: bool = True): ...


def make_policy(env: gym.Env, variant: str, seed: int | None = None, behaviour: str = "") -> BehaviourPolicy:
    """Build the ``variant`` behaviour policy of family ``behaviour`` (empty: the env's default) for ``env``
    (its unwrapped instance supplies the geometry)."""
    if variant not in VARIANTS:
        raise ValueError(f"variant must be one of {list(VARIANTS)}, got {variant!r}")
    env_id = env.spec.id if env.spec is not None else None
    if env_id not in FAMILIES:
        raise ValueError(f"no behaviour policy for env {env_id!r}; known: {sorted(FAMILIES)}")
    families = FAMILIES[env_id]
    if behaviour and behaviour not in families:
        raise ValueError(f"behaviour: {env_id} has no policy family {behaviour!r}; known: {list(families)}")
    module, _, name = families[behaviour or next(iter(families))].partition(":")
    cls = getattr(importlib.import_module(module), name)
    return cls(env.unwrapped, risky=(variant == "risky"), seed=seed)


__all__ = ["FAMILIES", "VARIANTS", "BehaviourPolicy", "make_policy"]
