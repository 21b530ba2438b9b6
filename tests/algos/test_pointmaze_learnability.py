"""The offline learner can learn a continuous task at the quick budget: the Oracle reaches the PointMaze goal."""

from __future__ import annotations

import dataclasses

import numpy as np
import pytest

from drlhf_algos.benchmark import RunSpec, run_sweep


@pytest.mark.slow
def test_the_oracle_reaches_the_pointmaze_goal_from_a_small_dataset(tmp_path, monkeypatch):
    """CQL on the true rewards of 40 episodes of RiskyPointMaze-v2 layout 1 (a fifth of the published dataset),
    quick preset, two seeds: at least 0.8 of the evaluation episodes reach the goal on each.

    Measured with ``bench/oracle_curve.py`` (commit a65b4f8) on this data: success 1.00 at 2000 updates on seeds 0
    and 1 (0.55 and 0.00 at 500). On RiskyPointMaze-v1 (a decision every physics step) the same learner stays below
    0.5 on most checkpoints of most seeds (results/README.md), so this fails if the control rate or the learner
    regresses."""
    from risky_envs.datasets import build
    from risky_envs.datasets.recipe import load_recipe

    monkeypatch.setenv("MINARI_DATASETS_PATH", str(tmp_path / "minari"))
    recipe = load_recipe("risky/pointmaze/layout1-v2")
    small = dataclasses.replace(
        recipe, dataset_id="test/pointmaze/layout1-small-v2", episodes_per_policy=20, num_queries=200
    )
    build(small)
    specs = [
        RunSpec("risky_envs:RiskyPointMaze-v2", small.dataset_id, "Oracle", seed, "quick", (("layout", 1),))
        for seed in (0, 1)
    ]
    results = run_sweep(specs, str(tmp_path / "runs"), progress=False)
    successes = [float(np.mean(result["episode_successes"])) for result in results]
    assert all(s >= 0.8 for s in successes), successes
