"""The tabular fixed point of discrete CQL(H) on an empirical MDP: what the conservative penalty does to the values.

The discrete learner (:class:`~drlhf_algos.offline.DiscreteCQL`) minimises, per critic, ``E_D[(Q(s, a) - y)^2] +
w E_D[tau logsumexp_b Q(s, b) / tau - Q(s, a)]``. With one free value per (s, a), its gradient at Q(s, b) is
``d(s) [2 pi(b|s) (Q(s, b) - T(s, b)) + w (softmax_b(Q(s, .) / tau) - pi(b|s))]``, ``pi`` the data's action
frequencies and ``T`` the Bellman backup of the max; it vanishes where

    Q(s, b) = T(s, b) - (w / 2) (softmax_b(Q(s, .) / tau) / pi(b|s) - 1),

with actions the data never takes at s pushed to minus infinity. At a branching state taken both ways equally
often, the penalty pulls the two values together (a softmax above the data's frequency lowers that value), so it
narrows the margin between paths without reordering it. :func:`solve_cql` finds that fixed point.
"""

from __future__ import annotations

import numpy as np

from .mdp import EmpiricalMDP, state_labels
from .objectives import MAX_SWEEPS, GreedyPolicy


def behaviour_frequencies(mdp: EmpiricalMDP, dataset) -> np.ndarray:
    """The data's action frequencies pi(a|s) (S, A) over ``mdp``'s states (0 for a state the data never acts in)."""
    s = np.searchsorted(mdp.labels, state_labels(dataset.observations))
    counts = np.bincount(s * mdp.n_actions + dataset.actions, minlength=mdp.available.size).reshape(mdp.available.shape)
    return counts / np.maximum(counts.sum(1, keepdims=True), 1)


def solve_cql(
    mdp: EmpiricalMDP,
    frequencies: np.ndarray,
    weight: float,
    temperature: float = 1.0,
    step: float = 0.2,
    tol: float = 1e-10,
) -> GreedyPolicy:
    """The fixed point above by damped iteration (``step`` of the way each sweep); ``weight`` 0 is value iteration.

    ``frequencies`` (S, A): :func:`behaviour_frequencies`. Scores are -inf where the data takes no action."""
    frequencies = np.asarray(frequencies, float)
    if frequencies.shape != mdp.available.shape:
        raise ValueError(f"frequencies must have shape {mdp.available.shape}, got {frequencies.shape}")
    if weight < 0 or temperature <= 0:
        raise ValueError(f"weight must be >= 0 and temperature > 0, got {weight} and {temperature}")
    pair = mdp.state * mdp.n_actions + mdp.action
    taken = mdp.available & (frequencies > 0)
    safe_freq = np.where(taken, frequencies, 1.0)
    q = np.zeros(mdp.available.shape)
    for _ in range(MAX_SWEEPS):
        masked = np.where(taken, q, -np.inf)
        top = np.where(taken.any(1), masked.max(1), 0.0)
        backup = mdp.prob * (mdp.reward_mean + mdp.gamma * ~mdp.terminal * top[mdp.next_state])
        target = np.bincount(pair, backup, minlength=q.size).reshape(q.shape)
        soft = np.where(taken, np.exp((masked - top[:, None]) / temperature), 0.0)
        soft /= np.maximum(soft.sum(1, keepdims=True), 1e-300)
        new = np.where(taken, target - weight / 2 * (soft / safe_freq - 1.0), 0.0)
        change = np.max(np.abs(new - q)[taken]) if taken.any() else 0.0
        q += step * (new - q)
        if change < tol:
            return GreedyPolicy("expectation", np.where(taken, q, -np.inf), True)
    return GreedyPolicy("expectation", np.where(taken, q, -np.inf), False)


def branching_margin(policy: GreedyPolicy, path: list[int], mdp: EmpiricalMDP) -> tuple[int, float] | None:
    """The first state of ``path`` (labels) with two or more scored actions, and the gap between its best two
    scores; None if the path never branches."""
    for label in path:
        s = mdp.index(label)
        scores = np.sort(policy.scores[s][np.isfinite(policy.scores[s])])[::-1]
        if len(scores) > 1:
            return int(label), float(scores[0] - scores[1])
    return None
