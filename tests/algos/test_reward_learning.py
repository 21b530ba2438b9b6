"""Learning outcomes on synthetic Bradley-Terry data, and the paper's central effect on the learned spread."""

import numpy as np
import pytest
import torch
from scipy.stats import spearmanr

from drlhf_algos.preferences import PreferenceData, gather_segments
from drlhf_algos.preferences.synthetic import synthetic_preferences, true_segment_returns
from drlhf_algos.reward import (
    BetaPriorConfig,
    BradleyTerryConfig,
    DistributionalConfig,
    EnsembleConfig,
    MLPConfig,
    fit_bradley_terry,
    fit_distributional,
    fit_ensemble,
)
from drlhf_algos.reward.distributional import refined_returns
from drlhf_algos.reward.models import segment_returns

torch.set_num_threads(1)
MLP = MLPConfig(hidden_dim=64, num_layers=2)


@pytest.fixture(scope="module")
def split():
    data = synthetic_preferences(num_episodes=40, episode_length=20, segment_length=5, num_pairs=700, seed=0)
    return data.with_pairs(np.arange(500)), data.with_pairs(np.arange(500, 700))


def _mean_returns(model, data):
    seg = gather_segments(data, np.arange(data.segments.episodes.size))
    with torch.no_grad():
        mean, _ = model.predict(seg.observations, seg.actions)
    return segment_returns(mean, seg.mask).numpy()


def _check_learned(model, train, test):
    """Spearman with the true segment returns >= 0.9; held-out accuracy within 0.06 of the true model's."""
    seg = train.segments
    assert (
        spearmanr(_mean_returns(model, train), true_segment_returns(train, seg.episodes, seg.starts)).statistic >= 0.9
    )
    predicted = _mean_returns(model, test)[test.segments.pair_items]
    true = true_segment_returns(test, test.segments.episodes, test.segments.starts)[test.segments.pair_items]
    decided = test.labels != 0.5
    y = test.labels[decided] > 0.5
    ours = np.mean((predicted[decided, 0] > predicted[decided, 1]) == y)
    oracle = np.mean((true[decided, 0] > true[decided, 1]) == y)
    assert ours >= oracle - 0.06, (ours, oracle)


def test_bradley_terry_mlp_recovers_the_true_ranking(split):
    config = BradleyTerryConfig(network=MLP, steps=300, batch_size=32, learning_rate=1e-3)
    _check_learned(fit_bradley_terry(split[0], config, seed=0), *split)


def test_ensemble_recovers_the_true_ranking(split):
    member = BradleyTerryConfig(network=MLP, steps=300, batch_size=32, learning_rate=1e-3)
    _check_learned(fit_ensemble(split[0], EnsembleConfig(member=member), seed=0), *split)


def test_distributional_model_recovers_the_true_ranking(split):
    config = DistributionalConfig(
        network=MLP, prior="uniform", steps=300, batch_size=32, learning_rate=1e-3, refine_every=25
    )
    _check_learned(fit_distributional(split[0], config, seed=0), *split)


_CRPS_MEAN_GAP = pytest.mark.xfail(
    strict=True,
    reason="known gap: the quick preset's CRPS fit at 2000 steps ranks these synthetic segments at Spearman 0.85 "
    "(the energy score at 300 steps 0.955, CRPS at 300 steps 0.94); the budget that makes sigma follow the posterior "
    "on the Gridworld (results/reward-sigma/) costs mean accuracy here",
)


@pytest.mark.slow
@pytest.mark.parametrize("method", ["bradley_terry", pytest.param("distributional", marks=_CRPS_MEAN_GAP)])
def test_quick_transformer_presets_learn_from_more_pairs(method):
    data = synthetic_preferences(num_episodes=100, episode_length=20, segment_length=5, num_pairs=2400, seed=1)
    train, test = data.with_pairs(np.arange(2000)), data.with_pairs(np.arange(2000, 2400))
    from drlhf_algos.methods.presets import BRADLEY_TERRY, DISTRIBUTIONAL

    if method == "bradley_terry":
        model = fit_bradley_terry(train, BRADLEY_TERRY["quick"], seed=0)
    else:
        model = fit_distributional(train, DISTRIBUTIONAL["quick"], seed=0)
    _check_learned(model, train, test)


def _uncertainty_data(seed=0):
    """Three groups of 10 one-step-identifiable segments (one-hot observations, length 2, one episode each).

    frequent: compared 40 times each among themselves, consistent soft labels (the true BT probability);
    rare: compared once each against a frequent one; disagreeing: compared 40 times each against frequent ones with
    hard labels drawn from the true probability (annotators disagree from one comparison to the next).
    """
    rng = np.random.default_rng(seed)
    n, length = 30, 2
    true = rng.normal(0.0, 0.5, n)
    rows, labels = [], []
    for _ in range(200):
        i, j = rng.choice(10, 2, replace=False)
        rows.append((i, j))
        labels.append(1 / (1 + np.exp(-length * (true[i] - true[j]))))
    for i in range(10, 20):
        j = int(rng.integers(10))
        rows.append((i, j))
        labels.append(1 / (1 + np.exp(-length * (true[i] - true[j]))))
    for i in range(20, 30):
        for j in rng.integers(0, 10, 40):
            rows.append((i, int(j)))
            labels.append(float(rng.random() < 1 / (1 + np.exp(-length * (true[i] - true[j])))))
    m = len(rows)
    return PreferenceData(
        observations=np.repeat(np.eye(n, dtype=np.float32), length, axis=0),
        actions=np.zeros((n * length, 1), np.float32),
        episode_lengths=np.full(n, length),
        terminations=np.tile([False, True], n),
        truncations=np.zeros(n * length, bool),
        pair_episodes=np.array(rows),
        pair_starts=np.zeros((m, 2), np.int64),
        segment_length=length,
        labels=np.array(labels),
        annotators=np.zeros(m, np.int64),
    )


def test_refined_returns_spread_more_for_rare_and_disagreeing_segments():
    data = _uncertainty_data()
    config = DistributionalConfig(target_samples=200)
    spread = refined_returns(data, np.ones(30), np.ones(30), np.zeros(30), config, np.random.default_rng(0)).std(0)
    frequent, rare, disagreeing = spread[:10].mean(), spread[10:20].mean(), spread[20:].mean()
    assert rare > 1.5 * frequent and disagreeing > 1.1 * frequent
    deterministic = DistributionalConfig(
        target_samples=3, posterior_sampling=False, map_tolerance=1e-12, map_iterations=10_000
    )
    fixed = refined_returns(data, np.ones(30), np.ones(30), np.zeros(30), deterministic, np.random.default_rng(0))
    np.testing.assert_allclose(fixed.std(0), 0.0, atol=1e-9)


@pytest.mark.parametrize("prior", ["uniform", "beta"])
def test_learned_reward_distribution_is_wider_for_rare_and_disagreeing_segments(prior):
    data = _uncertainty_data()
    net = MLPConfig(hidden_dim=32, num_layers=1)
    config = DistributionalConfig(
        network=net,
        prior=prior,
        beta_prior=BetaPriorConfig(network=net, steps=300, learning_rate=3e-3),
        steps=400,
        batch_size=30,
        learning_rate=3e-3,
        refine_every=20,
    )
    model = fit_distributional(data, config, seed=0)
    seg = gather_segments(data, np.arange(30))
    with torch.no_grad():
        _, std = model.predict(seg.observations, seg.actions)
    spread = std.pow(2).sum(1).sqrt().numpy()  # std of the segment return
    frequent, rare, disagreeing = spread[:10].mean(), spread[10:20].mean(), spread[20:].mean()
    assert rare > 1.3 * frequent, (frequent, rare)
    assert disagreeing > 1.1 * frequent, (frequent, disagreeing)


def _repeated_data(pair_episodes, labels):
    """Three one-step episodes; episodes 0 and 1 are identical (the same one-hot observation), episode 2 differs."""
    m = len(labels)
    return PreferenceData(
        observations=np.eye(2, dtype=np.float32)[[0, 0, 1]],
        actions=np.zeros((3, 1), np.float32),
        episode_lengths=np.ones(3, np.int64),
        terminations=np.ones(3, bool),
        truncations=np.zeros(3, bool),
        pair_episodes=np.array(pair_episodes),
        pair_starts=np.zeros((m, 2), np.int64),
        segment_length=1,
        labels=np.array(labels, float),
        annotators=np.zeros(m, np.int64),
    )


def test_identical_segments_pool_into_one_map_item():
    from drlhf_algos.preferences import identical_segment_classes

    config = DistributionalConfig(target_samples=1, posterior_sampling=False, map_tolerance=1e-12, map_iterations=10**4)
    spread_apart = _repeated_data([(0, 2), (1, 2), (2, 0)], [1.0, 1.0, 0.0])
    classes = identical_segment_classes(spread_apart)
    np.testing.assert_array_equal(classes[0], [0, 0, 1])
    assert classes[1] == 2
    ones, zeros = np.ones(3), np.zeros(3)
    pooled = refined_returns(spread_apart, ones, ones, zeros, config, np.random.default_rng(0), classes)[0]
    # The same evidence on one item: three wins of the repeated segment over the other (episode 1 never appears, so
    # the unique segments are episodes 0 and 2).
    one_item = _repeated_data([(0, 2), (0, 2), (0, 2)], [1.0, 1.0, 1.0])
    single = refined_returns(one_item, ones[:2], ones[:2], zeros[:2], config, np.random.default_rng(0))[0]
    np.testing.assert_allclose(pooled, single[[0, 0, 1]], atol=1e-9)
    unpooled = refined_returns(spread_apart, ones, ones, zeros, config, np.random.default_rng(0))[0]
    assert unpooled[0] < pooled[0]  # split over two items, each win counts for less


@pytest.mark.parametrize("loss", ["crps", "nll"])
def test_closed_form_losses_fit_the_posteriors_spread_per_group(loss):
    """The closed-form scores fit the uniform-prior posterior's spread itself, group by group (frequent, rare,
    disagreeing); sigma starts at the posterior's median spread per step (segments of 2 steps)."""
    data = _uncertainty_data()
    net = MLPConfig(hidden_dim=32, num_layers=1)
    config = DistributionalConfig(
        network=net, prior="uniform", steps=600, batch_size=30, learning_rate=3e-3, weight_decay=0.0,
        refine_every=20, loss=loss,
    )  # fmt: skip
    model = fit_distributional(data, config, seed=0)
    posterior = refined_returns(
        data, np.ones(30), np.ones(30), np.zeros(30), DistributionalConfig(target_samples=400),
        np.random.default_rng(1),
    ).std(0)  # fmt: skip
    seg = gather_segments(data, np.arange(30))
    with torch.no_grad():
        _, std = model.predict(seg.observations, seg.actions)
    spread = std.pow(2).sum(1).sqrt().numpy()
    for group in (slice(0, 10), slice(10, 20), slice(20, 30)):
        assert spread[group].mean() == pytest.approx(posterior[group].mean(), rel=0.25), (group, spread, posterior)
    assert float(model.sigma_scale) == pytest.approx(np.median(posterior) / np.sqrt(2), rel=0.3)
