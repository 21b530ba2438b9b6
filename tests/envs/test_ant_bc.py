"""A small dataset of RiskyAnt's closed-loop gaits (``risky/ant-tiny-v1``) teaches behaviour cloning to walk.

The gaits' actions are a function of the observation, so a plain regression of the actions on the observations
recovers a policy that walks; on ``risky/ant-v0`` (the MPC planner's data) the same fit stays near the start.
"""

from __future__ import annotations

import math
from pathlib import Path

import gymnasium as gym
import minari
import numpy as np
import pytest

import risky_envs  # noqa: F401
from drlhf_algos.offline.behaviour_cloning import behaviour_cloning
from risky_envs.datasets.builder import build

REPO_DATASETS = Path(__file__).resolve().parents[2] / "datasets"


def transitions(dataset_id: str) -> tuple[np.ndarray, np.ndarray]:
    episodes = list(minari.load_dataset(dataset_id).iterate_episodes())
    return np.concatenate([e.observations[:-1] for e in episodes]), np.concatenate([e.actions for e in episodes])


@pytest.mark.slow
def test_a_small_gait_dataset_teaches_bc_to_walk_toward_the_goal(tmp_path, monkeypatch):
    monkeypatch.setenv("RISKY_ENVS_RECIPES", str(REPO_DATASETS))
    monkeypatch.setenv("MINARI_DATASETS_PATH", str(tmp_path))
    build("risky/ant-tiny-v1")
    act, _ = behaviour_cloning(*transitions("risky/ant-tiny-v1"), updates=3000, seed=0)
    env = gym.make("RiskyAnt-v0")
    start = math.dist((2.0, 2.0), (8.0, 8.0))
    for seed in (100, 101):
        obs, _ = env.reset(seed=seed)
        for _ in range(150):
            obs, _, terminated, _, info = env.step(act(obs))
            if terminated:
                break
        assert info["distance_to_goal"] <= start - 3.0
