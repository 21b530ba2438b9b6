"""The tabular CQL fixed point (drlhf_algos.reference.cql): solved by hand on a bandit, and reached by the discrete
learner, so that a penalty or TD loss of the wrong scale (a factor of the batch, the members or the actions) shows."""

from __future__ import annotations

import math

import numpy as np
import pytest
import torch

from drlhf_algos.offline import CQLConfig, FixedRewards, OfflineDataset, TrainConfig, make_learner, train
from drlhf_algos.reference import EmpiricalMDP
from drlhf_algos.reference.cql import behaviour_frequencies, branching_margin, solve_cql


def _bandit(n_first: int, n_second: int, rewards=(1.0, 1.2)):
    """One state (integer 0), two actions taken n_first and n_second times, each ending the episode with its reward."""
    actions = np.array([0] * n_first + [1] * n_second)
    n = len(actions)
    obs, nxt = np.zeros((n, 1)), np.ones((n, 1))
    data = OfflineDataset(obs, actions, nxt, np.ones(n, bool))
    return data, np.where(actions == 0, rewards[0], rewards[1])


def _by_hand(weight: float, pi0: float, gap: float) -> float:
    """Q(0) - Q(1) at the fixed point: d = -gap - (w/2) (p/pi0 - (1 - p)/(1 - pi0)), p = sigmoid(d), by bisection."""
    lo, hi = -10.0, 10.0
    for _ in range(200):
        d = (lo + hi) / 2
        p = 1 / (1 + math.exp(-d))
        residual = d + gap + weight / 2 * (p / pi0 - (1 - p) / (1 - pi0))
        lo, hi = (lo, d) if residual > 0 else (d, hi)
    return (lo + hi) / 2


@pytest.mark.parametrize("weight", [0.0, 1.0, 10.0])
def test_bandit_fixed_point_matches_the_hand_solution(weight):
    data, rewards = _bandit(300, 100)  # pi = (0.75, 0.25); the rarer action pays 0.2 more
    mdp = EmpiricalMDP.from_dataset(data, rewards, 0.9)
    frequencies = behaviour_frequencies(mdp, data)
    np.testing.assert_allclose(frequencies[mdp.index(0)], [0.75, 0.25])
    policy = solve_cql(mdp, frequencies, weight)
    assert policy.converged
    q = policy.scores[mdp.index(0)]
    assert q[0] - q[1] == pytest.approx(_by_hand(weight, 0.75, 0.2), abs=1e-6)
    # the data-weighted mean of the values is the data-weighted mean of the rewards, whatever the weight
    assert 0.75 * q[0] + 0.25 * q[1] == pytest.approx(0.75 * 1.0 + 0.25 * 1.2, abs=1e-6)


def test_penalty_narrows_an_even_branch_without_reordering_it():
    data, rewards = _bandit(200, 200, rewards=(1.0, 1.1))
    mdp = EmpiricalMDP.from_dataset(data, rewards, 0.9)
    margins = [branching_margin(solve_cql(mdp, behaviour_frequencies(mdp, data), w), [0], mdp) for w in (0, 1, 10)]
    assert [label for label, _ in margins] == [0, 0, 0]
    gaps = [gap for _, gap in margins]
    assert gaps[0] == pytest.approx(0.1, abs=1e-9)
    assert 0 < gaps[2] < gaps[1] < gaps[0]


@pytest.mark.parametrize("weight", [1.0, pytest.param(10.0, marks=pytest.mark.slow)])
def test_discrete_cql_learns_the_tabular_fixed_point(weight):
    torch.set_num_threads(1)
    data, rewards = _bandit(600, 200)
    mdp = EmpiricalMDP.from_dataset(data, rewards, 0.9)
    expected = solve_cql(mdp, behaviour_frequencies(mdp, data), weight).scores[mdp.index(0)]
    config = CQLConfig(hidden=(32, 32), critic_lr=1e-3, cql_weight=weight)
    source = FixedRewards(rewards)
    learner = make_learner(config, data, source, n_actions=2)
    train(learner, data, source, TrainConfig(n_updates=3000, batch_size=512), seed=0)
    with torch.no_grad():
        learned = learner.critic(torch.zeros(1, 1)).amin(0)[0].numpy()
    # both values within 0.02 of the fixed point (the rarer action is 0.28 below its reward at weight 1)
    np.testing.assert_allclose(learned, expected, atol=0.02)
