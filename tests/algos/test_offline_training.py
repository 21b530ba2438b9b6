"""Training reliability: SIGKILL + resume equals an uninterrupted run, non-finite losses stop the run cleanly."""

import os
import pathlib
import signal
import subprocess
import sys
import textwrap
import time

import numpy as np
import pytest
import torch

from drlhf_algos.offline import (
    CODACConfig,
    FixedRewards,
    NonFiniteLossError,
    OfflineDataset,
    TrainConfig,
    make_learner,
    train,
)

ROOT = pathlib.Path(__file__).resolve().parents[2]

# A tiny continuous static-CVaR CODAC with the Lagrange multiplier and Gaussian rewards: every RNG and every piece
# of learner state (critics, targets, actor, temperature, multiplier, optimisers) takes part.
CHILD = textwrap.dedent("""
    import sys, time
    import numpy as np, torch
    from drlhf_algos.offline import CODACConfig, GaussianRewards, OfflineDataset, TrainConfig, make_learner, train
    torch.set_num_threads(1)
    run_dir, delay = sys.argv[1], float(sys.argv[2])
    rng = np.random.default_rng(0)
    obs = rng.standard_normal((200, 3)).astype(np.float32)
    dataset = OfflineDataset(obs, rng.uniform(-1, 1, (200, 2)), np.roll(obs, -1, 0), rng.random(200) < 0.1)
    rewards = GaussianRewards(rng.standard_normal(200), rng.random(200))
    config = CODACConfig(hidden=(16, 16), n_quantiles=4, n_target_quantiles=4, n_sampled_actions=2,
                         objective="static_cvar", lagrange=True)
    learner = make_learner(config, dataset, rewards, seed=3)
    train(learner, dataset, rewards, TrainConfig(n_updates=120, batch_size=16, checkpoint_every=10), seed=7,
          run_dir=run_dir, on_update=lambda step, metrics: time.sleep(delay))
""")


def _child(run_dir, delay: float) -> subprocess.Popen:
    env = {**os.environ, "PYTHONPATH": str(ROOT), "OMP_NUM_THREADS": "1"}
    return subprocess.Popen(
        [sys.executable, "-c", CHILD, str(run_dir), str(delay)], env=env, stdout=subprocess.PIPE, stderr=subprocess.PIPE
    )


def _tensors(state, prefix=""):
    if isinstance(state, torch.Tensor):
        yield prefix, state
    elif isinstance(state, dict):
        for key, value in state.items():
            yield from _tensors(value, f"{prefix}/{key}")
    elif isinstance(state, list | tuple):
        for i, value in enumerate(state):
            yield from _tensors(value, f"{prefix}/{i}")


def test_sigkill_and_resume_ends_bitwise_equal_to_an_uninterrupted_run(tmp_path):
    killed = _child(tmp_path / "killed", delay=0.05)
    checkpoint = tmp_path / "killed" / "checkpoint.pt"
    deadline = time.monotonic() + 60
    while not checkpoint.exists() and time.monotonic() < deadline and killed.poll() is None:
        time.sleep(0.05)
    time.sleep(0.3)  # a few updates past the checkpoint, so the kill loses work that must be redone
    assert killed.poll() is None, killed.communicate()
    os.kill(killed.pid, signal.SIGKILL)
    killed.wait()
    assert killed.returncode == -signal.SIGKILL
    step_at_kill = torch.load(checkpoint, weights_only=True)["step"]
    assert 0 < step_at_kill < 120
    for run_dir in ("killed", "straight"):  # resume the killed run; run the other from scratch
        proc = _child(tmp_path / run_dir, delay=0.0)
        assert proc.wait(timeout=120) == 0, proc.communicate()
    resumed = torch.load(checkpoint, weights_only=True)
    straight = torch.load(tmp_path / "straight" / "checkpoint.pt", weights_only=True)
    assert resumed["step"] == straight["step"] == 120
    pairs = list(zip(_tensors(resumed), _tensors(straight), strict=True))
    assert len(pairs) > 20
    for (name, a), (other, b) in pairs:
        assert name == other and torch.equal(a, b), name
    assert resumed["numpy_rng"] == straight["numpy_rng"]


class _ExplodingRewards:
    """True rewards until update ``at``, then infinity."""

    def __init__(self, n: int, at: int):
        self.expected, self.calls, self.at = np.zeros(n, np.float32), 0, at

    def __call__(self, indices, rng):
        self.calls += 1
        return np.full(indices.shape, np.inf if self.calls >= self.at else 0.0, np.float32)


def _discrete_data(n=64):
    rng = np.random.default_rng(0)
    obs = rng.standard_normal((n, 2)).astype(np.float32)
    return OfflineDataset(obs, rng.integers(0, 2, n), obs, np.ones(n, bool))


def test_non_finite_loss_stops_with_the_quantity_named_and_keeps_the_last_checkpoint(tmp_path):
    dataset = _discrete_data()
    rewards = _ExplodingRewards(len(dataset), at=13)
    config = CODACConfig(hidden=(8, 8), n_quantiles=4, n_target_quantiles=4)
    learner = make_learner(config, dataset, FixedRewards(rewards.expected))
    with pytest.raises(NonFiniteLossError, match="critic_td_loss at update 13.*last good checkpoint"):
        train(
            learner,
            dataset,
            rewards,
            TrainConfig(n_updates=50, batch_size=8, checkpoint_every=5),
            seed=0,
            run_dir=tmp_path,
        )
    kept = torch.load(tmp_path / "checkpoint.pt", weights_only=True)
    assert kept["step"] == 10
    assert all(torch.isfinite(t).all() for _, t in _tensors(kept["learner"]["critic"]))
    assert not (tmp_path / "checkpoint.pt.tmp").exists()


def test_a_finished_run_resumes_to_nothing_and_rewards_must_cover_the_dataset(tmp_path):
    dataset = _discrete_data()
    rewards = FixedRewards(np.zeros(len(dataset)))
    config = CODACConfig(hidden=(8, 8), n_quantiles=4, n_target_quantiles=4)
    train_config = TrainConfig(n_updates=6, batch_size=8, checkpoint_every=3)
    learner = make_learner(config, dataset, rewards)
    assert train(learner, dataset, rewards, train_config, seed=0, run_dir=tmp_path)
    again = make_learner(config, dataset, rewards, seed=1)
    assert train(again, dataset, rewards, train_config, seed=0, run_dir=tmp_path) == {}
    for a, b in zip(learner.critic.parameters(), again.critic.parameters(), strict=True):
        assert torch.equal(a, b)  # loaded from the final checkpoint
    with pytest.raises(ValueError, match="rewards cover 3 transitions"):
        train(learner, dataset, FixedRewards(np.zeros(3)), train_config, seed=0)
