"""Shared fixtures of the algorithm tests."""

from __future__ import annotations

import pytest

TINY_GRIDWORLD = "risky/gridworld-layout1-tiny-v0"


@pytest.fixture(scope="session")
def tiny_gridworld_root(tmp_path_factory):
    """A Minari root holding the tiny Gridworld dataset, built once per session from its recipe."""
    from risky_envs.datasets.builder import build

    root = tmp_path_factory.mktemp("minari")
    with pytest.MonkeyPatch.context() as mp:
        mp.setenv("MINARI_DATASETS_PATH", str(root))
        build(TINY_GRIDWORLD)
    return root
