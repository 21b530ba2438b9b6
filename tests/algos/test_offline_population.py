"""Populations of discrete learners: several seeds trained as one batched computation, each as it would train alone."""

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
    learned_policy,
    make_learner,
    train,
    train_population,
)
from drlhf_algos.offline.losses import lagrange_multiplier_loss
from drlhf_algos.offline.networks import QuantileEnsemble

SEEDS = (3, 11, 5)
SMALL = dict(hidden=(32, 32))
QUANTILES = dict(n_quantiles=8, n_target_quantiles=8)
CONFIGS = {
    "cql": CQLConfig(**SMALL),
    "cql-lagrange": CQLConfig(**SMALL, lagrange=True, lagrange_threshold=0.5),
    "codac-expectation": CODACConfig(**SMALL, **QUANTILES, objective="expectation"),
    "codac-cvar": CODACConfig(**SMALL, **QUANTILES, objective="cvar"),
    "codac-static-cvar": CODACConfig(**SMALL, **QUANTILES, objective="static_cvar"),
}
# Seeds trained together and alone differ at most in float rounding (a batched matmul over S*E members instead of E):
# bitwise equal on the development machine over these 40 updates; other CPUs' kernels may round differently.
ATOL = 1e-5


def _data(n=500, cells=10, seed=0):
    rng = np.random.default_rng(seed)
    eye = np.eye(cells, dtype=np.float32)
    data = OfflineDataset(
        eye[rng.integers(0, cells, n)], rng.integers(0, 4, n), eye[rng.integers(0, cells, n)], rng.random(n) < 0.05
    )
    sources = [GaussianRewards(rng.standard_normal(n), 0.2 + rng.random(n)) for _ in SEEDS]
    return data, sources


def _members(learner, s):
    return learner.member(s).critic.state_dict()


@pytest.mark.parametrize("name", sorted(CONFIGS))
def test_each_seed_of_a_population_trains_as_it_would_alone(name):
    config, (data, sources) = CONFIGS[name], _data()
    schedule = TrainConfig(n_updates=40, batch_size=32, checkpoint_every=40)
    population = make_learner(config, data, sources, seed=SEEDS)
    lone = [make_learner(config, data, r, seed=s) for s, r in zip(SEEDS, sources, strict=True)]
    for s, learner in enumerate(lone):  # the same initial weights, to the bit
        for key, value in learner.critic.state_dict().items():
            assert torch.equal(_members(population, s)[key], value), key
    metrics = train_population(population, data, sources, schedule)
    for s, (seed, learner, source) in enumerate(zip(SEEDS, lone, sources, strict=True)):
        alone = train(learner, data, source, schedule, seed=seed)
        for key, value in learner.critic.state_dict().items():
            torch.testing.assert_close(_members(population, s)[key], value, atol=ATOL, rtol=0, msg=key)
        for metric, value in alone.items():
            assert metrics[metric][s] == pytest.approx(value, abs=ATOL), metric


@pytest.mark.parametrize("name", ["cql-lagrange", "codac-static-cvar"])
def test_each_seed_gets_the_gradient_it_gets_alone(name):
    """Adam hides a constant factor on the loss; the gradient itself would show the population loss averaged (1/S)
    instead of summed over seeds."""
    config, (data, sources) = CONFIGS[name], _data()
    population = make_learner(config, data, sources, seed=SEEDS)
    rng = np.random.default_rng(1)
    batches = [data.batch(i, r(i, rng)) for i, r in ((rng.integers(len(data), size=16), r) for r in sources)]
    stacked = type(batches[0])(*(torch.stack(f) for f in zip(*batches, strict=True)))
    weight = config.cql_weight * (population.lagrange.value if population.lagrange else 1.0)
    population._loss(stacked, weight)[0].backward()
    members = config.n_critics
    for s, (seed, source, batch) in enumerate(zip(SEEDS, sources, batches, strict=True)):
        lone = make_learner(config, data, source, seed=seed)
        torch.manual_seed(seed)  # the lone learner's draws come from the global generator, as in train()
        lone._loss(batch, config.cql_weight * (lone.lagrange.value if lone.lagrange else 1.0))[0].backward()
        for (key, p), q in zip(population.critic.named_parameters(), lone.critic.parameters(), strict=True):
            torch.testing.assert_close(p.grad[s * members : (s + 1) * members], q.grad, atol=1e-6, rtol=1e-5, msg=key)


def test_lagrange_dual_loss_gives_each_multiplier_its_own_gradient():
    log_values = torch.zeros(3, requires_grad=True)
    penalty = torch.tensor([2.0, 0.5, 1.0])
    lagrange_multiplier_loss(log_values, penalty, threshold=1.0).backward()
    alone = []
    for value in penalty:
        log_value = torch.zeros((), requires_grad=True)
        lagrange_multiplier_loss(log_value, value, threshold=1.0).backward()
        alone.append(log_value.grad)
    torch.testing.assert_close(log_values.grad, torch.stack(alone))  # -(penalty - threshold) each, not a third of it


def test_population_resumes_to_the_bit_and_a_lone_run_resumes_from_its_checkpoint(tmp_path):
    config, (data, sources) = CONFIGS["codac-static-cvar"], _data()
    full = TrainConfig(n_updates=20, batch_size=32, checkpoint_every=10)
    half = TrainConfig(n_updates=10, batch_size=32, checkpoint_every=10)
    dirs = [tmp_path / f"seed{s}" for s in SEEDS]
    uninterrupted = make_learner(config, data, sources, seed=SEEDS)
    train_population(uninterrupted, data, sources, full)
    train_population(make_learner(config, data, sources, seed=SEEDS), data, sources, half, run_dirs=dirs)
    lone_dir = tmp_path / "lone"  # seed 1's checkpoint at update 10 is train()'s own format
    lone_dir.mkdir()
    (lone_dir / "checkpoint.pt").write_bytes((dirs[1] / "checkpoint.pt").read_bytes())
    resumed = make_learner(config, data, sources, seed=SEEDS)
    train_population(resumed, data, sources, full, run_dirs=dirs)
    for key, value in uninterrupted.critic.state_dict().items():
        assert torch.equal(resumed.critic.state_dict()[key], value), key
    lone = make_learner(config, data, sources[1], seed=SEEDS[1])
    train(lone, data, sources[1], full, seed=SEEDS[1], run_dir=lone_dir)
    for key, value in lone.critic.state_dict().items():
        torch.testing.assert_close(_members(uninterrupted, 1)[key], value, atol=ATOL, rtol=0, msg=key)


def test_population_refuses_mismatched_checkpoints_and_inputs(tmp_path):
    config, (data, sources) = CONFIGS["cql"], _data()
    dirs = [tmp_path / f"seed{s}" for s in SEEDS]
    learner = make_learner(config, data, sources, seed=SEEDS)
    train_population(learner, data, sources, TrainConfig(n_updates=2, batch_size=8, checkpoint_every=1), dirs)
    (dirs[2] / "checkpoint.pt").unlink()
    fresh = make_learner(config, data, sources, seed=SEEDS)
    with pytest.raises(ValueError, match="missing: .*seed5"):
        train_population(fresh, data, sources, TrainConfig(n_updates=4, batch_size=8), dirs)
    with pytest.raises(ValueError, match="2 reward sources for 3 seeds"):
        train_population(fresh, data, sources[:2], TrainConfig(n_updates=4, batch_size=8))
    with pytest.raises(ValueError, match="sequence of seeds"):
        train_population(make_learner(config, data, sources[0], seed=3), data, sources[0], TrainConfig(n_updates=1))
    with pytest.raises(ValueError, match=r"learner.member\(s\)"):
        learned_policy(learner)
    with pytest.raises(ValueError, match="need a population"):
        make_learner(config, data, sources[0], seed=3).member(0)
    with pytest.raises(ValueError, match="compile=True"):
        make_learner(CQLConfig(**SMALL, compile=True), data, sources, seed=SEEDS)


def test_quantile_critic_takes_inputs_per_member():
    torch.manual_seed(0)
    net = QuantileEnsemble(3, 5, 4, (16, 16))
    x, taus = torch.randn(7, 5), torch.rand(7, 6)
    shared = net(x, taus)
    per_member = net(x.expand(3, 7, 5), taus.expand(3, 7, 6))
    torch.testing.assert_close(per_member, shared)
    different = net(torch.stack([x, 2 * x, x]), taus.expand(3, 7, 6))
    torch.testing.assert_close(different[[0, 2]], shared[[0, 2]])
    assert not torch.allclose(different[1], shared[1])
