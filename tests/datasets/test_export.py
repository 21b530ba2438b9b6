"""Reader joins and the Uni-RLHF / Preference Transformer export."""

from __future__ import annotations

import dataclasses
import pickle

import gymnasium as gym
import numpy as np

from risky_envs.datasets.builder import build
from risky_envs.datasets.export import export_uni_rlhf, uni_rlhf_labels
from risky_envs.datasets.flatten import flatten_steps
from risky_envs.datasets.reader import load_preference_dataset
from risky_envs.datasets.recipe import load_recipe

TINY = "toy/chain-tiny-v0"


def test_labels_map_to_uni_rlhf_convention():
    np.testing.assert_array_equal(uni_rlhf_labels(np.array([1.0, 0.0, 0.5, 0.7, 0.2])), [0, 1, -1, 0, 1])


def test_flatten_steps_matches_gymnasium_flatten():
    space = gym.spaces.Dict({"a": gym.spaces.Box(-1, 1, (2, 2)), "b": gym.spaces.Discrete(3, start=1)})
    space.seed(0)
    samples = [space.sample() for _ in range(5)]
    batch = {"a": np.stack([s["a"] for s in samples]), "b": np.array([s["b"] for s in samples])}
    expected = np.stack([gym.spaces.flatten(space, s) for s in samples])
    np.testing.assert_array_equal(flatten_steps(space, batch), expected)


def test_segments_join_table_rows_with_episode_arrays(built):
    data = load_preference_dataset(TINY)
    batch = data.segments()
    t = data.table
    for i in (0, 7, 39):
        ep = data.episodes[t.episode_2[i]]
        n = int(batch.mask_2[i].sum())
        np.testing.assert_array_equal(batch.observations_2[i, :n], ep.observations[t.start_2[i] : t.start_2[i] + n])
        assert batch.label[i] == t.label[i]


def test_export_writes_uni_rlhf_files_that_index_the_flat_arrays(built, tmp_path):
    result = export_uni_rlhf(TINY, tmp_path)
    folder = tmp_path / "toy-chain-tiny-v0_human_labels"
    names = sorted(p.name for p in folder.iterdir())
    assert [n.split("_domain_")[0] for n in names] == ["human_label", "indices_1", "indices_2"]  # Uni-RLHF's sort
    assert all("_domain_risky_env_toy-chain-tiny-v0_num_40_len_4_" in n for n in names)
    labels, idx_1, idx_2 = (pickle.loads((folder / n).read_bytes()) for n in names)
    flat = np.load(tmp_path / "toy-chain-tiny-v0_transitions.npz")
    data = load_preference_dataset(TINY)
    t = data.table
    assert result["queries"] == len(labels) == 40 and result["dropped"] == 0
    np.testing.assert_array_equal(labels, uni_rlhf_labels(t.label))
    assert flat["observations"].shape[0] == data.dataset.total_steps
    for i in range(40):  # observations[start:start + L] of the flat arrays is exactly segment 1 / segment 2
        ep = data.episodes[t.episode_1[i]]
        np.testing.assert_array_equal(
            flat["observations"][idx_1[i] : idx_1[i] + 4], ep.observations[t.start_1[i] :][:4]
        )
        ep = data.episodes[t.episode_2[i]]
        np.testing.assert_array_equal(
            flat["actions"][idx_2[i] : idx_2[i] + 4, 0], np.eye(3)[ep.actions[t.start_2[i] :][:4]][:, 0]
        )
    inside = ~(flat["terminals"] | flat["timeouts"])[:-1]  # next_observations[k] == observations[k + 1] within episodes
    np.testing.assert_array_equal(flat["next_observations"][:-1][inside], flat["observations"][1:][inside])


def test_export_leaves_out_segments_longer_than_their_episode(minari_root, tmp_path):
    recipe = dataclasses.replace(load_recipe(TINY), dataset_id="toy/chain-long-v0", segment_length=9)
    build(recipe)
    data = load_preference_dataset("toy/chain-long-v0")
    t, lengths = data.table, data.episode_lengths
    short = (lengths[t.episode_1] < 9) | (lengths[t.episode_2] < 9)
    assert short.any() and (~short).any()
    result = export_uni_rlhf("toy/chain-long-v0", tmp_path)
    assert result["dropped"] == int(short.sum()) and result["queries"] == int((~short).sum())
