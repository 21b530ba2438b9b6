"""Static CVaR on an :class:`EmpiricalMDP` by dynamic programming over the threshold-augmented state (x, b).

Bäuerle & Ott (2011): ``CVaR_alpha(Z) = max_b {b - E[(b - Z)^+] / alpha}``, and for a fixed b the inner problem
``min_pi E[(b - Z)^+]`` is an MDP on (x, b) with ``b <- (b - r) / gamma``, since
``(b - r - gamma Z')^+ = gamma ((b - r) / gamma - Z')^+``. In Lim & Malik's terms (the library's
:mod:`drlhf_algos.offline.static_cvar`), ``W(x, b, a) = E[-(b - Z(x, b, a))^+]`` satisfies

    W(x, b, a) = sum_o p_o E_R[ gamma W(x'_o, b'_o) ]     (b'_o = (b - R) / gamma; -(b - R)^+ for terminal o)

with ``W(x', b') = W(x', b', pi(x', b'))``. The policy is the one the library acts with: ``pi(x, b) = argmax_a
W(x, b, a) + TIE_BREAK * M(x, b, a)``, M the mean of Z under pi (``tie_broken_score``), so the fixed point is that
of the discrete learner's target. At the start state, ``b0`` maximises ``max_a b + W(x0, b, a) / alpha`` over the
grid (``best_initial_threshold``) and the first action is pi(x0, b0); along a path b moves by the outcome's mean
reward, as the policy's threshold moves by the reward model's mean at evaluation.

W and M are held per state on a uniform grid of b (:func:`~.mdp.return_support`, ``n_grid`` points) and
interpolated linearly; beyond the grid W is extended exactly (constant below, where b is under every return; slope
-1 above, where b is over every return) and M is held constant. Gaussian rewards are integrated by Gauss-Hermite
quadrature with ``n_nodes`` nodes (one node where a reward is fixed).
"""

from __future__ import annotations

import dataclasses

import numpy as np

from drlhf_algos.offline.static_cvar import TIE_BREAK

from .mdp import EmpiricalMDP, return_support

MAX_SWEEPS = 5_000


def _interp(table: np.ndarray, states: np.ndarray, b: np.ndarray, grid: np.ndarray, slope_above: float):
    """table (S, G) at (states[o], b[o, ...]) by linear interpolation on the uniform grid, extended beyond it."""
    delta, g = grid[1] - grid[0], len(grid)
    pos = np.clip((b - grid[0]) / delta, 0.0, g - 1.0)
    low = np.minimum(np.floor(pos).astype(np.int64), g - 2)
    rows = states.reshape(states.shape + (1,) * (b.ndim - states.ndim))
    left, right = table[rows, low], table[rows, low + 1]
    return left + (pos - low) * (right - left) + slope_above * np.maximum(b - grid[-1], 0.0)


@dataclasses.dataclass(frozen=True)
class StaticCVaR:
    """W and M (S, A, G) on the threshold grid (G,); acts as the library's static-CVaR policy does."""

    objective = "static_cvar"
    w: np.ndarray
    m: np.ndarray
    grid: np.ndarray
    alpha: float
    gamma: float
    tie_break: float
    converged: bool

    def scores_at(self, s: int, b: float) -> tuple[np.ndarray, np.ndarray]:
        """(W, M) of every action at (s, b), (A,) each (-inf W where unavailable)."""
        available = np.isfinite(self.w[s, :, 0])
        b_arr = np.full(len(available), float(b))
        actions = np.arange(len(available))
        w = _interp(np.where(available[:, None], self.w[s], 0.0), actions, b_arr, self.grid, -1.0)
        m = _interp(self.m[s], actions, b_arr, self.grid, 0.0)
        return np.where(available, w, -np.inf), m

    def action_scores(self, s: int, context: float) -> np.ndarray:
        w, m = self.scores_at(s, context)
        return w + self.tie_break * np.where(np.isfinite(w), m, 0.0)

    def start(self, mdp: EmpiricalMDP) -> float:
        """b0: the grid point maximising ``max_a b + W(x0, b, a) / alpha``."""
        return float(self.grid[self._ru(mdp).argmax()])

    def _ru(self, mdp: EmpiricalMDP) -> np.ndarray:
        return (self.grid[None, :] + self.w[mdp.start] / self.alpha).max(0)

    def value(self, mdp: EmpiricalMDP) -> float:
        """The optimal CVaR_alpha of the return from the start state."""
        return float(self._ru(mdp).max())

    def advance(self, context: float, reward: float) -> float:
        return (context - reward) / self.gamma


def solve_static_cvar(
    mdp: EmpiricalMDP, alpha: float, n_grid: int = 1024, n_nodes: int = 24, tie_break: float = TIE_BREAK, tol=1e-9
) -> StaticCVaR:
    """The static-CVaR policy of the module docstring by value iteration on (x, b)."""
    grid = return_support(mdp, n_grid)
    noisy = mdp.reward_std > 0
    nodes, weights = np.polynomial.hermite_e.hermegauss(n_nodes if noisy.any() else 1)
    weights = weights / weights.sum()
    rewards = mdp.reward_mean[:, None] + np.where(noisy, mdp.reward_std, 0.0)[:, None] * nodes[None, :]  # (O, K)
    b_next = (grid[None, :, None] - rewards[:, None, :]) / mdp.gamma  # (O, G, K)
    terminal_w = -np.maximum(grid[None, :, None] - rewards[:, None, :], 0.0) @ weights  # (O, G)
    mean_r = rewards @ weights  # (O,): the reward means, up to quadrature
    dead_w = -np.maximum(grid, 0.0)  # return 0 from a state with no action
    alive = mdp.available.any(1)
    v_w = np.tile(dead_w, (mdp.n_states, 1))
    v_m = np.zeros((mdp.n_states, n_grid))
    pair = mdp.state * mdp.n_actions + mdp.action
    shape = (mdp.n_states * mdp.n_actions, n_grid)
    converged = False
    for _ in range(MAX_SWEEPS):
        cont_w = mdp.gamma * _interp(v_w, mdp.next_state, b_next, grid, -1.0) @ weights
        cont_m = mean_r[:, None] + mdp.gamma * _interp(v_m, mdp.next_state, b_next, grid, 0.0) @ weights
        out_w = np.where(mdp.terminal[:, None], terminal_w, cont_w)
        out_m = np.where(mdp.terminal[:, None], mean_r[:, None], cont_m)
        w, m = np.zeros(shape), np.zeros(shape)
        np.add.at(w, pair, mdp.prob[:, None] * out_w)
        np.add.at(m, pair, mdp.prob[:, None] * out_m)
        w = np.where(mdp.available[..., None], w.reshape(mdp.n_states, mdp.n_actions, n_grid), -np.inf)
        m = m.reshape(w.shape)
        best = (w + tie_break * np.where(np.isfinite(w), m, 0.0)).argmax(1)  # (S, G)
        new_w = np.where(alive[:, None], np.take_along_axis(w, best[:, None], 1)[:, 0], dead_w[None, :])
        new_m = np.where(alive[:, None], np.take_along_axis(m, best[:, None], 1)[:, 0], 0.0)
        change = max(np.max(np.abs(new_w - v_w)), np.max(np.abs(new_m - v_m)))
        v_w, v_m = new_w, new_m
        if change < tol:
            converged = True
            break
    return StaticCVaR(w, m, grid, float(alpha), mdp.gamma, float(tie_break), converged)
