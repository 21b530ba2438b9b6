"""The tiny recipes of the real envs: build twice, check integrity, determinism and the pinned manifest.

Skipped where the env's module is not installed yet; MuJoCo ones are slow (run with ``pytest -m slow``).
"""

from __future__ import annotations

from pathlib import Path

import gymnasium as gym
import minari
import numpy as np
import pytest
from test_reference import check_normalised_scores

from risky_envs.datasets import manifest
from risky_envs.datasets.builder import build
from risky_envs.datasets.recipe import load_recipe
from risky_envs.datasets.summary import summarize

REPO_DATASETS = Path(__file__).resolve().parents[2] / "datasets"
TINY_RECIPES = [
    "risky/gridworld-layout1-tiny-v0",
    "risky/gridworld/layout1-tiny-v1",
    pytest.param("risky/pointmaze-layout1-tiny-v0", marks=pytest.mark.slow),
    pytest.param("risky/pointmaze/layout1-tiny-v1", marks=pytest.mark.slow),
    pytest.param("risky/pointmaze/layout1-tiny-v2", marks=pytest.mark.slow),
    pytest.param("risky/swimmer-tiny-v0", marks=pytest.mark.slow),
    pytest.param("risky/ant-tiny-v0", marks=pytest.mark.slow),
    pytest.param("risky/ant-tiny-v1", marks=pytest.mark.slow),
]


def _make_or_skip(env_id: str, kwargs: dict) -> gym.Env:
    try:
        return gym.make(env_id, **kwargs)
    except ModuleNotFoundError as err:  # only "this env is not merged / its extra not installed" skips
        if not (err.name or "").startswith(("risky_envs.envs", "mujoco", "gymnasium_robotics")):
            raise
        pytest.skip(f"{env_id} is not available here: {err}")


@pytest.mark.parametrize("dataset_id", TINY_RECIPES)
def test_tiny_recipe_builds_reproducibly(dataset_id, tmp_path, monkeypatch):
    monkeypatch.setenv("RISKY_ENVS_RECIPES", str(REPO_DATASETS))
    recipe = load_recipe(dataset_id)
    env = _make_or_skip(recipe.env_id, recipe.env_kwargs)
    entries = []
    for name in ("a", "b"):
        monkeypatch.setenv("MINARI_DATASETS_PATH", str(tmp_path / name))
        entries.append(manifest.entry_for(build(recipe)))
    assert entries[0] == entries[1]

    dataset = minari.load_dataset(dataset_id)
    assert dataset.total_episodes == len(recipe.policies) * recipe.episodes_per_policy
    assert dataset.observation_space == env.observation_space and dataset.action_space == env.action_space
    for ep in dataset.iterate_episodes():
        assert len(ep.infos["cost"]) == len(ep) + 1
        np.testing.assert_array_equal(ep.infos["cost"], ep.infos["in_risky_region"].astype(float))
    summary = summarize(dataset_id)
    assert summary["policies"]["risky"]["mean_violations"] > summary["policies"]["risk_averse"]["mean_violations"]
    check_normalised_scores(dataset_id)

    pinned = manifest.read_manifest(REPO_DATASETS / "manifest.json")["datasets"].get(dataset_id)
    if pinned is None or pinned["versions"] != manifest.library_versions():
        pytest.skip("no pinned entry for these library versions")
    assert entries[0] == pinned
