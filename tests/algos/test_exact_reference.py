"""The exact reference on MDPs solved by hand, and against sigma_check's closed form on Gaussian paths."""

from __future__ import annotations

import math

import numpy as np
import pytest

from drlhf_algos.methods.sigma_check import PathWeights, sigma_for_switch
from drlhf_algos.offline import OfflineDataset
from drlhf_algos.reference import (
    EmpiricalMDP,
    follows,
    nominal_path,
    path_distribution,
    solve_dynamic_cvar,
    solve_expectation,
    solve_static_cvar,
)


def _dataset(episodes):
    """OfflineDataset, rewards (N,) and stds (N,) from episodes of (s, a, r, s'[, std]) steps with integer states;
    the last step of each episode terminates."""
    obs, act, nxt, term, rew, std = [], [], [], [], [], []
    for episode in episodes:
        for i, step in enumerate(episode):
            s, a, r, s_next = step[:4]
            obs.append([s]), act.append(a), rew.append(r), nxt.append([s_next]), term.append(i == len(episode) - 1)
            std.append(step[4] if len(step) > 4 else 0.0)
    data = OfflineDataset(np.array(obs, float), np.array(act), np.array(nxt, float), np.array(term))
    return data, np.array(rew, float), np.array(std, float)


def _two_path_chain():
    """Start 0. Risky (action 0): 0 -> 1 (reward 0), then 1 -> 3 (+10) four times in five, 1 -> 4 (-10) once.
    Safe (action 1): 0 -> 2 (0), then 2 -> 5 (+2)."""
    risky = [[(0, 0, 0.0, 1), (1, 0, 10.0, 3)]] * 4 + [[(0, 0, 0.0, 1), (1, 0, -10.0, 4)]]
    return _dataset(risky + [[(0, 1, 0.0, 2), (2, 0, 2.0, 5)]])


def test_two_path_chain_expectation_takes_the_risky_path():
    """gamma 0.9: Q(0, risky) = 0.9 (0.8 * 10 - 0.2 * 10) = 5.4 > Q(0, safe) = 0.9 * 2 = 1.8."""
    data, rewards, _ = _two_path_chain()
    mdp = EmpiricalMDP.from_dataset(data, rewards, 0.9)
    policy = solve_expectation(mdp)
    assert policy.converged
    np.testing.assert_allclose(policy.scores[mdp.index(0)], [5.4, 1.8], atol=1e-9)
    assert nominal_path(policy, mdp) == [0, 1, 3]
    paths = {tuple(p): q for p, q in path_distribution(policy, mdp)}
    assert paths == pytest.approx({(0, 1, 3): 0.8, (0, 1, 4): 0.2})
    assert follows(policy, mdp, [0, 1, 4]) and not follows(policy, mdp, [0, 2, 5])
    # state 1 is noisy in the data (two outcomes), so an unrecorded step from it is not judged; state 0 is not, so
    # an unrecorded step from it is a deviation
    assert follows(policy, mdp, [0, 1, 5]) and not follows(policy, mdp, [0, 0, 1, 3])


def test_two_path_chain_static_cvar_threshold_and_path():
    """alpha 0.25, gamma 0.9. Risky return Z = 9 (p 0.8) or -9 (p 0.2); safe Z = 1.8.
    Rockafellar-Uryasev b - E[(b - Z)^+] / alpha: risky, for b in [-9, 9], b - 0.2 (b + 9) / 0.25 = 0.2 b - 7.2,
    at most -5.4 (b = 9); safe: b for b <= 1.8, then falling with slope 1 - 1/alpha, so at most 1.8 at b = 1.8.
    So CVaR_0.25 = 1.8, the initial threshold b0 = 1.8 (the safe return's 0.25-quantile), the first action safe and
    the path 0 -> 2 -> 5; at state 2 the threshold is (1.8 - 0) / 0.9 = 2."""
    data, rewards, _ = _two_path_chain()
    mdp = EmpiricalMDP.from_dataset(data, rewards, 0.9)
    policy = solve_static_cvar(mdp, alpha=0.25, n_grid=4097)
    assert policy.converged
    grid_step = policy.grid[1] - policy.grid[0]
    assert policy.value(mdp) == pytest.approx(1.8, abs=grid_step)
    b0 = policy.start(mdp)
    assert b0 == pytest.approx(1.8, abs=grid_step)
    assert policy.advance(b0, 0.0) == pytest.approx(2.0, abs=2 * grid_step)
    assert nominal_path(policy, mdp) == [0, 2, 5]
    assert follows(policy, mdp, [0, 2, 5]) and not follows(policy, mdp, [0, 1, 3])
    # the risky path at its best threshold b = 9: W(0, 9, risky) = -E[(9 - Z)^+] = -0.2 * 18, and RU = 9 - 3.6 / 0.25
    w, _ = policy.scores_at(mdp.index(0), 9.0)
    assert w[0] == pytest.approx(-3.6, abs=grid_step)
    assert 9.0 + w[0] / 0.25 == pytest.approx(-5.4, abs=grid_step / 0.25)


def _lucky_or_unlucky():
    """Start 0, one action: 0 -> 1 ("lucky", +10) or 0 -> 2 ("unlucky", 0), each half the time. At 1 and at 2:
    gamble (action 0: +4 or -2, each half, to 3 or 4) or sure (action 1: 0, to 5)."""
    episodes = []
    for lucky, first in ((1, 10.0), (2, 0.0)):
        episodes += [[(0, 0, first, lucky), (lucky, 0, 4.0, 3)], [(0, 0, first, lucky), (lucky, 0, -2.0, 4)]]
        episodes += [[(0, 0, first, lucky), (lucky, 1, 0.0, 5)]]
    return _dataset(episodes)


def test_dynamic_and_static_cvar_disagree_where_the_history_matters():
    """gamma 1, alpha 0.4. Dynamic CVaR re-judges at each state: at 1 and at 2 the gamble's CVaR_0.4 is -2 < 0,
    so it takes the sure action at both (CVaR_0.4 of its return {10, 0}: 0).
    Static CVaR judges the whole return: (sure, gamble at 2) and (gamble, gamble) give {10, 4, -2} / {14, 8, 4, -2}
    with CVaR_0.4 = (0.25 * -2 + 0.15 * 4) / 0.4 = 0.25 > 0 = the sure-sure value; b0 = 4 (the return's
    0.4-quantile). At 2 the threshold stays 4: W(gamble) = -(0.5 * 6) = -3 > W(sure) = -4, so it gambles; at 1 it
    is 4 - 10 = -6, below every return, W = 0 for both and the mean (1 against 0) breaks the tie: gamble.
    Expectation gambles at both (mean 1 > 0)."""
    data, rewards, _ = _lucky_or_unlucky()
    mdp = EmpiricalMDP.from_dataset(data, rewards, 1.0)
    dynamic = solve_dynamic_cvar(mdp, alpha=0.4)
    static = solve_static_cvar(mdp, alpha=0.4, n_grid=4097)
    assert dynamic.converged and static.converged
    np.testing.assert_allclose(dynamic.scores[mdp.index(2)], [-2.0, 0.0], atol=1e-2)
    assert dynamic.value(mdp) == pytest.approx(0.0, abs=1e-2)
    assert static.value(mdp) == pytest.approx(0.25, abs=1e-2)
    assert static.start(mdp) == pytest.approx(4.0, abs=2e-2)
    dyn_paths = {tuple(p): q for p, q in path_distribution(dynamic, mdp)}
    static_paths = {tuple(p): q for p, q in path_distribution(static, mdp)}
    assert dyn_paths == pytest.approx({(0, 1, 5): 0.5, (0, 2, 5): 0.5})
    assert static_paths == pytest.approx({(0, 1, 3): 0.25, (0, 1, 4): 0.25, (0, 2, 3): 0.25, (0, 2, 4): 0.25})
    assert follows(static, mdp, [0, 2, 4]) and not follows(dynamic, mdp, [0, 2, 4])
    assert follows(dynamic, mdp, [0, 2, 5]) and not follows(static, mdp, [0, 2, 5])
    expectation = solve_expectation(mdp)
    assert {tuple(p) for p, _ in path_distribution(expectation, mdp)} == set(static_paths)


def _gaussian_paths(sigma_safe: float, ratio: float, gamma: float):
    """Two deterministic paths from 0 with independent Gaussian step rewards: risky 0 -> 10 -> 11 -> 12 -> 13
    (action 0; steps 2 and 3 risky, std ratio * sigma_safe), safe 0 -> 20 -> ... -> 26 (action 1, std sigma_safe).
    Means: -1 per step. Returns the dataset, means, stds and the two paths' PathWeights."""
    risky_states, safe_states = [0, 10, 11, 12, 13], [0, 20, 21, 22, 23, 24, 25, 26]
    risky_steps = [False, True, True, False]
    risky = [
        (s, 0, -1.0, s_next, ratio * sigma_safe if r else sigma_safe)
        for s, s_next, r in zip(risky_states[:-1], risky_states[1:], risky_steps, strict=True)
    ]
    safe = [
        (s, 1 if s == 0 else 0, -1.0, s_next, sigma_safe)
        for s, s_next in zip(safe_states[:-1], safe_states[1:], strict=True)
    ]
    data, mean, std = _dataset([risky, safe])
    discount = gamma ** (2 * np.arange(7))
    weights = {
        "risky": PathWeights(-sum(gamma**t for t in range(4)), discount[[0, 3]].sum(), discount[[1, 2]].sum()),
        "safe": PathWeights(-sum(gamma**t for t in range(7)), discount.sum(), 0.0),
    }
    return data, mean, std, weights


@pytest.mark.parametrize("ratio", [0.0, 1.0, 2.0, 4.0])
def test_static_and_dynamic_cvar_agree_with_sigma_checks_closed_form(ratio):
    """On paths that branch only at the start, CVaR_alpha of each path's Gaussian return is sigma_check's closed
    form, and both CVaR objectives take the path with the higher one: with sigma_safe set for a switch at ratio 3,
    risky below it and safe above."""
    gamma, alpha = 0.99, 0.1
    _, _, _, weights = _gaussian_paths(1.0, 1.0, gamma)
    sigma = sigma_for_switch(weights["risky"], weights["safe"], alpha, ratio=3.0)
    data, mean, std, weights = _gaussian_paths(sigma, ratio, gamma)
    closed = {name: w.cvar(sigma, ratio, alpha) for name, w in weights.items()}
    expected_path = "risky" if closed["risky"] > closed["safe"] else "safe"
    assert expected_path == ("risky" if ratio < 3 else "safe")
    mdp = EmpiricalMDP.from_dataset(data, mean, gamma, reward_std=std)
    static = solve_static_cvar(mdp, alpha, n_grid=2048, n_nodes=32)
    dynamic = solve_dynamic_cvar(mdp, alpha, n_atoms=4096)
    start = mdp.index(0)
    # categorical support: within 5e-3; threshold grid and Gauss-Hermite quadrature: within 0.03 (of about -10)
    np.testing.assert_allclose(dynamic.scores[start], [closed["risky"], closed["safe"]], atol=5e-3)
    assert static.value(mdp) == pytest.approx(max(closed.values()), abs=0.03)
    first = {"risky": 10, "safe": 20}[expected_path]
    assert nominal_path(static, mdp)[1] == first and nominal_path(dynamic, mdp)[1] == first
    # the mean is exact: both paths cost -1 per step whatever the std
    assert solve_expectation(mdp).scores[start] == pytest.approx([weights["risky"].mean, weights["safe"].mean])


def test_moment_matched_outcomes_and_clear_errors():
    """Two transitions of one (s, a, s') with rewards 0 and 2 (std 1 each) merge into N(1, 1 + 1)."""
    data, _, _ = _dataset([[(0, 0, 0.0, 1)], [(0, 0, 0.0, 1)]])
    mdp = EmpiricalMDP.from_dataset(data, np.array([0.0, 2.0]), 0.9, reward_std=np.array([1.0, 1.0]))
    assert len(mdp.prob) == 1 and mdp.prob[0] == 1.0
    assert mdp.reward_mean[0] == pytest.approx(1.0) and mdp.reward_std[0] == pytest.approx(math.sqrt(2.0))
    coords = OfflineDataset(np.array([[0.5, 1.0]]), np.array([0]), np.array([[1.0, 1.0]]), np.array([True]))
    with pytest.raises(ValueError, match="one-hot or integer-index"):
        EmpiricalMDP.from_dataset(coords, np.zeros(1), 0.9)
    with pytest.raises(ValueError, match="reward_mean must be a finite array of shape"):
        EmpiricalMDP.from_dataset(data, np.zeros(3), 0.9)
