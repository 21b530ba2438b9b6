"""The conservative penalty pushes values of actions absent from the data below those of data actions."""

import numpy as np
import pytest
import torch

from drlhf_algos.offline import (
    CODACConfig,
    CQLConfig,
    FixedRewards,
    OfflineDataset,
    TrainConfig,
    make_learner,
    train,
)

TRAIN = TrainConfig(n_updates=300, batch_size=64)


def _bandit(actions):
    """One-step episodes (terminal), zero reward: every data action has value 0."""
    rng = np.random.default_rng(0)
    n = len(actions)
    obs = rng.standard_normal((n, 2)).astype(np.float32)
    return OfflineDataset(obs, actions, obs, np.ones(n, bool)), FixedRewards(np.zeros(n)), obs


@pytest.fixture(autouse=True)
def one_thread():
    torch.set_num_threads(1)


def test_continuous_cql_values_out_of_data_actions_below_data_actions():
    rng = np.random.default_rng(1)
    dataset, rewards, obs = _bandit(rng.uniform(-0.2, 0.2, (512, 1)))
    learner = make_learner(CQLConfig(hidden=(32, 32), critic_lr=1e-3, cql_weight=1.0), dataset, rewards)
    train(learner, dataset, rewards, TRAIN, seed=0)
    states = torch.from_numpy(obs[:200])
    with torch.no_grad():
        q = {
            a: learner.critic(torch.cat([states, torch.full((200, 1), a)], 1)).amin(0).mean().item()
            for a in (-0.9, 0.0, 0.9)
        }
    assert q[-0.9] < q[0.0] - 0.3 and q[0.9] < q[0.0] - 0.3, q


def test_continuous_codac_quantiles_out_of_data_actions_below_data_actions():
    rng = np.random.default_rng(1)
    dataset, rewards, obs = _bandit(rng.uniform(-0.2, 0.2, (512, 1)))
    config = CODACConfig(
        hidden=(32, 32), critic_lr=1e-3, cql_weight=1.0, n_quantiles=8, n_target_quantiles=8, objective="expectation"
    )
    learner = make_learner(config, dataset, rewards)
    train(learner, dataset, rewards, TRAIN, seed=0)
    states, taus = torch.from_numpy(obs[:200]), torch.full((200, 1), 0.5)
    with torch.no_grad():
        z = {
            a: learner.critic(torch.cat([states, torch.full((200, 1), a)], 1), taus).amin(0).mean().item()
            for a in (-0.9, 0.0, 0.9)
        }
    assert z[-0.9] < z[0.0] - 0.3 and z[0.9] < z[0.0] - 0.3, z


@pytest.mark.parametrize(
    "config",
    [
        CQLConfig(hidden=(32, 32), critic_lr=1e-3, cql_weight=1.0),
        CODACConfig(
            hidden=(32, 32),
            critic_lr=1e-3,
            cql_weight=1.0,
            n_quantiles=8,
            n_target_quantiles=8,
            objective="expectation",
        ),
    ],
    ids=["cql", "codac"],
)
def test_discrete_value_of_an_unseen_action_below_seen_actions(config):
    rng = np.random.default_rng(1)
    dataset, rewards, obs = _bandit(rng.integers(0, 2, 512))  # actions 0 and 1 only; action 2 never taken
    learner = make_learner(config, dataset, rewards, n_actions=3)
    train(learner, dataset, rewards, TRAIN, seed=0)
    states = torch.from_numpy(obs[:200])
    with torch.no_grad():
        values = (
            learner.critic(states)
            if isinstance(config, CODACConfig) is False
            else (learner.critic(states, torch.full((200, 1), 0.5)).squeeze(2))
        )
    values = values.amin(0).mean(0)  # (A,)
    assert values[2] < values[:2].min() - 0.3, values


def test_lagrange_multiplier_stays_within_its_bound_while_training():
    rng = np.random.default_rng(1)
    dataset, rewards, _ = _bandit(rng.integers(0, 2, 256))
    # Threshold far below any reachable penalty: the dual step pushes the multiplier up at every update.
    config = CQLConfig(hidden=(16, 16), lagrange=True, lagrange_threshold=-50.0, lagrange_lr=0.1, lagrange_max=3.0)
    learner = make_learner(config, dataset, rewards, n_actions=3)
    seen = []
    train(
        learner,
        dataset,
        rewards,
        TrainConfig(n_updates=100, batch_size=32),
        seed=0,
        on_update=lambda step, m: seen.append(m["lagrange_multiplier"]),
    )
    assert max(seen) <= 3.0 + 1e-6 and seen[-1] == pytest.approx(3.0)
