"""Optimal policies of the expectation and the dynamic-CVaR objective on an :class:`EmpiricalMDP`, exactly.

- **Expectation** (CQL, CODAC ``expectation``): value iteration, ``Q(s, a) = sum_o p_o (r_o + gamma V(s'_o))``,
  ``V = max_a Q`` over the available actions, to a sup-norm change below ``tol``.
- **Dynamic CVaR** (CODAC ``cvar``, CODAC-HF): the fixed point the discrete learner's TD target aims at. Its
  target action at x' is ``argmax_a CVaR_alpha(Z(x', a))`` and its target distribution is that action's, so
  ``Z(x, a) = mixture_o [R_o + gamma Z(x'_o, pi(x'_o))]`` with ``pi`` greedy in CVaR_alpha of Z itself. Return
  distributions are held on a fine categorical support (:func:`~.mdp.return_support`, ``n_atoms`` atoms): each
  backup projects ``r + gamma z`` linearly onto the atoms (mean-preserving) and convolves with the discretised
  Gaussian reward; mass beyond the support folds onto its end atoms. Iterated until the policy is stable and the
  CDFs move less than ``tol``.

Both break ties by the first action, as ``argmax`` does in the learners.
"""

from __future__ import annotations

import dataclasses

import numpy as np
from scipy.signal import fftconvolve
from scipy.stats import norm

from .mdp import EmpiricalMDP, return_support

MAX_SWEEPS = 20_000


@dataclasses.dataclass(frozen=True)
class GreedyPolicy:
    """A stationary policy by its action scores (S, A) (-inf where unavailable); no context."""

    objective: str
    scores: np.ndarray  # (S, A)
    converged: bool

    def start(self, mdp: EmpiricalMDP):
        return None

    def action_scores(self, s: int, context) -> np.ndarray:
        return self.scores[s]

    def advance(self, context, reward: float):
        return None

    def value(self, mdp: EmpiricalMDP) -> float:
        """The objective's optimal value at the start state."""
        return float(self.scores[mdp.start].max())


def _masked(q: np.ndarray, available: np.ndarray) -> np.ndarray:
    return np.where(available, q, -np.inf)


def _state_values(q: np.ndarray, available: np.ndarray) -> np.ndarray:
    """max over available actions; 0 for a state with none (a dead end)."""
    return np.where(available.any(1), _masked(q, available).max(1), 0.0)


def solve_expectation(mdp: EmpiricalMDP, tol: float = 1e-10) -> GreedyPolicy:
    """Optimal Q of the expected discounted return, by value iteration."""
    pair = mdp.state * mdp.n_actions + mdp.action
    v = np.zeros(mdp.n_states)
    q = np.zeros(mdp.available.shape)
    for _ in range(MAX_SWEEPS):
        target = mdp.prob * (mdp.reward_mean + mdp.gamma * ~mdp.terminal * v[mdp.next_state])
        q = np.bincount(pair, target, minlength=q.size).reshape(q.shape)
        new = _state_values(q, mdp.available)
        change, v = np.max(np.abs(new - v)), new
        if change < tol:
            return GreedyPolicy("expectation", _masked(q, mdp.available), True)
    return GreedyPolicy("expectation", _masked(q, mdp.available), False)


def categorical_cvar(pmf: np.ndarray, atoms: np.ndarray, alpha: float) -> np.ndarray:
    """Lower-tail CVaR_alpha of categorical distributions pmf (..., K) on sorted atoms (K,), exactly."""
    below = np.cumsum(pmf, axis=-1) - pmf
    mass = np.clip(alpha - below, 0.0, pmf)
    return (mass * atoms).sum(-1) / alpha


def project(values: np.ndarray, probs: np.ndarray, atoms: np.ndarray) -> np.ndarray:
    """Linear (mean-preserving) projection of point masses ``probs`` at ``values`` (O, K) onto uniform ``atoms``
    (K,): each mass is split between its two neighbouring atoms; beyond the ends it goes to the end atom."""
    delta, k = atoms[1] - atoms[0], len(atoms)
    pos = np.clip((values - atoms[0]) / delta, 0.0, k - 1.0)
    low = np.minimum(np.floor(pos).astype(np.int64), k - 2)
    frac = pos - low
    out = np.zeros(values.shape[:-1] + (k,))
    rows = np.broadcast_to(np.arange(values.shape[0])[:, None], values.shape)
    np.add.at(out, (rows, low), probs * (1 - frac))
    np.add.at(out, (rows, low + 1), probs * frac)
    return out


def gaussian_smooth(pmf: np.ndarray, std: np.ndarray, delta: float) -> np.ndarray:
    """Each row of pmf (O, K) convolved with N(0, std_o^2) discretised on the atom spacing (CDF differences);
    mass pushed beyond the support folds onto its end atoms. Rows with std 0 are returned as they are."""
    noisy = std > 0
    if not noisy.any():
        return pmf
    half = int(np.ceil(6 * std.max() / delta))
    edges = (np.arange(-half, half + 2) - 0.5) * delta  # (2 half + 2,)
    kernel = np.diff(norm.cdf(edges[None, :] / np.where(noisy, std, 1.0)[:, None]), axis=1)
    kernel /= kernel.sum(1, keepdims=True)
    full = np.clip(fftconvolve(pmf[noisy], kernel[noisy], axes=1), 0.0, None)  # (O', K + 2 half)
    k = pmf.shape[1]
    out = pmf.copy()
    body = full[:, half : half + k].copy()
    body[:, 0] += full[:, :half].sum(1)
    body[:, -1] += full[:, half + k :].sum(1)
    out[noisy] = body / body.sum(1, keepdims=True) * pmf[noisy].sum(1, keepdims=True)
    return out


@dataclasses.dataclass(frozen=True)
class DynamicCVaR(GreedyPolicy):
    """The dynamic-CVaR fixed point: scores are CVaR_alpha of Z(s, a); ``pmf`` (S, A, K) on ``atoms`` (K,)."""

    pmf: np.ndarray = None
    atoms: np.ndarray = None


def solve_dynamic_cvar(mdp: EmpiricalMDP, alpha: float, n_atoms: int = 2048, tol: float = 1e-9) -> DynamicCVaR:
    """Return distributions of the policy greedy in CVaR_alpha of its own Z (see the module docstring)."""
    atoms = return_support(mdp, n_atoms)
    zero = project(np.zeros((1, 1)), np.ones((1, 1)), atoms)[0]
    state_pmf = np.tile(zero, (mdp.n_states, 1))  # Z of each state under the greedy action; dead ends stay at 0
    pair = mdp.state * mdp.n_actions + mdp.action
    alive = mdp.available.any(1)
    policy, converged, pmf = None, False, None
    for _ in range(MAX_SWEEPS):
        nxt = np.where(mdp.terminal[:, None], zero[None, :], state_pmf[mdp.next_state])  # (O, K)
        values = mdp.reward_mean[:, None] + mdp.gamma * np.where(mdp.terminal[:, None], 0.0, atoms[None, :])
        shifted = gaussian_smooth(project(values, nxt, atoms), mdp.reward_std, atoms[1] - atoms[0])
        pmf = np.zeros((mdp.n_states * mdp.n_actions, n_atoms))
        np.add.at(pmf, pair, mdp.prob[:, None] * shifted)
        pmf = pmf.reshape(mdp.n_states, mdp.n_actions, n_atoms)
        scores = _masked(categorical_cvar(pmf, atoms, alpha), mdp.available)
        new_policy = scores.argmax(1)
        new = np.where(alive[:, None], pmf[np.arange(mdp.n_states), new_policy], zero[None, :])
        change = np.max(np.abs(np.cumsum(new - state_pmf, axis=1)))
        stable = policy is not None and np.array_equal(new_policy, policy)
        state_pmf, policy = new, new_policy
        if stable and change < tol:
            converged = True
            break
    return DynamicCVaR("cvar", scores, converged, pmf=pmf, atoms=atoms)
