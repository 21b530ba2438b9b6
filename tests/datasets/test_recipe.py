"""Recipe schema: every published recipe validates; bad input names the field; round trip."""

from __future__ import annotations

import copy
import dataclasses
import json
from pathlib import Path

import pytest

from risky_envs.datasets.recipe import Recipe, RecipeError, list_recipes, load_recipe, recipe_path

REPO_DATASETS = Path(__file__).resolve().parents[2] / "datasets"
GOOD = {
    "dataset_id": "toy/chain-x-v0",
    "env_id": "toy_chain:RiskyToyChain-v0",
    "episodes_per_policy": 3,
    "num_queries": 10,
    "segment_length": 4,
    "annotators": [{"name": "paper", "oracle": {"kind": "policy_preference", "params": {"p_risky": 0.6}}}],
}


def with_change(path: str, value):
    data = copy.deepcopy(GOOD)
    *parents, last = path.split(".")
    node = data
    for key in parents:
        node = node[int(key)] if key.isdigit() else node[key]
    node[last] = value
    return data


def test_published_recipes_validate_and_match_their_file_names():
    ids = list_recipes(REPO_DATASETS)
    assert "risky/gridworld-layout1-v0" in ids and "risky/ant-v0" in ids
    for dataset_id in ids:
        assert load_recipe(dataset_id, REPO_DATASETS).dataset_id == dataset_id


def test_paper_sized_recipes_use_the_paper_segment_lengths_and_rules():
    for dataset_id in list_recipes(REPO_DATASETS):
        recipe = load_recipe(dataset_id, REPO_DATASETS)
        # Paper lengths, except Ant (50: its episodes are shorter than 100 steps; datasets/README.md) and
        # RiskyPointMaze-v2 (10 of its steps are the paper's 100 MuJoCo steps, 1 s).
        expected = (
            8
            if "gridworld" in dataset_id
            else 50
            if "ant" in dataset_id
            else 10
            if recipe.env_id == "RiskyPointMaze-v2"
            else 100
        )
        assert recipe.segment_length == expected
        if "crowd" not in dataset_id:
            kind = (
                "policy_preference"
                if recipe.env_id.startswith(("RiskyGridworld-", "RiskyPointMaze-"))
                else "return_threshold"
            )
            assert [a.oracle.kind for a in recipe.annotators] == [kind]


def test_direct_construction_is_validated_too():
    recipe = Recipe.from_dict(GOOD)
    with pytest.raises(RecipeError, match="num_queries"):
        dataclasses.replace(recipe, num_queries=0)
    with pytest.raises(RecipeError, match="policies"):
        dataclasses.replace(recipe, policies=["risky"])


def test_round_trip_through_json():
    recipe = Recipe.from_dict(GOOD)
    assert Recipe.from_dict(json.loads(json.dumps(recipe.to_dict()))) == recipe


def test_behaviour_family_round_trips_and_an_empty_one_leaves_the_stored_form_unchanged():
    plain = Recipe.from_dict(GOOD)
    assert "behaviour" not in plain.to_dict() and plain.behaviour == ""
    chosen = Recipe.from_dict({**GOOD, "behaviour": "gait"})
    assert chosen.to_dict()["behaviour"] == "gait" and Recipe.from_dict(chosen.to_dict()) == chosen
    with pytest.raises(RecipeError, match="behaviour: expected a string, got 3"):
        Recipe.from_dict({**GOOD, "behaviour": 3})


@pytest.mark.parametrize(
    ("data", "message"),
    [
        ({**GOOD, "episodes": 3}, "unknown field 'episodes'"),
        (
            with_change("annotators.0.oracle.params", {"p_risk": 0.6}),
            r"annotators\[0\].oracle.params: unknown field 'p_risk'",
        ),
        (with_change("annotators.0.oracle.params", {"p_risky": 1.5}), r"annotators\[0\]: p_risky must be in"),
        (with_change("annotators.0.oracle.kind", "vibes"), r"annotators\[0\].oracle.kind"),
        (with_change("annotators.0.teacher", {"preset": "sloppy"}), r"annotators\[0\].teacher.preset"),
        (with_change("annotators.0.teacher", {"preset": "mistake", "eps": 1}), r"teacher: unknown field 'eps'"),
        (with_change("annotators.0.weight", -1.0), r"annotators\[0\].weight"),
        (with_change("annotators.0.teacher", {"return_scale": "big"}), r"teacher.return_scale"),
        (with_change("episodes_per_policy", 0), "episodes_per_policy"),
        (with_change("segment_length", 2.5), "segment_length"),
        (with_change("num_queries", True), "num_queries"),
        (with_change("seed", -1), "seed"),
        (with_change("dataset_id", "../escape-v0"), "dataset_id"),
        (with_change("dataset_id", "x/chain-v0"), "dataset_id"),  # Minari namespaces need 2+ characters
        (with_change("policies", ["risky", "risky"]), "policies"),
        (with_change("annotators", []), "annotators"),
        ({k: v for k, v in GOOD.items() if k != "env_id"}, "env_id: missing required field"),
    ],
)
def test_bad_recipes_name_the_field(data, message):
    with pytest.raises(RecipeError, match=message):
        Recipe.from_dict(data)


def test_recipe_file_must_hold_its_own_id(tmp_path):
    path = recipe_path("toy/other-v0", tmp_path)
    path.parent.mkdir(parents=True)
    path.write_text(json.dumps(GOOD))
    with pytest.raises(RecipeError, match="does not match"):
        load_recipe("toy/other-v0", tmp_path)


def test_unknown_recipe_and_broken_json_are_clear_errors(tmp_path):
    with pytest.raises(FileNotFoundError, match="no recipe"):
        load_recipe("toy/none-v0", tmp_path)
    bad = tmp_path / "bad.json"
    bad.write_text("{")
    with pytest.raises(RecipeError, match="not valid JSON"):
        load_recipe(bad)
