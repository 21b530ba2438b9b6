"""The MAP update of Eq. 8: Bradley-Terry strengths under a per-item Beta prior, over plain numpy arrays.

Items have strengths ``s_i = exp(r_i)``. Comparison ``c`` says ``winners[c]`` beat ``losers[c]`` with weight
``weights[c]`` (a soft label ``p`` of a pair ``(i, j)`` is two comparisons: ``i`` beats ``j`` with weight ``p`` and
``j`` beats ``i`` with weight ``1 - p``, so a tie counts ½ to each side; see :func:`comparisons_from_labels`).
Item ``i`` carries a ``Beta(alpha_i, beta_i)`` prior on ``phi_i = s_i / (1 + s_i)``, its probability of beating a
player of strength 1: the prior acts as ``alpha_i`` fictitious wins and ``beta_i`` fictitious losses against such a
player. The update (Eq. 8, Appendix A Eq. 22) is

    s_i' = [alpha_i/(s_i+1) + sum_j w_ij s_j/(s_i+s_j)] / [beta_i/(s_i+1) + sum_j w_ji/(s_i+s_j)].

With ``alpha = beta = 1`` it is Newman (2023) Eq. 26, i.e. D-RLHF-Uniform.

Log-space form used here (every term is a bounded sigmoid, so no strength is ever exponentiated)::

    r_i' = r_i + log[alpha_i sig(-r_i) + sum_c:win(i) w_c sig(r_l - r_w)]
               - log[beta_i  sig( r_i) + sum_c:loss(i) w_c sig(r_l - r_w)]

One sigmoid per comparison and two ``np.bincount`` sums per iteration; all items update at once (Jacobi). Theorem
4.1's proof covers one-item-at-a-time updates. Here large simultaneous steps (some ``|r' - r| > 0.5``) are checked
against the posterior and halved where they would lower it (smaller steps are not checked: they were monotone in
every test, but that is not proven), and after each step every connected component of the comparison graph is moved
to its best common shift, which removes the slow mode of plain Eq. 8 (tens of iterations instead of hundreds). The
posterior of Eq. 19 is strictly concave in ``r`` when every ``alpha_i, beta_i > 0``, so the maximiser exists and is
unique for any comparison graph, disconnected or not, and a never-compared item goes to ``log(alpha_i / beta_i)``.
No geometric-mean normalisation is applied: the prior already fixes the scale (the strength-1 reference player), and
renormalising would move the iterate off the MAP.
"""

from __future__ import annotations

from typing import NamedTuple

import numpy as np

__all__ = ["MapResult", "comparisons_from_labels", "eq8_iterations", "log_posterior", "map_log_strengths"]


class MapResult(NamedTuple):
    """Outcome of :func:`map_log_strengths`."""

    log_strengths: np.ndarray  # (num_items,) r_i = log s_i
    iterations: int  # iterations run
    converged: bool  # max |r' - r| fell below tol
    max_change: float  # max |r' - r| at the last iteration


def _log_add_exp(a: np.ndarray, b: np.ndarray) -> np.ndarray:
    """``log(exp(a) + exp(b))`` for ``a`` finite, ``b`` finite or -inf (faster than ``np.logaddexp``)."""
    return np.maximum(a, b) + np.log1p(np.exp(-np.abs(a - b)))


def _log_sigmoid(x: np.ndarray) -> np.ndarray:
    """``log(1 / (1 + exp(-x)))`` without overflow."""
    return np.minimum(x, 0.0) - np.log1p(np.exp(-np.abs(x)))


def comparisons_from_labels(
    items_1: np.ndarray, items_2: np.ndarray, labels: np.ndarray
) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """Turn soft-labelled pairs into weighted (winner, loser) comparisons.

    ``labels[k]`` is the probability that ``items_1[k]`` is preferred. Returns ``winners, losers, weights`` of length
    ``2 K``: ``(items_1, items_2, labels)`` followed by ``(items_2, items_1, 1 - labels)``. Zero weights are kept (they
    contribute nothing).
    """
    items_1, items_2 = np.asarray(items_1, dtype=np.int64), np.asarray(items_2, dtype=np.int64)
    labels = np.asarray(labels, dtype=np.float64)
    if not (items_1.shape == items_2.shape == labels.shape and labels.ndim == 1):
        raise ValueError(
            f"items_1, items_2, labels must be 1-D of one length, got {items_1.shape}, {items_2.shape}, {labels.shape}"
        )
    if not np.all(np.isfinite(labels)) or np.any((labels < 0) | (labels > 1)):
        raise ValueError("labels must be finite and in [0, 1]")
    winners = np.concatenate([items_1, items_2])
    losers = np.concatenate([items_2, items_1])
    return winners, losers, np.concatenate([labels, 1.0 - labels])


def _validate(winners, losers, weights, alpha, beta, num_items):
    winners, losers = np.asarray(winners), np.asarray(losers)
    weights = np.asarray(weights, dtype=np.float64)
    if not (winners.ndim == losers.ndim == weights.ndim == 1 and winners.shape == losers.shape == weights.shape):
        raise ValueError(
            f"winners, losers, weights must be 1-D of one length, got {winners.shape}, {losers.shape}, {weights.shape}"
        )
    for name, idx in (("winners", winners), ("losers", losers)):
        if idx.size and not np.issubdtype(idx.dtype, np.integer):
            raise ValueError(f"{name} must hold integer item indices, got dtype {idx.dtype}")
        if idx.size and (idx.min() < 0 or idx.max() >= num_items):
            raise ValueError(f"{name} holds item indices outside [0, {num_items})")
    if not np.all(np.isfinite(weights)) or np.any(weights < 0):
        raise ValueError("weights must be finite and >= 0")
    if np.any(winners == losers):
        raise ValueError(f"winners and losers coincide at comparison {int(np.argmax(winners == losers))}")
    out = []
    for name, value in (("alpha", alpha), ("beta", beta)):
        arr = np.broadcast_to(np.asarray(value, dtype=np.float64), (num_items,))
        if not np.all(np.isfinite(arr)) or np.any(arr <= 0):
            raise ValueError(f"{name} must be finite and > 0 for every item")
        out.append(arr)
    return winners.astype(np.int64), losers.astype(np.int64), weights, out[0], out[1]


def log_posterior(log_strengths, winners, losers, weights, alpha, beta) -> float:
    """Eq. 19 without its constant ``-sum log B(alpha_i, beta_i)``, evaluated in log space.

    ``sum_c w_c (r_w - log(s_w + s_l)) + sum_i (alpha_i r_i - (alpha_i + beta_i) log(1 + s_i))``.
    """
    r = np.asarray(log_strengths, dtype=np.float64)
    winners, losers, weights, alpha, beta = _validate(winners, losers, weights, alpha, beta, r.shape[0])
    likelihood = np.sum(weights * _log_sigmoid(r[winners] - r[losers]))
    prior = np.sum(alpha * r - (alpha + beta) * np.logaddexp(0.0, r))
    return float(likelihood + prior)


class _Posterior:
    """Eq. 19 (up to a constant) and the Eq. 8 log-space step; the comparison pass is shared and shift-invariant."""

    def __init__(self, winners, losers, weights, alpha, beta, num_items):
        self.winners, self.losers, self.weights, self.num_items = winners, losers, weights, num_items
        self.alpha, self.beta = alpha, beta
        self.log_alpha, self.log_beta = np.log(alpha), np.log(beta)
        self.components = _components(winners, losers, weights, num_items)

    def comparisons(self, r: np.ndarray, likelihood: bool = False) -> tuple[float | None, np.ndarray, np.ndarray]:
        """Log of each item's summed win / loss terms (the O(C) part; unchanged by shifting r), and optionally the
        likelihood ``sum_c w_c log sig(r_w - r_l)``."""
        margin = r[self.winners] - r[self.losers]
        with np.errstate(over="ignore"):  # exp overflows to inf for a hopeless upset: the term is then exactly 0
            # P(loser beats winner) = s_l / (s_w + s_l); the same term enters the winner's numerator and the
            # loser's denominator of Eq. 8.
            term = self.weights / (1.0 + np.exp(margin))
        with np.errstate(divide="ignore"):  # an item without wins (losses) gives log 0 = -inf, absorbed below
            log_wins = np.log(np.bincount(self.winners, term, minlength=self.num_items))
            log_losses = np.log(np.bincount(self.losers, term, minlength=self.num_items))
        value = float(np.dot(self.weights, _log_sigmoid(margin))) if likelihood else None
        return value, log_wins, log_losses

    def prior_terms(self, r: np.ndarray) -> np.ndarray:
        """Per-item prior term ``alpha_i r_i - (alpha_i + beta_i) log(1 + s_i)`` of Eq. 19."""
        return self.alpha * r - (self.alpha + self.beta) * (r - _log_sigmoid(r))

    def prior(self, r: np.ndarray) -> float:
        return float(np.sum(self.prior_terms(r)))

    def direction(self, r, log_wins, log_losses) -> np.ndarray:
        """Eq. 8's log-space step; the prior terms keep both logs finite however large |r| gets."""
        log_numerator = _log_add_exp(self.log_alpha + _log_sigmoid(-r), log_wins)
        log_denominator = _log_add_exp(self.log_beta + _log_sigmoid(r), log_losses)
        return log_numerator - log_denominator

    def shifted(self, r: np.ndarray, newton_steps: int = 1) -> np.ndarray:
        """``r`` with each connected component moved towards the common shift that maximises the prior.

        Newton steps on the concave 1-D prior of each component, clipped to +-1 (a trust region, as saturated
        sigmoids make plain Newton overshoot), kept per component only where they raise that component's prior.
        """
        shift = np.zeros(self.components.max(initial=-1) + 1)
        for _ in range(newton_steps):
            p = np.exp(_log_sigmoid(r + shift[self.components]))
            grad = np.bincount(self.components, self.alpha - (self.alpha + self.beta) * p, minlength=shift.size)
            curv = np.bincount(self.components, (self.alpha + self.beta) * p * (1 - p), minlength=shift.size)
            shift += np.clip(grad / np.maximum(curv, 1e-300), -1.0, 1.0)
        candidate = r + shift[self.components]
        gain = np.bincount(self.components, self.prior_terms(candidate) - self.prior_terms(r), minlength=shift.size)
        return np.where(gain[self.components] > 0, candidate, r)


def _components(winners, losers, weights, num_items) -> np.ndarray:
    from scipy.sparse import coo_matrix
    from scipy.sparse.csgraph import connected_components

    keep = weights > 0
    graph = coo_matrix((np.ones(keep.sum()), (winners[keep], losers[keep])), shape=(num_items, num_items))
    return connected_components(graph, directed=False)[1]


_CHECKED_STEP = 0.5  # steps with some |r' - r| above this are checked against the posterior (see _safeguarded_step)


def _safeguarded_step(post: _Posterior, r: np.ndarray, direction: np.ndarray):
    """``r + eta * direction`` with eta halved from 1 until the posterior does not drop.

    ``direction_i = log numerator_i - log denominator_i`` has the sign of the posterior's gradient
    ``numerator_i - denominator_i``, so it is an ascent direction and a small enough eta always raises the
    posterior. Theorem 4.1's proof covers one-item-at-a-time updates; updating all items at once can overshoot when
    steps are large (far from the optimum, e.g. from an extreme start), which is where this check runs.
    """
    likelihood, _, _ = post.comparisons(r, likelihood=True)
    value, eta = likelihood + post.prior(r), 1.0
    while True:
        candidate = r + eta * direction
        likelihood, log_wins, log_losses = post.comparisons(candidate, likelihood=True)
        if likelihood + post.prior(candidate) >= value - 1e-12 * (abs(value) + 1.0) or eta < 1e-6:
            return candidate, log_wins, log_losses
        eta *= 0.5


def map_log_strengths(
    winners,
    losers,
    weights,
    alpha,
    beta,
    *,
    num_items: int | None = None,
    init: np.ndarray | None = None,
    tol: float = 1e-10,
    max_iterations: int = 10_000,
) -> MapResult:
    """Iterate Eq. 8 from ``init`` (default all zeros) until ``max |r' - r| < tol`` or ``max_iterations``.

    Args:
        winners, losers: (C,) int item indices of each comparison (``winners[c]`` beat ``losers[c]``).
        weights: (C,) float >= 0, how often (or how strongly) that outcome was observed.
        alpha, beta: scalars or (num_items,) floats > 0, the per-item Beta prior parameters.
        num_items: number of items; default ``len(alpha)`` if an array, else ``1 + max index``.
        init: (num_items,) starting log-strengths; any finite start converges to the same maximiser (Theorem 4.1).
        tol: stop when the largest change of a log-strength is below this.
        max_iterations: stop after this many iterations (``K`` of Algorithm 1); ``tol=0`` runs exactly ``K``.

    Returns:
        :class:`MapResult` with the log-strengths ``r`` (the MAP segment rewards of Eq. 8).
    """
    if num_items is None:
        sizes = [np.size(a) for a in (alpha, beta) if np.ndim(a) > 0]
        idx_max = max(int(np.max(winners, initial=-1)), int(np.max(losers, initial=-1)))
        num_items = sizes[0] if sizes else idx_max + 1
    winners, losers, weights, alpha, beta = _validate(winners, losers, weights, alpha, beta, num_items)
    r = np.zeros(num_items) if init is None else np.array(init, dtype=np.float64).reshape(num_items)
    if not np.all(np.isfinite(r)):
        raise ValueError("init must be finite")
    post = _Posterior(winners, losers, weights, alpha, beta, num_items)
    _, log_wins, log_losses = post.comparisons(r)
    change, iteration = np.inf, 0
    for iteration in range(1, max_iterations + 1):  # noqa: B007 - a loop over iterations, not comparisons
        direction = post.direction(r, log_wins, log_losses)
        if np.max(np.abs(direction), initial=0.0) > _CHECKED_STEP:
            candidate, log_wins, log_losses = _safeguarded_step(post, r, direction)
        else:
            candidate = r + direction
            _, log_wins, log_losses = post.comparisons(candidate)
        # The likelihood is invariant to shifting a connected component; only the prior pins that shift, which makes
        # plain Eq. 8 crawl along it. Moving each component to its best shift (O(items); the likelihood and the
        # comparison sums are unchanged) removes that slow mode; it is the Beta-prior analogue of Newman's
        # geometric-mean normalisation and is kept only where it raises the posterior.
        candidate = post.shifted(candidate)
        change = float(np.max(np.abs(candidate - r), initial=0.0))
        r = candidate
        if change < tol:
            break
    return MapResult(r, iteration, bool(change < tol), change)


def eq8_iterations(winners, losers, weights, alpha, beta, init, iterations: int, *, num_items: int | None = None):
    """Exactly ``iterations`` plain Jacobi steps of Eq. 8 from ``init`` (Algorithm 1 line 9 as printed).

    No step check and no component shift (unlike :func:`map_log_strengths`): the literal refinement, for measuring
    how fast it forgets its start. ``init`` is (num_items,) or (D, num_items) for D starts at once.
    """
    init = np.asarray(init, dtype=np.float64)
    num_items = init.shape[-1] if num_items is None else num_items
    winners, losers, weights, alpha, beta = _validate(winners, losers, weights, alpha, beta, num_items)
    post = _Posterior(winners, losers, weights, alpha, beta, num_items)
    rows = np.array(init.reshape(-1, num_items))
    for row in rows:
        for _ in range(iterations):
            _, log_wins, log_losses = post.comparisons(row)
            row += post.direction(row, log_wins, log_losses)
    return rows.reshape(init.shape)
