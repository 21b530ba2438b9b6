"""The benchmark suite (``drlhf_algos.benchmark.suite``, strings only, since ``drlhf_algos`` never imports
``risky_envs``) names datasets whose one source is ``datasets/recipes/``: every entry must have a recipe that
records the entry's env id and kwargs, and every full-size layout recipe of a suite env must be in the suite."""

from __future__ import annotations

from pathlib import Path

from drlhf_algos.benchmark.suite import SUITE
from risky_envs.datasets.recipe import list_recipes, load_recipe

ROOT = Path(__file__).resolve().parents[1] / "datasets"  # the repository's recipes, whatever the environment says


def test_every_suite_entry_is_a_recipe_of_its_env():
    recipes = set(list_recipes(ROOT))
    for name, entry in SUITE.items():
        assert entry.dataset_id in recipes, f"{name}: no recipe {entry.dataset_id}"
        recipe = load_recipe(entry.dataset_id, ROOT)
        assert recipe.env_id == entry.env_id, name
        assert {k: recipe.env_kwargs.get(k) for k, _ in entry.env_kwargs} == dict(entry.env_kwargs), name


def test_every_layout_recipe_of_a_suite_env_is_in_the_suite():
    envs = {entry.env_id for entry in SUITE.values()}
    listed = {entry.dataset_id for entry in SUITE.values()}
    for dataset_id in list_recipes(ROOT):
        recipe = load_recipe(dataset_id, ROOT)
        if recipe.env_id in envs and "tiny" not in dataset_id and "crowd" not in dataset_id:
            assert dataset_id in listed, f"recipe {dataset_id} of {recipe.env_id} is missing from the suite"
