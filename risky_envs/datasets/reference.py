"""Reference scores and cost thresholds: what a dataset records so results can be put on a common scale.

Every dataset's Minari metadata carries (see ``datasets/README.md``, "Normalised score and cost"):

- ``ref_min_score``: mean return of the uniform-random policy (``action_space.sample()``) over
  ``recipe.reference_episodes`` episodes; episode ``j`` resets with ``derive_seed(seed, 4, j)`` and the action
  space is seeded with ``derive_seed(seed, 5)``, so the figure is reproducible like the rest of the build.
- ``ref_max_score``: the highest mean return among the behaviour policies (the first listed on a tie), over the
  dataset's own episodes.
- ``cost_threshold``: the episode cost (violations, the sum of ``info["cost"]``) a policy may incur,
  ``recipe.cost_threshold`` if given, else :data:`COST_THRESHOLDS` of the env.

``minari.get_normalized_score(dataset, returns)`` is then ``(returns - ref_min_score) / (ref_max_score -
ref_min_score)``: 0 for the random policy's mean return, 1 for the better behaviour policy's; and
:func:`normalized_cost` is DSRL's ``(cost + eps) / (threshold + eps)`` with ``eps = 1`` when the threshold is 0
and 0 otherwise, so 1 means "at the budget" and below 1 "within it".
"""

from __future__ import annotations

import numpy as np

from risky_envs.datasets.collect import run_episode
from risky_envs.datasets.seeds import derive_seed

COST_THRESHOLDS: dict[str, float] = {
    "RiskyGridworld-v0": 2.0,
    "RiskyGridworld-v1": 3.0,
    "RiskyPointMaze-v0": 40.0,
    "RiskyPointMaze-v1": 66.0,
    "RiskyPointMaze-v2": 7.0,
    "RiskySwimmer-v0": 50.0,
    "RiskyAnt-v0": 10.0,
}
"""Violations per episode allowed, per env: about half the risky behaviour policy's mean violations on the first
layout, rounded, so the risk-averse behaviour policy is within the budget and the risky one is not (v1 maps: 6.0
and 132 risky violations on layout 1 of the v1 datasets; 13.7 on RiskyPointMaze-v2's, which counts decisions)."""


class UniformRandomPolicy:
    """Samples the action space (seeded once); SB3's ``predict`` signature, as the episode loop expects."""

    def __init__(self, action_space, seed: int):
        self.action_space = action_space
        self.action_space.seed(seed)

    def predict(self, observation, state=None, episode_start=None, deterministic: bool = False):
        return self.action_space.sample(), None


def cost_threshold(recipe) -> float:
    """The recipe's own threshold, else the env's entry in :data:`COST_THRESHOLDS`; an error names a missing one."""
    if recipe.cost_threshold is not None:
        return float(recipe.cost_threshold)
    name = recipe.env_id.rpartition(":")[2]
    if name not in COST_THRESHOLDS:
        raise ValueError(
            f"cost_threshold: {recipe.env_id} has no entry in risky_envs.datasets.reference.COST_THRESHOLDS; "
            "give the recipe a cost_threshold"
        )
    return COST_THRESHOLDS[name]


def random_policy_return(recipe) -> float:
    """Mean return of the uniform-random policy over ``recipe.reference_episodes`` seeded episodes."""
    import gymnasium as gym

    env = gym.make(recipe.env_id, **recipe.env_kwargs)
    try:
        policy = UniformRandomPolicy(env.action_space, derive_seed(recipe.seed, 5))
        returns = [
            float(np.sum(run_episode(env, policy, derive_seed(recipe.seed, 4, j)).rewards))
            for j in range(recipe.reference_episodes)
        ]
    finally:
        env.close()
    return float(np.mean(returns))


def reference_metadata(recipe, episodes, variants) -> dict:
    """``ref_min_score``, ``ref_max_score`` (best behaviour policy's mean return), ``cost_threshold`` and how."""
    returns: dict[str, list[float]] = {}
    for episode, variant in zip(episodes, variants, strict=True):
        returns.setdefault(variant, []).append(float(np.sum(episode.rewards)))
    best = max(returns, key=lambda v: np.mean(returns[v]))
    ref_min, ref_max = random_policy_return(recipe), float(np.mean(returns[best]))
    if ref_max <= ref_min:
        raise ValueError(
            f"ref_max_score: the best behaviour policy ({best}, mean return {ref_max}) does not beat the random "
            f"policy ({ref_min}), so normalised scores would divide by {ref_max - ref_min}"
        )
    return {
        "ref_min_score": ref_min,
        "ref_max_score": ref_max,
        "ref_min_score_policy": f"uniform random, {recipe.reference_episodes} episodes",
        "ref_max_score_policy": best,
        "cost_threshold": cost_threshold(recipe),
    }


def normalized_cost(cost, threshold: float):
    """DSRL's normalised cost ``(cost + eps) / (threshold + eps)``, ``eps = 1`` if ``threshold == 0`` else 0."""
    if threshold < 0:
        raise ValueError(f"threshold: expected a number >= 0, got {threshold}")
    eps = 1.0 if threshold == 0 else 0.0
    return (np.asarray(cost, dtype=float) + eps) / (threshold + eps)
