"""Itemisation rules, per-draw centring and the literal Eq. 8 refinement."""

import numpy as np
import pytest

from drlhf_algos.preferences import PreferenceData
from drlhf_algos.preferences.synthetic import synthetic_preferences
from drlhf_algos.reward import DistributionalConfig
from drlhf_algos.reward.distributional import refined_returns
from drlhf_algos.reward.items import map_items, resolve_itemisation
from drlhf_algos.reward.map_update import comparisons_from_labels, eq8_iterations, map_log_strengths


def _one_step_data(observations, pairs, labels, discrete=False):
    """One-step episodes with the given observations; pairs of episode positions with labels."""
    obs = np.asarray(observations, np.float32)
    n, m = obs.shape[0], len(labels)
    return PreferenceData(
        observations=obs,
        actions=np.zeros(n, np.int64) if discrete else np.zeros((n, 1), np.float32),
        episode_lengths=np.ones(n, np.int64),
        terminations=np.ones(n, bool),
        truncations=np.zeros(n, bool),
        pair_episodes=np.array(pairs, np.int64),
        pair_starts=np.zeros((m, 2), np.int64),
        segment_length=1,
        labels=np.array(labels, float),
        annotators=np.zeros(m, np.int64),
        num_actions=2 if discrete else None,
    )


def test_auto_is_content_for_discrete_actions_and_radius_for_continuous():
    pairs, labels = [(0, 1), (1, 2)], [1.0, 0.0]
    assert resolve_itemisation(_one_step_data(np.eye(3), pairs, labels, discrete=True), "auto") == "content"
    assert resolve_itemisation(_one_step_data(np.eye(3), pairs, labels), "auto") == "radius"
    with pytest.raises(ValueError, match="itemisation"):
        resolve_itemisation(_one_step_data(np.eye(3), pairs, labels), "episode")


def test_radius_pools_near_duplicates_and_keeps_distant_segments_apart():
    # Episodes 0 and 1 nearly coincide, 2 is far; segments are standardised, so the radius is in units of the data's
    # spread: 0 and 1 differ by 1e-3 of it, 0 and 2 by about 1.5.
    obs = np.array([[0.0, 0.0], [1e-3, 0.0], [1.0, 1.0]])
    data = _one_step_data(obs, [(0, 2), (1, 2)], [1.0, 1.0])
    index, n = map_items(data, "radius", radius=0.05)
    assert n == 2 and index[0] == index[1] != index[2]
    index, n = map_items(data, "radius", radius=0.0)
    assert n == 3
    np.testing.assert_array_equal(map_items(data, "segment")[0], [0, 1, 2])
    with pytest.raises(ValueError, match="item_radius"):
        map_items(data, "radius", radius=-1.0)


def test_content_pools_only_bit_identical_segments():
    data = _one_step_data(np.eye(2)[[0, 0, 1]], [(0, 2), (1, 2)], [1.0, 1.0], discrete=True)
    index, n = map_items(data, "content")
    assert n == 2 and index[0] == index[1] != index[2]


def test_centred_draws_sum_to_zero_over_items_not_segments():
    data = _one_step_data(np.eye(3)[[0, 0, 1, 2]], [(0, 2), (1, 2), (2, 3), (0, 3)], [1.0, 1.0, 0.3, 0.8])
    items = map_items(data, "content")
    alpha, beta = np.array([3.0, 3.0, 1.0, 0.5]), np.array([1.0, 1.0, 2.0, 0.5])
    config = DistributionalConfig(target_samples=5)
    rng = np.random.default_rng(0)
    centred = refined_returns(data, alpha, beta, np.zeros(4), config, rng, items)
    first = [0, 2, 3]  # one segment of each item
    np.testing.assert_allclose(centred[:, first].sum(1), 0.0, atol=1e-9)
    assert np.abs(centred.sum(1)).max() > 1e-3  # the pooled item counts once, not twice
    uncentred = refined_returns(
        data,
        alpha,
        beta,
        np.zeros(4),
        DistributionalConfig(target_samples=5, centre_draws=False),
        np.random.default_rng(0),
        items,
    )
    np.testing.assert_allclose(centred, uncentred - uncentred[:, first].mean(1, keepdims=True), atol=1e-9)


def test_one_literal_iteration_is_eq8_in_strength_space():
    rng = np.random.default_rng(1)
    items_1, items_2 = rng.integers(0, 6, 40), rng.integers(0, 6, 40)
    keep = items_1 != items_2
    winners, losers, weights = comparisons_from_labels(items_1[keep], items_2[keep], rng.random(keep.sum()))
    alpha, beta, r = rng.uniform(0.5, 3, 6), rng.uniform(0.5, 3, 6), rng.normal(size=6)
    s = np.exp(r)
    num = alpha / (s + 1) + np.array(
        [
            sum(w * s[lo] / (s[i] + s[lo]) for wi, lo, w in zip(winners, losers, weights, strict=True) if wi == i)
            for i in range(6)
        ]
    )
    den = beta / (s + 1) + np.array(
        [
            sum(w / (s[i] + s[wi]) for wi, lo, w in zip(winners, losers, weights, strict=True) if lo == i)
            for i in range(6)
        ]
    )
    np.testing.assert_allclose(
        eq8_iterations(winners, losers, weights, alpha, beta, r, 1), np.log(num / den), rtol=1e-10
    )
    # Many iterations from different starts: all reach the MAP (Theorem 4.1), so the spread across starts vanishes.
    starts = rng.normal(scale=2.0, size=(4, 6))
    late = eq8_iterations(winners, losers, weights, alpha, beta, starts, 500)
    target = map_log_strengths(winners, losers, weights, alpha, beta, tol=1e-12).log_strengths
    np.testing.assert_allclose(late, np.broadcast_to(target, late.shape), atol=1e-6)


def test_literal_refinement_forgets_its_starts_and_perturb_and_map_keeps_spread():
    data = synthetic_preferences(num_episodes=20, episode_length=10, segment_length=5, num_pairs=200, seed=3)
    num_segments = data.segments.episodes.shape[0]
    ones = np.ones(num_segments)
    starts = np.random.default_rng(0).normal(size=(16, num_segments))
    literal = DistributionalConfig(target_samples=16, literal_refinement=True, map_iterations=50, itemisation="segment")
    spread_literal = refined_returns(data, ones, ones, starts, literal, np.random.default_rng(0)).std(0)
    perturbed = DistributionalConfig(target_samples=16, itemisation="segment")
    spread_perturbed = refined_returns(data, ones, ones, starts, perturbed, np.random.default_rng(0)).std(0)
    assert np.median(spread_literal) < 0.02 < 0.2 < np.median(spread_perturbed)
