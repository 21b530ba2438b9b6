"""Reward normalisation: invariant to the offset and scale a preference model cannot identify, one map for every
reward source, and with goal termination the ``cost`` mode turns a loitering learner into one that reaches the goal."""

import json

import numpy as np
import pytest
import torch

from drlhf_algos.offline import (
    CQLConfig,
    GaussianRewards,
    MeanRewards,
    OfflineDataset,
    TrainConfig,
    fit_normaliser,
    make_learner,
    normalise_rewards,
    train,
)


@pytest.mark.parametrize("mode", ["cost", "standardise"])
def test_rewards_differing_by_offset_and_scale_normalise_alike(mode):
    # Bradley-Terry on equal-length segments cannot tell r from 3 r + 5: the learner must not be able to either.
    r = np.random.default_rng(0).standard_normal(50)
    a, _ = normalise_rewards(MeanRewards(r), mode)
    b, _ = normalise_rewards(MeanRewards(3.0 * r + 5.0), mode)
    assert np.allclose(a.expected, b.expected, atol=1e-5)


def test_cost_mode_makes_every_expected_step_a_cost_with_unit_spread():
    r = np.array([0.3, 0.5, 0.9, 0.1])
    source, normaliser = normalise_rewards(MeanRewards(r), "cost")
    record = normaliser.record()
    assert source.expected.max() == pytest.approx(0.0) and source.expected.std() == pytest.approx(1.0, rel=1e-5)
    assert record["offset"] == pytest.approx(0.9) and record["scale"] == pytest.approx(r.std())
    standard, normaliser = normalise_rewards(MeanRewards(r), "standardise")
    record = normaliser.record()
    assert standard.expected.mean() == pytest.approx(0.0, abs=1e-6) and record["offset"] == pytest.approx(r.mean())
    json.dumps(record)  # plain data for result.json
    # Rewards computed later (online threshold updates of a static-CVaR policy) get the same map, numpy or torch.
    assert normaliser(np.array([0.5])) == pytest.approx(standard.expected[1:2], abs=1e-6)
    assert normaliser(torch.tensor([0.5])).item() == pytest.approx(float(standard.expected[1]), abs=1e-6)


def test_none_is_the_identity_and_bad_modes_name_the_field():
    source = MeanRewards(np.array([1.0, 2.0]))
    same, normaliser = normalise_rewards(source, "none")
    record = normaliser.record()
    assert same is source and (record["offset"], record["scale"]) == (0.0, 1.0)
    with pytest.raises(ValueError, match="reward_normalisation"):
        fit_normaliser(np.ones(3), "minmax")
    with pytest.raises(ValueError, match="reward_normalisation"):
        CQLConfig(reward_normalisation="minmax")
    assert fit_normaliser(np.full(4, 2.0), "cost").scale == 1.0  # constant rewards: shifted, not divided by 0


def test_gaussian_samples_get_the_same_map_and_keep_the_risky_safe_contrast():
    mean, std = np.array([-1.0, 0.0, 2.0]), np.array([0.1, 3.0, 0.5])  # transition 1 is the noisy (risky) one
    raw, norm = GaussianRewards(mean, std), None
    norm, normaliser = normalise_rewards(raw, "cost")
    record = normaliser.record()
    assert record["offset"] == pytest.approx(2.0) and record["scale"] == pytest.approx(mean.std())
    indices = np.repeat(np.arange(3), 20_000)
    draws_raw = raw(indices, np.random.default_rng(5)).reshape(3, -1)
    draws = norm(indices, np.random.default_rng(5)).reshape(3, -1)
    assert np.allclose(draws, (draws_raw - 2.0) / mean.std(), atol=1e-5)  # the same draws, mapped
    assert np.allclose(draws.std(1), std / mean.std(), rtol=0.03)  # std scaled with the mean
    # E-RLHF's optimistic rewards (the ensemble's mean + k std, given as the source's mean) are fitted the same way.
    optimistic, normaliser = normalise_rewards(MeanRewards(mean + 1.0 * std), "cost")
    record = normaliser.record()
    assert record["offset"] == pytest.approx(3.0) and optimistic.expected.max() == pytest.approx(0.0)


def _corridor(n_states=4, episodes=200, horizon=12, seed=0):
    """States 0..3 on a line (one-hot), actions 0 left / 1 right; stepping right from 3 reaches the goal and ends
    the episode; random behaviour, truncated after ``horizon`` steps."""
    rng = np.random.default_rng(seed)
    eye = np.eye(n_states + 1, dtype=np.float32)
    rows = {k: [] for k in ("obs", "act", "next", "term", "trunc", "state")}
    for _ in range(episodes):
        s = 0
        for t in range(horizon):
            a = int(rng.integers(2))
            nxt = min(s + 1, n_states) if a == 1 else max(s - 1, 0)
            done = nxt == n_states
            for key, value in zip(rows, (eye[s], a, eye[nxt], done, t == horizon - 1 and not done, s), strict=True):
                rows[key].append(value)
            s = nxt
            if done:
                break
    data = OfflineDataset(
        np.array(rows["obs"]), np.array(rows["act"]), np.array(rows["next"]), np.array(rows["term"]), rows["trunc"]
    )
    return data, np.array(rows["state"])


@pytest.mark.parametrize("mode, reaches", [("none", False), ("cost", True)])
def test_with_goal_termination_cost_normalisation_reaches_the_goal_where_raw_positive_rewards_loiter(mode, reaches):
    # A model's per-step rewards, all positive and higher nearer the goal (what a Bradley-Terry offset may give):
    # staying next to the goal collects 0.8 / (1 - 0.9) = 8 > 0.9, so the raw rewards teach loitering.
    torch.set_num_threads(1)
    data, states = _corridor()
    model_rewards = 0.5 + 0.1 * states + 0.1 * (data.terminals > 0)
    source, _ = normalise_rewards(MeanRewards(model_rewards), mode)
    config = CQLConfig(hidden=(32, 32), gamma=0.9, critic_lr=1e-3, tau=0.05, cql_weight=0.1)
    learner = make_learner(config, data, source, seed=0)
    train(learner, data, source, TrainConfig(n_updates=1500, batch_size=64), seed=0)
    with torch.no_grad():
        greedy = learner.critic(torch.eye(5)[:4]).amin(0).argmax(-1)
    assert bool(greedy[3] == 1) == reaches  # at the goal's neighbour: step into the goal, or step back
