"""Noise-free paths: each behaviour policy's plan, rolled out in its dataset's env with the env's noise switched off.

A dataset's most frequent episode is not its policy's nominal path: at high noise most episodes of the risky policy
meet some noise, and the most frequent one can be a detour. The plan is what the policy does when nothing perturbs
it: the recipe's env with :data:`NOISE_OFF` applied to its kwargs, reset with the first episode's seed, the policy
built with its seed. The paths are written as plain arrays (:func:`write_plans`), observations flattened in
Gymnasium's ``flatten`` order as readers of the dataset flatten them, so ``drlhf_algos`` takes them as data.
"""

from __future__ import annotations

import io
import json
from pathlib import Path

import gymnasium as gym
import numpy as np

from risky_envs._atomic import atomic_path

NOISE_OFF: dict[str, dict] = {
    "RiskyGridworld-v0": {"random_action_prob": 0.0},
    "RiskyGridworld-v1": {"random_action_prob": 0.0},
    "RiskyPointMaze-v0": {"noise_std": 0.0, "start_noise_range": 0.0},
    "RiskyPointMaze-v1": {"noise_std": 0.0, "start_noise_range": 0.0},
    "RiskyPointMaze-v2": {"noise_std": 0.0, "start_noise_range": 0.0},
    "RiskySwimmer-v0": {"noise_std": 0.0, "reset_noise_scale": 0.0},
    "RiskyAnt-v0": {"noise_std": 0.0, "reset_noise_scale": 0.0},
}
"""Env kwargs that switch off every source of randomness in the env's dynamics and start state."""


def noise_free_paths(recipe, make_policy=None) -> dict[str, dict[str, np.ndarray]]:
    """``{variant: {"observations" (T, D) float32, "actions" (T, ...), "costs" (T,)}}`` of each policy's plan."""
    from risky_envs.datasets.builder import derive_seed, recipe_policies
    from risky_envs.datasets.collect import run_episode

    if make_policy is None:
        make_policy = recipe_policies(recipe)
    name = recipe.env_id.rpartition(":")[2]
    if name not in NOISE_OFF:
        raise ValueError(f"env_id: no noise-off kwargs for {recipe.env_id} in risky_envs.datasets.plans.NOISE_OFF")
    paths = {}
    for i, variant in enumerate(recipe.policies):
        env = gym.make(recipe.env_id, **{**recipe.env_kwargs, **NOISE_OFF[name]})
        try:
            policy = make_policy(env, variant, derive_seed(recipe.seed, 1, i))
            episode = run_episode(env, policy, derive_seed(recipe.seed, 0, i, 0))
            flat = np.stack([gym.spaces.flatten(env.observation_space, o) for o in _steps(episode.observations)])
        finally:
            env.close()
        paths[variant] = {
            "observations": flat[:-1].astype(np.float32),
            "actions": np.asarray(episode.actions),
            "costs": np.asarray(episode.infos["cost"][1:], dtype=np.float64),
        }
    return paths


def _steps(observations) -> list:
    """Per-step observations of a stacked (possibly Dict) array."""
    if isinstance(observations, dict):
        keys = list(observations)
        return [{k: observations[k][t] for k in keys} for t in range(len(observations[keys[0]]))]
    return list(observations)


def write_plans(paths: dict, out: str | Path) -> Path:
    """Write :func:`noise_free_paths`' result as one ``.npz`` (keys ``"<variant>/<array>"``), atomically."""
    buffer = io.BytesIO()
    arrays = {f"{variant}/{key}": value for variant, path in paths.items() for key, value in path.items()}
    np.savez(buffer, variants=np.array(json.dumps(list(paths))), **arrays)
    with atomic_path(out) as tmp:
        Path(tmp).write_bytes(buffer.getvalue())
    return Path(out)


__all__ = ["NOISE_OFF", "noise_free_paths", "write_plans"]
