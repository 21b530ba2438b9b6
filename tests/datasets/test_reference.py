"""Reference scores and cost thresholds in the metadata: Minari's normalised score and DSRL's normalised cost."""

from __future__ import annotations

import dataclasses
import json

import gymnasium as gym
import minari
import numpy as np
import pytest
from conftest import TINY

from risky_envs.datasets.builder import build, derive_seed
from risky_envs.datasets.recipe import Recipe, RecipeError, load_recipe
from risky_envs.datasets.reference import COST_THRESHOLDS, cost_threshold, normalized_cost


def _random_return(recipe: Recipe) -> float:
    """The documented procedure, written out: reset seeds derive_seed(seed, 4, j), action space derive_seed(seed, 5)."""
    env = gym.make(recipe.env_id, **recipe.env_kwargs)
    env.action_space.seed(derive_seed(recipe.seed, 5))
    returns = []
    for j in range(recipe.reference_episodes):
        env.reset(seed=derive_seed(recipe.seed, 4, j))
        total, done = 0.0, False
        while not done:
            _, reward, terminated, truncated, _ = env.step(env.action_space.sample())
            total, done = total + reward, terminated or truncated
        returns.append(total)
    return float(np.mean(returns))


def _policy_returns(dataset) -> dict[str, float]:
    by_policy: dict[str, list[float]] = {}
    for p in json.loads(dataset.storage.metadata["behaviour_policies"]):
        for episode in dataset.iterate_episodes(list(range(*p["episodes"]))):
            by_policy.setdefault(p["variant"], []).append(float(np.sum(episode.rewards)))
    return {variant: float(np.mean(r)) for variant, r in by_policy.items()}


def check_normalised_scores(dataset_id: str) -> None:
    """0 for the random policy's mean return, 1 for the better behaviour policy's, through Minari's own function."""
    recipe = load_recipe(dataset_id)
    dataset = minari.load_dataset(dataset_id)
    metadata = dataset.storage.metadata
    random_mean = _random_return(recipe)
    assert metadata["ref_min_score"] == pytest.approx(random_mean, rel=1e-12)
    best = max(_policy_returns(dataset).items(), key=lambda item: item[1])
    assert metadata["ref_max_score_policy"] == best[0]
    scores = minari.get_normalized_score(dataset, np.array([random_mean, best[1]]))
    np.testing.assert_allclose(scores, [0.0, 1.0], atol=1e-12)
    assert metadata["cost_threshold"] == cost_threshold(recipe)


def test_minari_normalised_score_is_0_for_random_and_1_for_the_better_behaviour_policy(built):
    check_normalised_scores(TINY)
    assert minari.load_dataset(TINY).storage.metadata["ref_min_score_policy"] == "uniform random, 20 episodes"


def test_dsrl_normalised_cost():
    np.testing.assert_allclose(normalized_cost([0.0, 1.0, 2.0, 4.0], 2.0), [0.0, 0.5, 1.0, 2.0])
    np.testing.assert_allclose(normalized_cost([0.0, 3.0], 0.0), [1.0, 4.0])  # threshold 0: eps = 1
    with pytest.raises(ValueError, match="threshold"):
        normalized_cost(1.0, -1.0)


def test_cost_threshold_from_the_recipe_or_the_env_table():
    recipe = load_recipe(TINY)
    assert cost_threshold(recipe) == 2.0
    gridworld = dataclasses.replace(recipe, env_id="RiskyGridworld-v0", cost_threshold=None)
    assert cost_threshold(gridworld) == COST_THRESHOLDS["RiskyGridworld-v0"]
    with pytest.raises(ValueError, match="cost_threshold: toy_chain:RiskyToyChain-v0 has no entry"):
        cost_threshold(dataclasses.replace(recipe, cost_threshold=None))


@pytest.mark.parametrize(
    "field, value, message",
    [
        ("cost_threshold", -1, "cost_threshold: expected a number >= 0"),
        ("cost_threshold", "2", "cost_threshold: expected a number"),
        ("reference_episodes", 0, "reference_episodes: expected a positive integer"),
    ],
)
def test_bad_reference_fields_name_the_field(field, value, message):
    with pytest.raises(RecipeError, match=message):
        dataclasses.replace(load_recipe(TINY), **{field: value})


def test_a_behaviour_policy_no_better_than_random_is_refused(minari_root, monkeypatch):
    from risky_envs.datasets import reference

    monkeypatch.setattr(reference, "random_policy_return", lambda recipe: 1e9)
    with pytest.raises(ValueError, match="ref_max_score: the best behaviour policy"):
        build(TINY)
