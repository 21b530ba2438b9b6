"""The harness runs the seeds of one (dataset, method, preset, config) as one population: each seed's result is the
one it gets run alone, up to float rounding, on the discrete Gridworld and the continuous PointMaze."""

from __future__ import annotations

import json
import shutil
from pathlib import Path

import numpy as np
import pytest
import torch

from drlhf_algos.benchmark import RunSpec, run_sweep
from drlhf_algos.benchmark.backends import populations_of
from drlhf_algos.benchmark.execute import CACHE_DIR
from drlhf_algos.offline import load_policy

DATASETS = {
    "risky_envs:RiskyGridworld-v0": "risky/gridworld-layout1-tiny-v0",
    "risky_envs:RiskyPointMaze-v0": "risky/pointmaze-layout1-tiny-v0",
}
SEEDS = (0, 1, 2)


@pytest.fixture(scope="module")
def minari_root(tmp_path_factory):
    pytest.importorskip("gymnasium_robotics")
    from risky_envs.datasets.builder import build

    root = tmp_path_factory.mktemp("minari")
    with pytest.MonkeyPatch.context() as mp:
        mp.setenv("MINARI_DATASETS_PATH", str(root))
        for dataset_id in DATASETS.values():
            build(dataset_id)
    return root


def _specs(env, method, seeds=SEEDS):
    return [RunSpec(env, DATASETS[env], method, s, "micro", (("layout", 1),)) for s in seeds]


def _policy_weights(run_dir: Path) -> dict[str, torch.Tensor]:
    policy = load_policy(run_dir / "policy.pt")
    nets = [m for m in vars(policy).values() if isinstance(m, torch.nn.Module)]
    return {f"{i}.{k}": v for i, net in enumerate(nets) for k, v in net.state_dict().items()}


def test_specs_differing_only_in_seed_form_one_population():
    env = "risky_envs:RiskyGridworld-v0"
    specs = _specs(env, "RLHF") + _specs(env, "D-RLHF", (0,)) + _specs(env, "RLHF", (7,))
    groups = populations_of(specs)
    assert [[s.seed for s in g] for g in groups] == [[0, 1, 2, 7], [0]]
    assert [len(g) for g in populations_of(specs, populations=False)] == [1] * 5


@pytest.mark.parametrize("env", sorted(DATASETS))
@pytest.mark.parametrize("method", [pytest.param("RLHF", marks=pytest.mark.slow), "D-RLHF"])
def test_a_population_of_seeds_gives_each_seed_its_lone_result(env, method, minari_root, tmp_path, monkeypatch):
    monkeypatch.setenv("MINARI_DATASETS_PATH", str(minari_root))
    alone = run_sweep(_specs(env, method), str(tmp_path / "alone"), progress=False, populations=False)
    # the lone runs' reward models, so that what is compared here is the offline population (the reward
    # populations' own equality: tests/algos/test_reward_population.py)
    shutil.copytree(tmp_path / "alone" / CACHE_DIR, tmp_path / "together" / CACHE_DIR)
    # seed 1 finishes alone first: the population then trains the two seeds still to do, and leaves seed 1 alone
    run_sweep(_specs(env, method, (1,)), str(tmp_path / "together"), progress=False)
    together = run_sweep(_specs(env, method), str(tmp_path / "together"), progress=False)
    for a, b in zip(together, alone, strict=True):
        assert a["key"] == b["key"] and a["spec"] == b["spec"]
        # float rounding of the batched matmuls (see tests/algos/test_offline_continuous_population.py) only
        np.testing.assert_allclose(a["episode_rewards"], b["episode_rewards"], atol=1e-3, rtol=1e-4)
        np.testing.assert_array_equal(a["episode_violations"], b["episode_violations"])
        assert a["extra"]["curve"]["update"] == b["extra"]["curve"]["update"]
        # rounding differences of ~1e-7 per update grow over training: measured up to 4e-5 after the micro
        # preset's 40 updates (PointMaze, static CVaR); a mis-wired seed or draw is off by >1e-2 after one update
        ours, theirs = (_policy_weights(tmp_path / d / a["key"]) for d in ("together", "alone"))
        for name, value in theirs.items():
            torch.testing.assert_close(ours[name], value, atol=2e-4, rtol=0, msg=lambda m, name=name: f"{name}: {m}")
    walls = [
        json.loads((tmp_path / "together" / r["key"] / "result.json").read_text())["wall_time_s"] for r in together
    ]
    assert walls[0] == walls[2] > 0  # seeds 0 and 2 trained together: the population's time split evenly
