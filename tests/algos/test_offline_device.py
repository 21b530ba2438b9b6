"""The offline learners' ``train.device`` option: auto / cpu / cuda, unchanged results and run keys on CPU."""

from __future__ import annotations

import numpy as np
import pytest
import torch

from drlhf_algos.config import to_plain
from drlhf_algos.offline import CODACConfig, GaussianRewards, OfflineDataset, TrainConfig, train, train_population
from drlhf_algos.offline.config import resolve_device
from drlhf_algos.pipeline import build_learner

CUDA = torch.cuda.is_available()
CONFIG = CODACConfig(hidden=(32, 32), n_quantiles=8, n_target_quantiles=8, objective="static_cvar")
SCHEDULE = TrainConfig(n_updates=6, batch_size=16, checkpoint_every=3)


def _data(n=200):
    rng = np.random.default_rng(0)
    obs = rng.normal(size=(n, 3)).astype(np.float32)
    data = OfflineDataset(obs, rng.uniform(-1, 1, size=(n, 2)), obs + 0.1, np.arange(n) % 40 == 39)
    return data, GaussianRewards(rng.standard_normal(n), np.full(n, 0.3))


def test_device_setting_is_checked_and_keeps_the_run_keys():
    with pytest.raises(ValueError, match=r"train.device must be one of \['auto', 'cpu', 'cuda'\], got 'gpu'"):
        TrainConfig(device="gpu")
    assert "device" not in to_plain(TrainConfig())  # the default leaves committed run keys as they are
    assert to_plain(TrainConfig(device="auto"))["device"] == "auto"
    assert resolve_device("cpu") == torch.device("cpu")
    assert resolve_device("auto") == torch.device("cuda" if CUDA else "cpu")


@pytest.mark.skipif(CUDA, reason="checks the refusal where torch sees no CUDA device")
def test_cuda_without_a_device_is_refused_in_one_line():
    with pytest.raises(ValueError, match="train.device is 'cuda' but torch sees no CUDA device"):
        resolve_device("cuda")


@pytest.mark.skipif(CUDA, reason="auto means the CPU only where there is no CUDA device")
def test_auto_on_a_cpu_machine_trains_exactly_as_before():
    data, rewards = _data()
    results = []
    for device in ("cpu", "auto"):
        learner = build_learner(CONFIG, data, rewards, seed=2, device=device)
        assert learner.device == torch.device("cpu")
        results.append((train(learner, data, rewards, SCHEDULE, seed=2), learner.critic.state_dict()))
    assert results[0][0] == results[1][0]
    assert all(torch.equal(v, results[1][1][k]) for k, v in results[0][1].items())


@pytest.mark.skipif(not CUDA, reason="needs a CUDA device")
def test_a_population_on_cuda_trains_each_seed_as_alone_and_resumes(tmp_path):
    data, rewards = _data()
    seeds = (2, 4)
    population = build_learner(CONFIG, data, [rewards] * 2, seed=list(seeds), device="cuda")
    dirs = [tmp_path / str(s) for s in seeds]
    train_population(population, data, rewards, SCHEDULE, run_dirs=dirs)
    for s, seed in enumerate(seeds):
        lone = build_learner(CONFIG, data, rewards, seed=seed, device="cuda")
        train(lone, data, rewards, SCHEDULE, seed=seed)
        for key, value in lone.critic.state_dict().items():
            torch.testing.assert_close(population.member(s).critic.state_dict()[key], value, atol=1e-4, rtol=0)
    resumed = build_learner(CONFIG, data, [rewards] * 2, seed=list(seeds), device="cuda")
    assert train_population(resumed, data, rewards, SCHEDULE, run_dirs=dirs) == {}  # finished: nothing to redo
