"""``compile=True``: the whole loss computation compiles (``fullgraph=True`` makes any graph break an error), computes
what the eager update computes, and a resumed compiled run ends bitwise equal to an uninterrupted compiled one.

Compilation takes tens of seconds per learner on a 2-core CPU, so these tests are ``slow``.
"""

import dataclasses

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
)

pytestmark = pytest.mark.slow

CONFIGS = {
    "cql": CQLConfig(hidden=(16, 16), n_sampled_actions=2, lagrange=True),
    "codac-static": CODACConfig(
        hidden=(16, 16), n_quantiles=4, n_target_quantiles=4, n_sampled_actions=2, objective="static_cvar"
    ),
}


def _data(discrete: bool, n=200):
    rng = np.random.default_rng(0)
    obs = rng.standard_normal((n, 3)).astype(np.float32)
    actions = rng.integers(0, 3, n) if discrete else rng.uniform(-1, 1, (n, 2))
    dataset = OfflineDataset(obs, actions, np.roll(obs, -1, 0), rng.random(n) < 0.1)
    return dataset, GaussianRewards(rng.standard_normal(n), rng.random(n))


def _state(learner) -> dict:
    return {name: t.detach().clone() for name, t in learner.critic.state_dict().items()}


@pytest.mark.parametrize("discrete", [False, True], ids=["continuous", "discrete"])
@pytest.mark.parametrize("name", sorted(CONFIGS))
def test_compiled_update_computes_what_the_eager_update_computes(name, discrete):
    # With inductor's random draws falling back to torch's generator, eager and compiled see the same fractions,
    # sampled actions and thresholds: only float order differs.
    torch.set_num_threads(1)
    dataset, rewards = _data(discrete)
    batch = dataset.batch(np.arange(32), rewards.expected[:32])
    results = {}
    for compile_ in (False, True):
        learner = make_learner(dataclasses.replace(CONFIGS[name], compile=compile_), dataset, rewards, seed=1)
        torch.manual_seed(5)
        with torch._inductor.config.patch(fallback_random=True):
            metrics = [learner.update(batch) for _ in range(3)]
        results[compile_] = metrics, _state(learner)
    (eager, eager_state), (compiled, compiled_state) = results[False], results[True]
    for a, b in zip(eager, compiled, strict=True):
        assert a.keys() == b.keys()
        for key in a:
            assert b[key] == pytest.approx(a[key], rel=1e-4, abs=1e-5), key
    for key, value in eager_state.items():
        torch.testing.assert_close(compiled_state[key], value, rtol=1e-4, atol=1e-5)


@pytest.mark.parametrize("discrete", [False, True], ids=["continuous", "discrete"])
def test_a_resumed_compiled_run_ends_bitwise_equal_to_an_uninterrupted_one(discrete, tmp_path):
    torch.set_num_threads(1)
    dataset, rewards = _data(discrete)
    config = dataclasses.replace(CONFIGS["codac-static"], compile=True)
    schedule = TrainConfig(n_updates=30, batch_size=16, checkpoint_every=10)
    straight = make_learner(config, dataset, rewards, seed=3)
    train(straight, dataset, rewards, schedule, seed=7, run_dir=tmp_path / "straight")
    interrupted = make_learner(config, dataset, rewards, seed=3)
    train(interrupted, dataset, rewards, dataclasses.replace(schedule, n_updates=20), seed=7, run_dir=tmp_path / "r")
    resumed = make_learner(config, dataset, rewards, seed=3)  # a fresh learner, as a restarted process builds
    train(resumed, dataset, rewards, schedule, seed=7, run_dir=tmp_path / "r")
    a, b = straight.state_dict(), resumed.state_dict()
    for part in ("critic", "target_critic"):
        for key, value in a[part].items():
            assert torch.equal(b[part][key], value), (part, key)
