"""Populations of the continuous learners (CQL, CODAC with every objective): several seeds as one batched
computation, each seed as it trains alone; and the lone learners' explicit tanh-Gaussian sampler."""

from __future__ import annotations

import numpy as np
import pytest
import torch

from drlhf_algos.offline import (
    CODACConfig,
    CQLConfig,
    GaussianRewards,
    OfflineDataset,
    TrainConfig,
    make_learner,
    train,
    train_population,
)
from drlhf_algos.offline.codac import CODAC
from drlhf_algos.offline.losses import quantile_huber_loss
from drlhf_algos.offline.networks import QuantileEnsemble, TanhGaussianActor

SEEDS = (3, 11, 5)
SMALL = dict(hidden=(32, 32))
QUANTILES = dict(n_quantiles=8, n_target_quantiles=8)
CONFIGS = {
    "cql": CQLConfig(**SMALL),
    "cql-lagrange-target-actor": CQLConfig(**SMALL, lagrange=True, target_actor=True, backup_entropy=True),
    "codac-expectation": CODACConfig(**SMALL, **QUANTILES),
    "codac-cvar-tuned-alpha": CODACConfig(**SMALL, **QUANTILES, objective="cvar", entropy_alpha=None, lagrange=True),
    "codac-static-cvar": CODACConfig(**SMALL, **QUANTILES, objective="static_cvar", target_actor=True),
    "codac-mean-then-min": CODACConfig(**SMALL, **QUANTILES, score_order="mean_then_min", layer_norm=False),
}
# A seed in a population runs its critics as members of one baddbmm over S*E members where alone it runs one
# broadcast matmul over E, so sums are taken in another order: float32 rounding, not a different computation.
# Measured here: at most 5e-7 apart after 20 updates (some configs bitwise); 1e-5 leaves room for other kernels
# and would still catch any mis-wired draw, seed or loss scale (those differ by >1e-2 after one update).
ATOL = 1e-5


def _data(n=400, seed=0):
    rng = np.random.default_rng(seed)
    obs = rng.normal(size=(n, 4)).astype(np.float32)
    actions = rng.uniform(-1, 1, size=(n, 2)).astype(np.float32)
    data = OfflineDataset(obs, actions, obs + 0.1 * actions.sum(-1, keepdims=True), np.arange(n) % 50 == 49)
    sources = [GaussianRewards(rng.standard_normal(n), 0.1 + rng.random(n)) for _ in SEEDS]
    return data, sources


def _assert_states_close(population_member, lone, atol):
    for part in ("critic", "actor"):
        for key, value in getattr(lone, part).state_dict().items():
            got = getattr(population_member, part).state_dict()[key]
            if atol == 0:
                assert torch.equal(got, value), f"{part}.{key}"
            else:
                torch.testing.assert_close(got, value, atol=atol, rtol=0, msg=f"{part}.{key}")


@pytest.mark.parametrize("name", sorted(CONFIGS))
def test_each_seed_of_a_continuous_population_trains_as_it_would_alone(name):
    config, (data, sources) = CONFIGS[name], _data()
    schedule = TrainConfig(n_updates=20, batch_size=16, checkpoint_every=20)
    population = make_learner(config, data, sources, seed=SEEDS)
    lone = [make_learner(config, data, r, seed=s) for s, r in zip(SEEDS, sources, strict=True)]
    for s, learner in enumerate(lone):  # the same initial weights, to the bit
        _assert_states_close(population.member(s), learner, atol=0)
    metrics = train_population(population, data, sources, schedule)
    for s, (seed, learner, source) in enumerate(zip(SEEDS, lone, sources, strict=True)):
        alone = train(learner, data, source, schedule, seed=seed)
        _assert_states_close(population.member(s), learner, ATOL)
        for metric, value in alone.items():
            assert metrics[metric][s] == pytest.approx(value, abs=ATOL), metric


@pytest.mark.parametrize("name", ["cql-lagrange-target-actor", "codac-static-cvar"])
def test_each_continuous_seed_gets_the_gradients_it_gets_alone(name):
    """The population's losses are summed over seeds: a mean would scale every seed's gradient by 1/S (Adam would
    hide that factor in the weights, so the gradients themselves are compared)."""
    config, (data, sources) = CONFIGS[name], _data()
    population = make_learner(config, data, sources, seed=SEEDS)
    rng = np.random.default_rng(1)
    batches = [data.batch(i, r(i, rng)) for i, r in ((rng.integers(len(data), size=16), r) for r in sources)]
    stacked = type(batches[0])(*(torch.stack(f) for f in zip(*batches, strict=True)))
    population._critic_loss(stacked, config.cql_weight)[0].backward()
    members = config.n_critics
    for s, (seed, source, batch) in enumerate(zip(SEEDS, sources, batches, strict=True)):
        lone = make_learner(config, data, source, seed=seed)
        torch.manual_seed(seed)  # the lone learner's draws come from the global generator, as in train()
        lone._critic_loss(batch, config.cql_weight)[0].backward()
        for (key, p), q in zip(population.critic.named_parameters(), lone.critic.parameters(), strict=True):
            torch.testing.assert_close(p.grad[s * members : (s + 1) * members], q.grad, atol=1e-6, rtol=1e-5, msg=key)


def test_continuous_population_resumes_to_the_bit_and_a_lone_run_resumes_from_its_checkpoint(tmp_path):
    config, (data, sources) = CONFIGS["codac-cvar-tuned-alpha"], _data()
    full = TrainConfig(n_updates=12, batch_size=16, checkpoint_every=6)
    half = TrainConfig(n_updates=6, batch_size=16, checkpoint_every=6)
    dirs = [tmp_path / f"seed{s}" for s in SEEDS]
    uninterrupted = make_learner(config, data, sources, seed=SEEDS)
    train_population(uninterrupted, data, sources, full)
    train_population(make_learner(config, data, sources, seed=SEEDS), data, sources, half, run_dirs=dirs)
    lone_dir = tmp_path / "lone"  # seed 1's checkpoint at update 6 is train()'s own format
    lone_dir.mkdir()
    (lone_dir / "checkpoint.pt").write_bytes((dirs[1] / "checkpoint.pt").read_bytes())
    resumed = make_learner(config, data, sources, seed=SEEDS)
    train_population(resumed, data, sources, full, run_dirs=dirs)
    for s in range(len(SEEDS)):
        _assert_states_close(resumed.member(s), uninterrupted.member(s), atol=0)
    lone = make_learner(config, data, sources[1], seed=SEEDS[1])
    train(lone, data, sources[1], full, seed=SEEDS[1], run_dir=lone_dir)
    _assert_states_close(uninterrupted.member(1), lone, ATOL)


def test_static_cvar_population_keeps_each_seeds_threshold_range():
    config, (data, sources) = CONFIGS["codac-static-cvar"], _data()
    ranges = [(-5.0, 1.0), (-2.0, 0.5), (-9.0, 3.0)]
    population = make_learner(config, data, sources, seed=SEEDS)
    assert population.scaler.bounds.shape == (3, 2)
    for s, (seed, source) in enumerate(zip(SEEDS, sources, strict=True)):
        lone = make_learner(config, data, source, seed=seed)
        member = population.member(s).scaler
        assert (member.low, member.high) == (lone.scaler.low, lone.scaler.high)
    explicit = CODAC(4, 2, [-1.0, -1.0], [1.0, 1.0], config, SEEDS, ranges)
    assert [(explicit.member(s).scaler.low, explicit.member(s).scaler.high) for s in range(3)] == ranges


def test_actor_sample_and_log_prob_are_the_distributions_to_the_bit():
    """The actor's explicit sampler replaces torch.distributions op for op: same draws, values and gradients."""
    torch.manual_seed(0)
    actor = TanhGaussianActor(3, 2, (16, 16), [-2.0, 0.0], [2.0, 1.0])
    obs = torch.randn(64, 3)
    torch.manual_seed(1)
    action, log_prob = actor(obs)
    (action.sum() + log_prob.sum()).backward()
    ours = [p.grad.clone() for p in actor.parameters()]
    actor.zero_grad()
    torch.manual_seed(1)
    dist = actor.distribution(obs)
    squashed = dist.rsample()
    ref_log_prob = dist.log_prob(squashed).sum(-1) - torch.log(actor.scale).sum()
    ref_action = squashed * actor.scale + actor.offset
    (ref_action.sum() + ref_log_prob.sum()).backward()
    assert torch.equal(action, ref_action) and torch.equal(log_prob, ref_log_prob)
    for got, want in zip(ours, (p.grad for p in actor.parameters()), strict=True):
        assert torch.equal(got, want)


def test_quantile_huber_loss_kept_seed_dims_are_each_seeds_own_mean():
    """A population's TD loss is each seed's mean over its members' batch, fractions and targets (CODAC's
    reduction), not a mean over seeds (1/S) nor a sum over fractions (x N)."""
    torch.manual_seed(0)
    pred, target, taus = torch.randn(3, 2, 5, 4), torch.randn(3, 2, 5, 6), torch.rand(3, 2, 5, 4)
    kept = quantile_huber_loss(pred, target, taus, keep=1)
    alone = torch.stack([quantile_huber_loss(p, t, u) for p, t, u in zip(pred, target, taus, strict=True)])
    torch.testing.assert_close(kept, alone)
    doubled = quantile_huber_loss(pred.repeat(1, 1, 1, 2), target, taus.repeat(1, 1, 1, 2), keep=1)
    torch.testing.assert_close(doubled, kept)  # N fractions twice over: the same loss


def test_shared_fractions_and_repeated_actor_states_equal_the_repeated_rows():
    """Computing the fractions' embedding (and the actor's network) once per state and repeating it is the same
    function as repeating the rows first: only the FLOPs differ."""
    torch.manual_seed(0)
    critic = QuantileEnsemble(2, 5, 1, (16, 16), layer_norm=True)
    x, xi = torch.randn(12, 5), torch.rand(4, 1)
    torch.testing.assert_close(critic(x, xi, repeats=3), critic(x, xi.repeat_interleave(3, dim=0)))
    actor = TanhGaussianActor(3, 2, (16, 16), [-1.0, -1.0], [1.0, 1.0])
    obs, noise = torch.randn(4, 3), torch.randn(12, 2)
    for got, want in zip(actor(obs, noise, repeats=3), actor(obs.repeat_interleave(3, dim=0), noise), strict=True):
        torch.testing.assert_close(got, want)
