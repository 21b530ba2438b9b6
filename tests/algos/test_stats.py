"""Bootstrap intervals, IQM and probability of improvement: coverage, hand-computed values, rliable's definitions."""

from __future__ import annotations

import math

import numpy as np
import pytest
from scipy.stats import mannwhitneyu, norm, t

from drlhf_algos.evaluation import worst_fraction_mean
from drlhf_algos.stats import (
    curve_band,
    cvar_statistic,
    expanded_confidence,
    iqm,
    iqm_interval,
    mean_statistic,
    probability_of_improvement,
    probability_of_improvement_interval,
    seed_episode_interval,
)


def _coverage(n_seeds: int, episodes: int, replications: int = 200) -> float:
    """Share of intervals that contain the true mean 0 of seeds ~ N(0, 1), episodes ~ N(seed mean, 1)."""
    rng = np.random.default_rng(2024)
    hits = 0
    for r in range(replications):
        data = [rng.normal(m, 1.0, episodes) for m in rng.normal(0.0, 1.0, n_seeds)]
        interval = seed_episode_interval(data, reps=2000, seed=r)
        hits += interval.low <= 0.0 <= interval.high
    return hits / replications


@pytest.mark.parametrize("n_seeds", [6, 10])
def test_the_interval_covers_a_known_mean_at_about_the_nominal_rate(n_seeds):
    # Not 4 seeds: no bootstrap interval reaches past the range of the seeds' figures, and the range of 4 draws
    # misses the mean with probability 2 * 0.5**4; measured coverage there is 0.89 (see drlhf_algos.stats).
    assert _coverage(n_seeds, episodes=30) >= 0.90


def test_expanded_level_matches_the_t_interval_width():
    # n = 4: sqrt(4/3) * t_{3, 0.975} = 3.6747, and 1 - 2 Phi(-3.6747) = 0.99976.
    assert expanded_confidence(0.95, 4) == pytest.approx(0.99976, abs=1e-5)
    assert expanded_confidence(0.95, 4) == pytest.approx(1 - 2 * norm.sf(math.sqrt(4 / 3) * t.ppf(0.975, 3)))
    assert 0.95 < expanded_confidence(0.95, 1000) < 0.951
    assert expanded_confidence(0.95, 1) == 0.95


@pytest.mark.parametrize("n", [1, 5, 10, 11, 100])
@pytest.mark.parametrize("worst", ["low", "high"])
def test_cvar_statistic_is_the_reports_cvar(n, worst):
    values = np.random.default_rng(n).normal(size=(3, n))
    batched = cvar_statistic(0.1, worst)(values)
    assert batched == pytest.approx([worst_fraction_mean(v, 0.1, worst) for v in values])


def test_cell_estimate_is_the_mean_over_seeds_of_the_per_run_statistic():
    per_seed = [[1.0, 2.0, 3.0, 10.0], [0.0, 0.0], [5.0]]
    interval = seed_episode_interval(per_seed, cvar_statistic(0.5, "low"), reps=500)
    assert interval.estimate == pytest.approx(np.mean([1.5, 0.0, 5.0]))
    assert interval.low <= interval.estimate <= interval.high
    mean = seed_episode_interval(per_seed, mean_statistic, reps=500)
    assert mean.estimate == pytest.approx(np.mean([4.0, 0.0, 5.0]))


def test_intervals_are_reproducible_from_their_seed():
    data = [np.arange(10.0), np.arange(10.0) + 3]
    assert seed_episode_interval(data, seed=3) == seed_episode_interval(data, seed=3)
    assert seed_episode_interval(data, seed=3) != seed_episode_interval(data, seed=4)


def test_constant_data_gives_a_point_interval_and_one_seed_resamples_episodes_only():
    flat = seed_episode_interval([[2.0] * 5] * 3, reps=200)
    assert (flat.low, flat.estimate, flat.high) == (2.0, 2.0, 2.0)
    one = seed_episode_interval([[0.0, 1.0]], reps=4000)
    assert one.low == 0.0 and one.high == 1.0  # the mean of two resampled episodes spans 0 .. 1


def test_wider_with_fewer_seeds_and_more_spread():
    rng = np.random.default_rng(0)
    few = seed_episode_interval([rng.normal(m, 1, 50) for m in (-1, 1, 0)])
    many = seed_episode_interval([rng.normal(m, 1, 50) for m in np.tile([-1, 1, 0], 10)])
    assert few.high - few.low > many.high - many.low


def test_iqm_hand_computed():
    assert iqm([[1, 2, 3, 4], [5, 6, 7, 8]]) == pytest.approx(4.5)  # pooled 1..8, trim 2 each side: mean(3, 4, 5, 6)
    assert iqm([[0.0, 1.0, 2.0, 100.0]]) == pytest.approx(1.5)  # the outlier is trimmed


def test_probability_of_improvement_hand_computed():
    # task 1: every X run beats every Y run (1); task 2: X = (1, 1) vs Y = (1, 2): ties count half, (0.5 + 0) / 2.
    x, y = [[3, 4], [1, 1]], [[1, 2], [1, 2]]
    assert probability_of_improvement(x, y) == pytest.approx((1.0 + 0.25) / 2)
    assert probability_of_improvement(y, x) == pytest.approx(1 - 0.625)
    assert probability_of_improvement([[1, 2, 3]], [[2]]) == pytest.approx(0.5)
    assert probability_of_improvement([[1, 5]], [[1, 5]]) == 0.5


def test_probability_of_improvement_is_rliables_mann_whitney_definition():
    rng = np.random.default_rng(1)
    x = [rng.integers(0, 5, 6).astype(float) for _ in range(3)]
    y = [rng.integers(0, 5, 4).astype(float) for _ in range(3)]
    pairs = zip(x, y, strict=True)
    expected = np.mean([mannwhitneyu(a, b, alternative="greater").statistic / (a.size * b.size) for a, b in pairs])
    assert probability_of_improvement(x, y) == pytest.approx(expected)


def test_aggregate_intervals_contain_their_estimate_and_are_stratified():
    rng = np.random.default_rng(5)
    tasks = [rng.normal(0, 1, 5), rng.normal(10, 1, 3)]  # ragged: tasks may differ in runs
    interval = iqm_interval(tasks, reps=2000)
    assert interval.low <= interval.estimate <= interval.high
    # Stratified: every replicate keeps 5 runs near 0 and 3 near 10, so the IQM never falls to a one-task value.
    assert interval.low > 1.0 and interval.high < 9.0
    same = probability_of_improvement_interval(tasks, tasks, reps=2000)
    assert same.estimate == 0.5 and same.low < 0.5 < same.high
    better = probability_of_improvement_interval([a + 100 for a in tasks], tasks, reps=500)
    assert (better.estimate, better.low, better.high) == (1.0, 1.0, 1.0)


def test_curve_band():
    curves = np.array([[0.0, 1.0, 2.0], [2.0, 3.0, 4.0], [1.0, 2.0, 3.0]])
    mean, low, high = curve_band(curves, reps=2000)
    np.testing.assert_allclose(mean, [1.0, 2.0, 3.0])
    assert (low <= mean).all() and (mean <= high).all() and (high - low > 0).all()
    np.testing.assert_allclose(high - low, (high - low)[0])  # curves differ by a shift: the same band everywhere
    single = curve_band(curves[:1], reps=100)
    np.testing.assert_array_equal(single[1], single[2])


@pytest.mark.parametrize(
    "call, message",
    [
        (lambda: seed_episode_interval([]), "per_seed: expected at least one"),
        (lambda: seed_episode_interval([[1.0], []]), r"per_seed\[1\]"),
        (lambda: seed_episode_interval([[1.0, np.nan]]), r"per_seed\[0\]"),
        (lambda: seed_episode_interval([[1.0]], confidence=1.0), "confidence"),
        (lambda: probability_of_improvement([[1.0]], [[1.0], [2.0]]), "same tasks"),
        (lambda: curve_band(np.zeros(3)), "curves"),
        (lambda: cvar_statistic(0.0), "fraction"),
    ],
)
def test_bad_input_names_the_field(call, message):
    with pytest.raises(ValueError, match=message):
        call()


def _fixtures():
    rng = np.random.default_rng(7)
    x, y = rng.normal(1, 1, (5, 3)), rng.normal(0, 1, (5, 3))  # (runs, tasks), rliable's layout
    return x, y, [list(col) for col in x.T], [list(col) for col in y.T]


def test_point_estimates_match_rliable_on_fixtures():
    metrics = pytest.importorskip("rliable.metrics")
    x, y, x_tasks, y_tasks = _fixtures()
    assert iqm(x_tasks) == pytest.approx(metrics.aggregate_iqm(x))
    assert probability_of_improvement(x_tasks, y_tasks) == pytest.approx(metrics.probability_of_improvement(x, y))


def test_iqm_interval_matches_rliable_on_fixtures():
    """Same resampling scheme, so the intervals agree up to bootstrap noise."""
    try:
        from rliable import library, metrics
    except Exception as err:  # rliable.library needs arch, which fails to import against some pandas releases
        pytest.skip(f"rliable.library is not importable here: {err!r:.80}")
    x, _, x_tasks, _ = _fixtures()
    ours = iqm_interval(x_tasks, reps=20000)
    _, theirs = library.get_interval_estimates(
        {"x": x}, lambda s: np.array([metrics.aggregate_iqm(s)]), reps=20000, random_state=np.random.RandomState(0)
    )
    np.testing.assert_allclose([ours.low, ours.high], theirs["x"][:, 0], atol=0.05)
