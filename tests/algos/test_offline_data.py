"""Offline dataset arrays and reward sources: shapes, validation, returns-to-go, fresh Gaussian draws."""

import numpy as np
import pytest

from drlhf_algos.offline import (
    FixedRewards,
    GaussianRewards,
    MeanRewards,
    OfflineDataset,
    RewardSource,
)
from drlhf_algos.offline.static_cvar import threshold_range_from_data


def _dataset(n=6, discrete=False, truncations=None):
    obs = np.arange(n * 2, dtype=np.float32).reshape(n, 2)
    actions = np.arange(n) % 3 if discrete else np.zeros((n, 1))
    terminals = np.zeros(n, bool)
    terminals[2] = True  # episodes: 0..2 (terminated), 3..5 (ends with the data)
    return OfflineDataset(obs, actions, obs + 1, terminals, truncations)


def test_batch_looks_up_transitions_by_flat_index():
    dataset = _dataset(discrete=True)
    batch = dataset.batch(np.array([4, 2]), np.array([0.5, -1.0]))
    assert batch.observations.tolist() == [[8.0, 9.0], [4.0, 5.0]]
    assert batch.actions.tolist() == [1, 2] and batch.terminals.tolist() == [0.0, 1.0]
    assert batch.indices.tolist() == [4, 2] and batch.rewards.tolist() == [0.5, -1.0]
    assert dataset.discrete and dataset.action_dim == 3 and dataset.obs_dim == 2


def test_returns_to_go_restart_at_episode_ends():
    truncations = np.zeros(6, bool)
    truncations[4] = True
    rtg = _dataset(truncations=truncations).returns_to_go(np.ones(6), gamma=0.5)
    assert rtg.tolist() == [1.75, 1.5, 1.0, 1.5, 1.0, 1.0]


def test_threshold_range_spans_the_returns_to_go_with_a_margin():
    low, high = threshold_range_from_data(_dataset(), np.array([0.0, 0.0, -10.0, 0.0, 0.0, 0.0]), gamma=1.0)
    assert (low, high) == pytest.approx((-11.0, 1.0))


@pytest.mark.parametrize(
    ("kwargs", "match"),
    [
        ({"observations": np.zeros((3, 2, 2))}, "observations must have shape"),
        ({"next_observations": np.zeros((2, 2))}, "next_observations has 2 rows"),
        ({"actions": np.array([0, -1, 1])}, "discrete actions"),
        ({"terminals": np.zeros(4)}, r"terminals must have shape \(3,\)"),
        ({"observations": np.full((3, 2), np.nan)}, "observations contains non-finite"),
    ],
)
def test_dataset_rejects_bad_arrays_naming_the_field(kwargs, match):
    arrays = dict(
        observations=np.zeros((3, 2)),
        actions=np.zeros((3, 1)),
        next_observations=np.zeros((3, 2)),
        terminals=np.zeros(3, bool),
    )
    with pytest.raises(ValueError, match=match):
        OfflineDataset(**{**arrays, **kwargs})


def test_fixed_and_mean_rewards_are_deterministic():
    mean, std = np.array([1.0, -2.0, 0.5]), np.array([0.1, 0.2, 0.0])
    rng, idx = np.random.default_rng(0), np.array([2, 0, 0])
    assert FixedRewards(mean)(idx, rng).tolist() == [0.5, 1.0, 1.0]
    assert MeanRewards(mean, std)(idx, rng).tolist() == [0.5, 1.0, 1.0]
    assert all(isinstance(s, RewardSource) for s in (FixedRewards(mean), GaussianRewards(mean, std)))


def test_gaussian_rewards_are_fresh_per_call_with_the_model_statistics():
    mean, std = np.array([1.0, -2.0, 0.0]), np.array([0.5, 2.0, 0.0])
    source, rng = GaussianRewards(mean, std), np.random.default_rng(0)
    idx = np.array([0, 1])
    first, second = source(idx, rng), source(idx, rng)
    assert not np.array_equal(first, second)
    draws = source(np.repeat(np.arange(3), 20_000), rng).reshape(3, 20_000)
    assert draws.mean(1) == pytest.approx(mean, abs=4 * 2.0 / np.sqrt(20_000))
    assert draws.std(1) == pytest.approx(std, rel=0.03, abs=1e-6)
    assert np.all(draws[2] == 0.0)  # zero std: the mean itself
    assert source.expected.tolist() == mean.tolist()


@pytest.mark.parametrize(
    ("make", "match"),
    [
        (lambda: GaussianRewards(np.zeros(3), np.zeros(2)), "std has shape"),
        (lambda: GaussianRewards(np.zeros(3), -np.ones(3)), "std must be non-negative"),
        (lambda: MeanRewards(np.array([np.nan]), np.zeros(1)), "mean contains non-finite"),
        (lambda: FixedRewards(np.zeros((2, 2))), r"rewards must have shape \(N,\)"),
    ],
)
def test_reward_sources_reject_bad_arrays(make, match):
    with pytest.raises(ValueError, match=match):
        make()
