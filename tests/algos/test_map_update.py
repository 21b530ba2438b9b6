"""The MAP update of Eq. 8 against independent references: scipy's maximiser of Eq. 19, Newman's Eq. 26."""

import numpy as np
import pytest
import scipy.optimize
from scipy.stats import spearmanr

from drlhf_algos.reward import comparisons_from_labels, log_posterior, map_log_strengths


def _random_problem(seed, num_items=None, num_pairs=None):
    rng = np.random.default_rng(seed)
    n = int(num_items or rng.integers(3, 25))
    k = int(num_pairs if num_pairs is not None else rng.integers(0, 4 * n))
    i = rng.integers(0, n, k)
    j = (i + rng.integers(1, n, k)) % n
    winners, losers, weights = comparisons_from_labels(i, j, rng.random(k))
    return winners, losers, weights, rng.uniform(0.2, 5.0, n), rng.uniform(0.2, 5.0, n), rng


def _scipy_maximiser(winners, losers, weights, alpha, beta):
    """Newton-CG on Eq. 19 with its gradient (Eq. 20, in r = log s) and Hessian written out densely here."""
    n = alpha.size
    w = np.zeros((n, n))
    np.add.at(w, (winners, losers), weights)

    def objective(r):
        diff = r[:, None] - r[None, :]
        return -(np.sum(w * -np.logaddexp(0, -diff)) + np.sum(alpha * r - (alpha + beta) * np.logaddexp(0, r)))

    def gradient(r):
        p = 1 / (1 + np.exp(-(r[:, None] - r[None, :])))  # P(i beats j)
        g = w.sum(1) - ((w + w.T) * p).sum(1) + alpha - (alpha + beta) / (1 + np.exp(-r))
        return -g

    def hessian(r):
        p = 1 / (1 + np.exp(-(r[:, None] - r[None, :])))
        c = (w + w.T) * p * (1 - p)
        sig = 1 / (1 + np.exp(-r))
        return -(c - np.diag(c.sum(1) + (alpha + beta) * sig * (1 - sig)))

    res = scipy.optimize.minimize(
        objective, np.zeros(n), jac=gradient, hess=hessian, method="trust-exact", options={"gtol": 1e-13}
    )
    return res.x


@pytest.mark.parametrize("seed", range(12))
def test_fixed_point_is_the_scipy_maximiser_of_the_log_posterior(seed):
    winners, losers, weights, alpha, beta, rng = _random_problem(seed)
    result = map_log_strengths(winners, losers, weights, alpha, beta, init=rng.normal(0, 3, alpha.size), tol=1e-12)
    assert result.converged
    np.testing.assert_allclose(result.log_strengths, _scipy_maximiser(winners, losers, weights, alpha, beta), atol=1e-6)


@pytest.mark.parametrize("seed", range(8))
def test_posterior_never_decreases_across_iterations(seed):
    winners, losers, weights, alpha, beta, rng = _random_problem(seed, num_items=15, num_pairs=60)
    r = rng.normal(0, 4, alpha.size)
    values = [log_posterior(r, winners, losers, weights, alpha, beta)]
    for _ in range(60):
        r = map_log_strengths(winners, losers, weights, alpha, beta, init=r, tol=0, max_iterations=1).log_strengths
        values.append(log_posterior(r, winners, losers, weights, alpha, beta))
    assert np.all(np.diff(values) >= -1e-10 * np.abs(values[:-1]).max())
    assert values[-1] > values[0]


def _newman_eq26(w, iterations=5000):
    """Newman (2023) Eq. 26, in strengths, with a dense win matrix: the Beta(1,1) case written independently."""
    pi = np.ones(w.shape[0])
    for _ in range(iterations):
        total = pi[:, None] + pi[None, :]
        pi = (1 / (pi + 1) + (w * pi[None, :] / total).sum(1)) / (1 / (pi + 1) + (w.T / total).sum(1))
    return np.log(pi)


def test_uniform_prior_equals_newman_eq26():
    winners, losers, weights, _, _, _ = _random_problem(3, num_items=12, num_pairs=40)
    w = np.zeros((12, 12))
    np.add.at(w, (winners, losers), weights)
    ours = map_log_strengths(winners, losers, weights, 1.0, 1.0, num_items=12, tol=1e-13).log_strengths
    np.testing.assert_allclose(ours, _newman_eq26(w), atol=1e-9)


def test_recovers_true_ranking_on_synthetic_bradley_terry():
    rng = np.random.default_rng(0)
    n, k = 200, 8000
    true = rng.normal(0, 1.5, n)
    i = rng.integers(0, n, k)
    j = (i + rng.integers(1, n, k)) % n
    labels = (rng.random(k) < 1 / (1 + np.exp(true[j] - true[i]))).astype(float)
    r = map_log_strengths(*comparisons_from_labels(i, j, labels), 1.0, 1.0, num_items=n).log_strengths
    counts = np.bincount(np.concatenate([i, j]), minlength=n)
    well = counts >= 60
    assert well.sum() > 100
    assert spearmanr(r[well], true[well]).statistic >= 0.9


def test_never_compared_items_go_to_their_prior_log_odds_and_disconnected_parts_converge():
    # items 0-1 compared with each other, 2-3 with each other (two components), 4 never compared
    winners, losers, weights = comparisons_from_labels([0, 2], [1, 3], [0.8, 0.3])
    alpha, beta = np.array([1.0, 1.0, 2.0, 2.0, 3.0]), np.array([1.0, 1.0, 1.0, 1.0, 0.5])
    result = map_log_strengths(winners, losers, weights, alpha, beta, init=np.full(5, 7.0))
    assert result.converged
    assert result.log_strengths[4] == pytest.approx(np.log(3.0 / 0.5), abs=1e-9)
    np.testing.assert_allclose(result.log_strengths, _scipy_maximiser(winners, losers, weights, alpha, beta), atol=1e-6)


def test_all_tie_labels_give_equal_strengths():
    rng = np.random.default_rng(1)
    i = rng.integers(0, 10, 50)
    j = (i + rng.integers(1, 10, 50)) % 10
    result = map_log_strengths(*comparisons_from_labels(i, j, np.full(50, 0.5)), 1.0, 1.0, num_items=10)
    np.testing.assert_allclose(result.log_strengths, 0.0, atol=1e-9)


def test_extreme_strengths_do_not_overflow():
    # a huge number of wins, priors from tiny to huge, and starts far out in both directions
    winners, losers, weights = np.array([0, 1]), np.array([1, 2]), np.array([1e12, 1e12])
    alpha, beta = np.array([1e-6, 1.0, 1.0]), np.array([1e-6, 1.0, 1e6])
    results = []
    for init in (np.zeros(3), np.array([800.0, -800.0, 1e4])):
        with np.errstate(over="raise", invalid="raise"):
            result = map_log_strengths(winners, losers, weights, alpha, beta, init=init)
        assert np.all(np.isfinite(result.log_strengths))
        value = log_posterior(result.log_strengths, winners, losers, weights, alpha, beta)
        assert np.isfinite(value) and value >= log_posterior(init, winners, losers, weights, alpha, beta)
        results.append(result.log_strengths)
    assert results[0][0] > results[0][1] > results[0][2]
    np.testing.assert_allclose(results[0], results[1], atol=1e-3)  # ill-conditioned: slow, but one optimum


@pytest.mark.parametrize(
    ("kwargs", "message"),
    [
        ({"weights": np.array([np.nan])}, "weights"),
        ({"weights": np.array([-1.0])}, "weights"),
        ({"winners": np.array([5])}, "winners"),
        ({"losers": np.array([0])}, "coincide"),
        ({"alpha": np.array([0.0, 1.0])}, "alpha"),
        ({"beta": np.array([1.0, np.inf])}, "beta"),
    ],
)
def test_bad_input_names_the_field(kwargs, message):
    args = {
        "winners": np.array([0]),
        "losers": np.array([1]),
        "weights": np.array([1.0]),
        "alpha": np.ones(2),
        "beta": np.ones(2),
    }
    args.update(kwargs)
    with pytest.raises(ValueError, match=message):
        map_log_strengths(**args)


@pytest.mark.parametrize("labels", [[np.nan], [1.5], [-0.1]])
def test_nan_or_out_of_range_labels_are_rejected(labels):
    with pytest.raises(ValueError, match="labels"):
        comparisons_from_labels([0], [1], labels)
