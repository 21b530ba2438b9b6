"""The preference data object, its loaders (Minari, Uni-RLHF pickles, npz), batching and sampler."""

import dataclasses
import hashlib
import json
import pickle

import numpy as np
import pytest

from drlhf_algos.preferences import (
    PairSampler,
    PreferenceData,
    PreferenceDataError,
    from_minari,
    from_npz,
    from_uni_rlhf,
    gather_segments,
    save_npz,
)
from drlhf_algos.preferences.synthetic import synthetic_preferences


def _tiny(**overrides) -> PreferenceData:
    # episodes of 5, 2 and 4 steps; segment length 3; the 2-step episode only as a padded segment from start 0
    n = 11
    fields = dict(
        observations=np.arange(n * 2, dtype=np.float32).reshape(n, 2),
        actions=np.arange(n, dtype=np.int64) % 3,
        episode_lengths=np.array([5, 2, 4]),
        terminations=np.zeros(n, dtype=bool),
        truncations=np.zeros(n, dtype=bool),
        pair_episodes=np.array([[0, 1], [2, 0], [0, 1]]),
        pair_starts=np.array([[2, 0], [1, 0], [2, 0]]),
        segment_length=3,
        labels=np.array([1.0, 0.5, 0.0]),
        annotators=np.array([0, 1, 0]),
        num_actions=3,
        annotator_specs=({"name": "a", "params": {}}, {"name": "b", "params": {}}),
    )
    fields.update(overrides)
    return PreferenceData(**fields)


def test_segments_are_unique_items_and_batches_pad_short_episodes():
    data = _tiny()
    seg = data.segments
    assert seg.episodes.tolist() == [0, 0, 1, 2] and seg.starts.tolist() == [0, 2, 0, 1]
    assert seg.pair_items.tolist() == [[1, 2], [3, 0], [1, 2]]
    batch = gather_segments(data, np.array([2, 3]))
    assert batch.observations.shape == (2, 3, 2) and batch.actions.shape == (2, 3, 3)
    assert batch.mask.tolist() == [[True, True, False], [True, True, True]]
    # episode 1 starts at flat index 5: steps 5, 6 then padding (zeros)
    assert batch.observations[0, :, 0].tolist() == [10.0, 12.0, 0.0]
    assert batch.actions[0].tolist() == [[0, 0, 1], [1, 0, 0], [0, 0, 0]]  # one-hot of 5 % 3, 6 % 3; padding 0
    assert batch.observations[1, :, 0].tolist() == [16.0, 18.0, 20.0]  # episode 2 (flat 7..10), steps 1..3


@pytest.mark.parametrize(
    ("overrides", "field"),
    [
        ({"labels": np.array([1.0, np.nan, 0.0])}, "labels"),
        ({"labels": np.array([1.0, 1.5, 0.0])}, "labels"),
        ({"labels": np.array([1.0, 0.5])}, "pair_episodes"),
        ({"pair_episodes": np.array([[0, 1], [3, 0], [0, 1]])}, "pair_episodes"),
        ({"pair_starts": np.array([[3, 0], [1, 0], [2, 0]])}, "pair_starts"),  # 3 + 3 > 5
        ({"pair_starts": np.array([[2, 1], [1, 0], [2, 0]])}, "pair_starts"),  # short episode not from 0
        ({"pair_starts": np.array([[2.0, 0], [1, 0], [2, 0]])}, "pair_starts"),
        ({"episode_lengths": np.array([5, 2, 3])}, "episode_lengths"),
        ({"actions": np.array([0, 1, 2, 3, 0, 1, 2, 0, 1, 2, 0])}, "actions"),
        ({"annotators": np.array([0, 2, 0])}, "annotators"),
        ({"observations": np.full((11, 2), np.nan, dtype=np.float32)}, "observations"),
        ({"terminations": np.zeros(11)}, "terminations"),
        ({"segment_length": 0}, "segment_length"),
    ],
)
def test_validation_names_the_wrong_field(overrides, field):
    with pytest.raises(PreferenceDataError, match=f"^{field}"):
        _tiny(**overrides)


def test_sampler_is_seeded_and_covers_every_pair_each_epoch():
    data = synthetic_preferences(num_pairs=50, seed=1)
    a, b = PairSampler(data, 10, seed=3), PairSampler(data, 10, seed=3)
    rows_a = np.concatenate([a.sample_rows() for _ in range(5)])
    rows_b = np.concatenate([b.sample_rows() for _ in range(5)])
    assert np.array_equal(rows_a, rows_b)
    assert sorted(rows_a.tolist()) == list(range(50))
    assert not np.array_equal(rows_a, np.concatenate([PairSampler(data, 10, seed=4).sample_rows() for _ in range(5)]))
    batch = a.sample()
    assert batch.first.observations.shape == (10, 5, 4) and batch.labels.shape == (10,)


def test_npz_round_trip_and_corruption(tmp_path):
    data = synthetic_preferences(num_pairs=30, seed=2)
    path = tmp_path / "prefs.npz"
    save_npz(data, path)
    loaded = from_npz(path)
    for field in dataclasses.fields(PreferenceData):
        ours, theirs = getattr(data, field.name), getattr(loaded, field.name)
        if isinstance(ours, np.ndarray):
            assert np.array_equal(ours, theirs), field.name
    assert np.array_equal(loaded.privileged.rewards, data.privileged.rewards)
    assert loaded.annotator_specs == data.annotator_specs and loaded.num_actions is None
    with np.load(path) as f:
        arrays = dict(f)
    arrays["labels"] = arrays["labels"].copy()
    arrays["labels"][0] = 1.0 - arrays["labels"][0]
    np.savez(tmp_path / "bad.npz", **arrays)
    with pytest.raises(PreferenceDataError, match="content_sha256"):
        from_npz(tmp_path / "bad.npz")
    del arrays["pair_starts"]
    np.savez(tmp_path / "missing.npz", **arrays)
    with pytest.raises(PreferenceDataError, match="pair_starts"):
        from_npz(tmp_path / "missing.npz")


def _uni_rlhf_files(tmp_path, idx1, idx2, labels):
    paths = []
    for name, value in (("indices_1", idx1), ("indices_2", idx2), ("labels", labels)):
        path = tmp_path / name
        path.write_bytes(pickle.dumps(value))
        paths.append(path)
    return paths


def test_uni_rlhf_loader_maps_flat_indices_and_labels(tmp_path):
    n = 12
    terminals = np.zeros(n, dtype=bool)
    terminals[[4, 11]] = True  # episodes [0..4], [5..11]
    obs = np.arange(n, dtype=np.float32)[:, None]
    paths = _uni_rlhf_files(tmp_path, [0, 6, 2], np.array([5, 1, 8]), [0, 1, -1])
    data = from_uni_rlhf(
        *paths,
        observations=obs,
        actions=np.zeros((n, 1)),
        terminals=terminals,
        segment_length=3,
        expected_sha256={"labels": hashlib.sha256(paths[2].read_bytes()).hexdigest()},
    )
    assert data.episode_lengths.tolist() == [5, 7]
    assert data.pair_episodes.tolist() == [[0, 1], [1, 0], [0, 1]]
    assert data.pair_starts.tolist() == [[0, 0], [1, 1], [2, 3]]
    assert data.labels.tolist() == [1.0, 0.0, 0.5]  # 0 = first better, 1 = second better, -1 = equal
    with pytest.raises(PreferenceDataError, match="labels"):
        from_uni_rlhf(
            *paths,
            observations=obs,
            actions=np.zeros((n, 1)),
            terminals=terminals,
            segment_length=3,
            expected_sha256={"labels": "0" * 64},
        )
    bad = _uni_rlhf_files(tmp_path, [0, 3, 2], [5, 1, 8], [0, 1, -1])  # flat 3 + 3 crosses the episode end
    with pytest.raises(PreferenceDataError, match="indices_1: query 1's segment"):
        from_uni_rlhf(*bad, observations=obs, actions=np.zeros((n, 1)), terminals=terminals, segment_length=3)
    bad = _uni_rlhf_files(tmp_path, [0, 6, 2], [5, 1, 8], [0, 2, -1])
    with pytest.raises(PreferenceDataError, match="labels"):
        from_uni_rlhf(*bad, observations=obs, actions=np.zeros((n, 1)), terminals=terminals, segment_length=3)
    bad = _uni_rlhf_files(tmp_path, [0, 60, 2], [5, 1, 8], [0, 1, -1])
    with pytest.raises(PreferenceDataError, match="indices_1"):
        from_uni_rlhf(*bad, observations=obs, actions=np.zeros((n, 1)), terminals=terminals, segment_length=3)


def _minari_dataset(tmp_path, monkeypatch, rows, tamper=None):
    minari = pytest.importorskip("minari")
    import gymnasium as gym
    from minari.data_collector import EpisodeBuffer

    monkeypatch.setenv("MINARI_DATASETS_PATH", str(tmp_path))
    rng = np.random.default_rng(0)
    buffers = []
    for ep, length in enumerate([6, 3, 5]):
        buffers.append(
            EpisodeBuffer(
                id=ep,
                observations=rng.standard_normal((length + 1, 2)).astype(np.float32),
                actions=rng.integers(0, 4, length),
                rewards=list(rng.standard_normal(length)),
                terminations=[False] * (length - 1) + [True],
                truncations=[False] * length,
                infos={"cost": np.arange(length + 1, dtype=np.float64) % 2},
            )
        )
    dataset = minari.create_dataset_from_buffers(
        "test/prefs-v0",
        buffers,
        observation_space=gym.spaces.Box(-10, 10, (2,), np.float32),
        action_space=gym.spaces.Discrete(4),
        description="tiny preference test dataset",
    )
    text = "episode_1,start_1,episode_2,start_2,length,label,annotator\n" + "".join(
        ",".join(str(v) for v in row) + "\n" for row in rows
    )
    path = dataset.storage.data_path / "preferences.csv"
    path.write_text(text)
    sha = hashlib.sha256(path.read_bytes()).hexdigest()
    if tamper == "file":
        path.write_text(text + "0,0,2,0,4,0.5,0\n")
    dataset.storage.update_metadata(
        {
            "preference_schema_version": 1,
            "preference_file": "preferences.csv",
            "preference_sha256": sha,
            "preference_annotators": json.dumps([{"name": "oracle", "params": {}}]),
        }
    )
    return dataset, buffers


@pytest.mark.filterwarnings("ignore::UserWarning:minari.utils")
def test_from_minari_reads_episodes_in_flat_order_and_the_table(tmp_path, monkeypatch):
    dataset, buffers = _minari_dataset(tmp_path, monkeypatch, [(0, 2, 1, 0, 4, 0.25, 0), (2, 1, 0, 0, 4, 1.0, 0)])
    data = from_minari("test/prefs-v0")
    assert data.episode_lengths.tolist() == [6, 3, 5] and data.num_actions == 4
    np.testing.assert_array_equal(data.observations[6:9], buffers[1].observations[:-1])
    np.testing.assert_array_equal(data.actions[:6], buffers[0].actions)
    assert data.pair_episodes.tolist() == [[0, 1], [2, 0]] and data.pair_starts.tolist() == [[2, 0], [1, 0]]
    assert data.labels.tolist() == [0.25, 1.0] and data.segment_length == 4
    assert data.annotator_specs == ({"name": "oracle", "params": {}},)
    np.testing.assert_array_equal(data.privileged.costs[:6], np.arange(1, 7) % 2)  # step infos, reset dropped
    assert from_minari(dataset).num_pairs == 2
    # next observations: the following step's within an episode, the episode's T+1-th observation at its end
    expected = np.concatenate([b.observations[1:] for b in buffers])
    np.testing.assert_array_equal(data.next_observations(), expected)


@pytest.mark.parametrize(
    ("rows", "tamper", "field"),
    [
        ([(0, 2, 1, 0, 4, 0.25, 0)], "file", "preference_sha256"),
        ([(0, 2, 7, 0, 4, 0.25, 0)], None, "episode_2"),
        ([(0, 3, 1, 0, 4, 0.25, 0)], None, "pair_starts"),
        ([(0, 2, 1, 0, 4, "nan", 0)], None, "label: line 2 of .* holds .nan., outside"),
        ([(0, 2, 1, 0, 4, "x", 0)], None, "label"),
        ([(0, 2, 1, 0, 4, 0.5, 3)], None, "annotators"),
    ],
)
@pytest.mark.filterwarnings("ignore::UserWarning:minari.utils")
def test_from_minari_errors_name_the_field(tmp_path, monkeypatch, rows, tamper, field):
    _minari_dataset(tmp_path, monkeypatch, rows, tamper)
    with pytest.raises(PreferenceDataError, match=f"^{field}"):
        from_minari("test/prefs-v0")


@pytest.mark.filterwarnings("ignore::UserWarning:minari.utils")
def test_minari_to_relabelled_rewards_end_to_end(tmp_path, monkeypatch):
    import torch

    from drlhf_algos.reward import BradleyTerryConfig, MLPConfig, fit_bradley_terry, relabel

    rows = [(0, 2, 1, 0, 4, 0.25, 0), (2, 1, 0, 0, 4, 1.0, 0), (1, 0, 2, 0, 4, 0.0, 0)]
    _, buffers = _minari_dataset(tmp_path, monkeypatch, rows)
    data = from_minari("test/prefs-v0")
    model = fit_bradley_terry(data, BradleyTerryConfig(network=MLPConfig(8, 1), steps=5), seed=0)
    labels = relabel(model, data)
    assert labels.mean.shape == labels.std.shape == (6 + 3 + 5,)
    obs = torch.from_numpy(buffers[2].observations[3:4])[None]  # episode 2, step 3 = flat index 6 + 3 + 3
    act = torch.nn.functional.one_hot(torch.tensor([[int(buffers[2].actions[3])]]), 4).float()
    with torch.no_grad():
        assert labels.mean[12] == pytest.approx(float(model.predict(obs, act)[0]), abs=1e-6)
