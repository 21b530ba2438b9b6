"""Calibration of the conservative learners against CQL's and CODAC's reference code: the dual step, the static-CVaR
threshold range under sampled rewards, and the entropy temperature (fixed or tuned, backed up or not)."""

import numpy as np
import pytest
import torch

from drlhf_algos.offline import (
    CODACConfig,
    CQLConfig,
    FixedRewards,
    GaussianRewards,
    OfflineDataset,
    make_learner,
)
from drlhf_algos.offline.static_cvar import threshold_range_from_data


def _continuous_data(n=64, seed=0):
    rng = np.random.default_rng(seed)
    obs = rng.standard_normal((n, 3)).astype(np.float32)
    return OfflineDataset(obs, rng.uniform(-1, 1, (n, 2)), np.roll(obs, -1, 0), np.arange(n) % 8 == 7)


def _discrete_data(n=64, seed=0):
    rng = np.random.default_rng(seed)
    obs = rng.standard_normal((n, 3)).astype(np.float32)
    return OfflineDataset(obs, rng.integers(0, 3, n), np.roll(obs, -1, 0), np.arange(n) % 8 == 7)


def _batch(dataset, n=16):
    indices = np.arange(n)
    return dataset.batch(indices, np.zeros(n, np.float32))


def _with_constant_gap(learner, gap: float):
    """Replace the critic losses by a TD loss of 0 and a conservative gap of ``gap`` per member (with gradients)."""
    original = learner.critic_losses

    def losses(*args):
        td_loss, penalty = original(*args)
        return 0.0 * td_loss, penalty * 0.0 + gap

    learner.critic_losses = losses


@pytest.mark.parametrize("discrete", [False, True])
def test_the_dual_step_compares_weight_times_gap_with_the_threshold(discrete):
    # Gap 1, weight 10, threshold 5: weight x gap = 10 > 5 raises the multiplier (the raw gap 1 < 5 would lower it).
    dataset = _discrete_data() if discrete else _continuous_data()
    config = CQLConfig(hidden=(8, 8), n_sampled_actions=2, cql_weight=10.0, lagrange=True, lagrange_threshold=5.0)
    learner = make_learner(config, dataset, FixedRewards(np.zeros(len(dataset))))
    _with_constant_gap(learner, 1.0)
    for _ in range(5):
        metrics = learner.update(_batch(dataset))
    assert metrics["lagrange_multiplier"] > 1.0
    _with_constant_gap(learner, 0.1)  # weight x gap = 1 < 5: the multiplier comes back down
    for _ in range(30):
        lowered = learner.update(_batch(dataset))
    assert lowered["lagrange_multiplier"] < metrics["lagrange_multiplier"]


def test_threshold_range_contains_the_alpha_quantile_of_returns_under_sampled_rewards():
    # Two 8-step episodes; the second is noisy (std 1 per step): its return's 0.1-quantile under the source's samples
    # lies ~1.3 * sqrt(8) below its expected return, outside the range the expected rewards alone span.
    n, gamma, alpha = 16, 0.99, 0.1
    obs = np.zeros((n, 1), np.float32)
    dataset = OfflineDataset(obs, np.zeros((n, 1)), obs, np.arange(n) % 8 == 7)
    mean, std = np.full(n, -0.1), np.where(np.arange(n) < 8, 0.0, 1.0)
    source = GaussianRewards(mean, std)
    rng = np.random.default_rng(123)
    draws = np.stack([source(np.arange(n), rng) for _ in range(4000)])
    quantile = np.quantile(dataset.returns_to_go(draws, gamma)[:, 8], alpha)  # start of the noisy episode
    old_low, _ = threshold_range_from_data(dataset, source.expected, gamma)
    assert quantile < old_low  # what ignoring the reward noise missed
    low, high = threshold_range_from_data(dataset, source, gamma)
    assert low < quantile < high
    assert threshold_range_from_data(dataset, source, gamma) == (low, high)  # seeded: the same range every time
    fixed = FixedRewards(mean)
    from_array = threshold_range_from_data(dataset, mean, gamma)
    assert threshold_range_from_data(dataset, fixed, gamma) == pytest.approx(from_array)


def test_make_learner_derives_the_static_cvar_range_from_samples():
    dataset = _discrete_data()
    source = GaussianRewards(np.zeros(len(dataset)), np.full(len(dataset), 2.0))
    config = CODACConfig(hidden=(8, 8), n_quantiles=4, n_target_quantiles=4, objective="static_cvar")
    learner = make_learner(config, dataset, source, seed=1)
    assert (learner.scaler.low, learner.scaler.high) == pytest.approx(
        threshold_range_from_data(dataset, source, config.gamma, seed=1)
    )
    assert learner.scaler.low < -3.0  # the expected rewards (all 0) alone would give [-0.5, 0.5]


def test_a_fixed_entropy_temperature_stays_fixed_and_enters_the_backup():
    dataset = _continuous_data()
    rewards = FixedRewards(np.zeros(len(dataset)))
    shape = dict(hidden=(8, 8), n_quantiles=4, n_target_quantiles=4, n_sampled_actions=2, objective="expectation")
    fixed = make_learner(CODACConfig(**shape, entropy_alpha=0.2), dataset, rewards)
    for _ in range(3):
        metrics = fixed.update(_batch(dataset))
    assert metrics["entropy_alpha"] == pytest.approx(0.2)
    tuned = make_learner(CODACConfig(**shape), dataset, rewards)
    for _ in range(3):
        metrics = tuned.update(_batch(dataset))
    assert metrics["entropy_alpha"] != pytest.approx(1.0)  # auto-tuned from 1.0
    # The soft target subtracts alpha * log pi(a'|s') exactly when backup_entropy is on.
    values = torch.zeros(2, 4, 3)
    samples = type("S", (), {"next_log_prob": torch.tensor([1.0, -1.0, 0.0, 2.0])})()
    assert fixed._soft_target(values, samples)[:, 0].tolist() == pytest.approx([-0.2, 0.2, 0.0, -0.4])
    plain = make_learner(CODACConfig(**shape, entropy_alpha=0.2, backup_entropy=False), dataset, rewards)
    assert plain._soft_target(values, samples).abs().sum().item() == 0.0


def test_entropy_alpha_must_be_non_negative():
    with pytest.raises(ValueError, match="entropy_alpha"):
        CQLConfig(entropy_alpha=-0.1)
