"""Combining preference datasets keeps their tables (``minari.combine_datasets`` alone drops them)."""

from __future__ import annotations

import dataclasses
import warnings

import minari
import numpy as np
import pytest

from risky_envs.datasets import install
from risky_envs.datasets.builder import build
from risky_envs.datasets.combine import combine_datasets
from risky_envs.datasets.reader import load_preference_dataset
from risky_envs.datasets.recipe import OracleSpec, load_recipe
from risky_envs.datasets.summary import summarize

TINY = "toy/chain-tiny-v0"


def _second(minari_root, **changes) -> str:
    """A second toy dataset: another seed and an annotator with other parameters."""
    recipe = load_recipe(TINY)
    other = dataclasses.replace(recipe.annotators[0], oracle=OracleSpec("policy_preference", {"p_risky": 0.9}))
    recipe = dataclasses.replace(recipe, dataset_id="toy/chain-other-v0", seed=11, annotators=(other,), **changes)
    build(recipe)
    return recipe.dataset_id


def test_combined_dataset_keeps_every_query_with_shifted_episode_ids(built, minari_root):
    other = _second(minari_root)
    folder = combine_datasets([TINY, other], "toy/chain-combined-v0")
    assert folder == install.dataset_dir("toy/chain-combined-v0")
    a, b = load_preference_dataset(TINY), load_preference_dataset(other)
    c = load_preference_dataset("toy/chain-combined-v0")
    n_a = a.dataset.total_episodes
    assert c.dataset.total_episodes == n_a + b.dataset.total_episodes
    np.testing.assert_array_equal(c.table.episode_1, np.concatenate([a.table.episode_1, b.table.episode_1 + n_a]))
    assert c.annotators == a.annotators + b.annotators  # two different annotator descriptions: ids 0 and 1
    np.testing.assert_array_equal(c.table.annotator, np.r_[a.table.annotator, b.table.annotator + 1])
    for field in ("observations_1", "actions_2", "mask_1", "label"):  # the same segments, joined anew
        parts = [getattr(a.segments(), field), getattr(b.segments(), field)]
        np.testing.assert_array_equal(getattr(c.segments(), field), np.concatenate(parts))
    from drlhf_algos.preferences import from_minari

    data = from_minari("toy/chain-combined-v0")
    assert data.num_pairs == c.table.num_queries and data.num_episodes == c.dataset.total_episodes
    summary = summarize("toy/chain-combined-v0")
    assert summary["queries"] == a.table.num_queries + b.table.num_queries
    assert {name: p["episodes"] for name, p in summary["policies"].items()} == {"risky": 12, "risk_averse": 12}
    assert (
        next(iter(minari.load_dataset("toy/chain-combined-v0").storage.get_episode_metadata([n_a])))["policy"]
        == "risky"
    )


def test_identical_annotators_share_one_id(built, minari_root):
    recipe = dataclasses.replace(load_recipe(TINY), dataset_id="toy/chain-same-v0", seed=3)
    build(recipe)
    combine_datasets([TINY, recipe.dataset_id], "toy/chain-both-v0")
    c = load_preference_dataset("toy/chain-both-v0")
    assert len(c.annotators) == 1 and set(c.table.annotator.tolist()) == {0}


def test_combine_refuses_mixed_lengths_and_an_installed_id(built, minari_root):
    other = _second(minari_root, segment_length=3)
    with pytest.raises(ValueError, match=r"segment lengths differ \(\[3, 4\]\)"):
        combine_datasets([TINY, other], "toy/chain-mixed-v0")
    assert not install.is_installed("toy/chain-mixed-v0")
    with pytest.raises(FileExistsError, match="already installed"):
        combine_datasets([TINY, TINY], TINY)


def test_minari_combine_alone_loses_the_table_and_the_readers_say_how(built, minari_root):
    from drlhf_algos.preferences import PreferenceDataError, from_minari

    with warnings.catch_warnings():
        warnings.simplefilter("ignore", UserWarning)
        minari.combine_datasets([minari.load_dataset(TINY)] * 2, "toy/chain-lost-v0")
    hint = r"made by minari\.combine_datasets .* risky_envs\.datasets\.combine_datasets"
    with pytest.raises(PreferenceDataError, match=f"^preference_schema_version: .*toy/chain-lost-v0.*{hint}"):
        from_minari("toy/chain-lost-v0")
    with pytest.raises(ValueError, match=hint):
        load_preference_dataset("toy/chain-lost-v0")
