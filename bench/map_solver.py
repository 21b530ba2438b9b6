"""MAP solver benchmark: 10k segments, 100k comparisons, side by side in one run.

Compares ``drlhf_algos.reward.map_log_strengths`` (Eq. 8 with alpha = beta = 1, i.e. Newman 2023 Eq. 26) with
(a) ``choix.lsr_pairwise``, choix's fastest pairwise fitter (run once: it takes seconds), and (b) a bare numpy
Newman Eq. 26 loop in strength space (``np.bincount``), both run to max |change of log-strength| < 1e-10.
Prints times, iterations and ratios; the last line is the speed-up over choix.

Run: ``PYTHONPATH=. python bench/map_solver.py``
"""

from __future__ import annotations

import time

import numpy as np

from drlhf_algos.reward import log_posterior, map_log_strengths

NUM_ITEMS, NUM_COMPARISONS, TOL, REPEATS = 10_000, 100_000, 1e-10, 7


def problem(seed: int = 0):
    rng = np.random.default_rng(seed)
    true = rng.normal(0.0, 1.0, NUM_ITEMS)
    i = rng.integers(0, NUM_ITEMS, NUM_COMPARISONS)
    j = (i + rng.integers(1, NUM_ITEMS, NUM_COMPARISONS)) % NUM_ITEMS
    first_wins = rng.random(NUM_COMPARISONS) < 1.0 / (1.0 + np.exp(true[j] - true[i]))
    return np.where(first_wins, i, j), np.where(first_wins, j, i)


def bare_newman(winners, losers, tol=TOL, max_iterations=100_000):
    """Newman (2023) Eq. 26 (alpha = beta = 1), strengths, one comparison per row, no extras."""
    pi = np.ones(NUM_ITEMS)
    for iteration in range(1, max_iterations + 1):  # noqa: B007 - reported after the loop
        total = pi[winners] + pi[losers]
        prior = 1.0 / (pi + 1.0)
        num = prior + np.bincount(winners, pi[losers] / total, minlength=NUM_ITEMS)
        den = prior + np.bincount(losers, 1.0 / total, minlength=NUM_ITEMS)
        new = num / den
        change = np.max(np.abs(np.log(new) - np.log(pi)))
        pi = new
        if change < tol:
            break
    return np.log(pi), iteration


def timed(fn):
    start = time.perf_counter()
    out = fn()
    return time.perf_counter() - start, out


def main() -> None:
    import choix

    winners, losers = problem()
    weights = np.ones(NUM_COMPARISONS)
    ours_s, bare_s = np.inf, np.inf
    for _ in range(REPEATS):  # interleaved, best of REPEATS: the machine is shared, single runs see load spikes
        t, ours = timed(lambda: map_log_strengths(winners, losers, weights, 1.0, 1.0, num_items=NUM_ITEMS, tol=TOL))
        ours_s = min(ours_s, t)
        t, (bare, bare_iters) = timed(lambda: bare_newman(winners, losers))
        bare_s = min(bare_s, t)
    pairs = np.stack([winners, losers], axis=1)
    choix_s, choix_params = timed(lambda: choix.lsr_pairwise(NUM_ITEMS, pairs, alpha=1e-4))

    def post(r):
        return log_posterior(r, winners, losers, weights, 1.0, 1.0)

    print(f"problem: {NUM_ITEMS} items, {NUM_COMPARISONS} comparisons, tol {TOL:g} (machine shared and loaded)")
    print(
        f"ours   map_log_strengths: {ours_s:8.3f} s  {ours.iterations:5d} it  converged={ours.converged} "
        f"last change {ours.max_change:.1e}  log-posterior {post(ours.log_strengths):.6f}"
    )
    print(
        f"bare   numpy Newman 26  : {bare_s:8.3f} s  {bare_iters:5d} it  log-posterior {post(bare):.6f}  "
        f"max |ours - bare| {np.max(np.abs(ours.log_strengths - bare)):.1e}"
    )
    print(
        f"choix  lsr_pairwise     : {choix_s:8.3f} s  (ML without the Beta prior; Spearman with ours "
        f"{np.corrcoef(np.argsort(np.argsort(choix_params)), np.argsort(np.argsort(ours.log_strengths)))[0, 1]:.4f})"
    )
    print(f"per-iteration time ours / bare: {(ours_s / ours.iterations) / (bare_s / bare_iters):.2f}")
    print(f"time to 1e-10 ours / bare (goal <= 2): {ours_s / bare_s:.3f}")
    print(f"speed-up over choix (goal >= 100): {choix_s / ours_s:.1f}")


if __name__ == "__main__":
    main()
