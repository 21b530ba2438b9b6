"""Building a recipe: Minari integrity, the table's invariants, determinism, atomicity and locking."""

from __future__ import annotations

import dataclasses
import json
import os
import signal
import subprocess
import sys
import time

import gymnasium as gym
import minari
import numpy as np
import pytest

from risky_envs.datasets import builder, manifest
from risky_envs.datasets.builder import build
from risky_envs.datasets.reader import load_preference_dataset
from risky_envs.datasets.recipe import load_recipe

TINY = "toy/chain-tiny-v0"


def test_minari_integrity(built):
    recipe = load_recipe(TINY)
    dataset = minari.load_dataset(TINY)
    env = gym.make(recipe.env_id, **recipe.env_kwargs)
    assert dataset.total_episodes == 2 * recipe.episodes_per_policy
    assert dataset.observation_space == env.observation_space and dataset.action_space == env.action_space
    steps = 0
    for ep in dataset.iterate_episodes():
        t = len(ep)
        steps += t
        assert ep.observations.shape == (t + 1, 2) and ep.actions.shape == (t,)
        assert ep.infos["cost"].shape == (t + 1,) and ep.infos["in_risky_region"].dtype == bool
        assert ep.terminations[-1] or ep.truncations[-1]
        np.testing.assert_array_equal(ep.rewards, ep.infos["reward_step"][1:] + ep.infos["reward_goal"][1:])
    assert steps == dataset.total_steps
    assert minari.list_local_datasets().keys() == {TINY}
    assert dataset.recover_environment().spec.kwargs == recipe.env_kwargs


def test_episodes_replay_from_their_stored_seeds(built):
    """Episode k is exactly what its behaviour policy does from env.reset(seed=stored seed)."""
    recipe = load_recipe(TINY)
    dataset = minari.load_dataset(TINY)
    policies = json.loads(dataset.storage.metadata["behaviour_policies"])
    assert [p["variant"] for p in policies] == ["risky", "risk_averse"]
    from risky_envs.datasets.collect import run_episode
    from risky_envs.policies import make_policy

    env = gym.make(recipe.env_id, **recipe.env_kwargs)
    for ep, meta in zip(dataset.iterate_episodes(), dataset.storage.get_episode_metadata(range(12)), strict=True):
        variant = policies[0]["variant"] if ep.id < policies[0]["episodes"][1] else policies[1]["variant"]
        assert meta["policy"] == variant
        again = run_episode(env, make_policy(env, variant, 0), meta["seed"])
        np.testing.assert_array_equal(again.observations, ep.observations)


def test_preference_table_invariants_and_metadata(built):
    data = load_preference_dataset(TINY)
    t, lengths = data.table, data.episode_lengths
    recipe = load_recipe(TINY)
    assert t.num_queries == recipe.num_queries
    assert np.all(t.episode_1 != t.episode_2)
    for e, s in ((t.episode_1, t.start_1), (t.episode_2, t.start_2)):
        assert np.all(s >= 0) and np.all((s + t.length <= lengths[e]) | ((s == 0) & (lengths[e] < t.length)))
    risky = t.episode_1 < recipe.episodes_per_policy
    other_risky = t.episode_2 < recipe.episodes_per_policy
    assert np.all(t.label[risky == other_risky] == 0.5)  # same-policy pairs are ties
    assert set(t.label[risky != other_risky].tolist()) <= {0.0, 1.0}
    metadata = data.dataset.storage.metadata
    assert metadata["preference_schema_version"] == 1 and metadata["preference_file"] == "preferences.csv"
    assert json.loads(metadata["preference_annotators"])[0]["name"] == "paper"
    assert json.loads(metadata["recipe"]) == recipe.to_dict()
    assert set(json.loads(metadata["library_versions"])) >= {"gymnasium", "gymnasium-robotics", "mujoco", "minari"}


def test_rebuilding_is_a_no_op_but_a_changed_recipe_is_refused(built):
    recipe = load_recipe(TINY)
    assert build(recipe) == built
    with pytest.raises(ValueError, match="different recipe"):
        build(dataclasses.replace(recipe, num_queries=41))
    assert load_preference_dataset(TINY).table.num_queries == 40  # the installed dataset is untouched


def test_two_builds_are_identical(tmp_path, monkeypatch):
    entries = []
    for name in ("a", "b"):
        monkeypatch.setenv("MINARI_DATASETS_PATH", str(tmp_path / name))
        entries.append(manifest.entry_for(build(TINY)))
    assert entries[0]["files"] == entries[1]["files"]  # byte-identical HDF5, metadata and table
    assert entries[0]["content_sha256"] == entries[1]["content_sha256"]


def test_build_matches_the_pinned_fixture_manifest(built):
    from risky_envs.datasets.downloader import pinned_manifest_path

    pinned = manifest.read_manifest(pinned_manifest_path())["datasets"][TINY]
    if pinned["versions"] != manifest.library_versions():
        pytest.skip(f"pinned for {pinned['versions']}, installed {manifest.library_versions()}")
    assert manifest.entry_for(built) == pinned


def test_another_seed_gives_other_labels(tmp_path, monkeypatch):
    recipe = load_recipe(TINY)
    other = dataclasses.replace(recipe, dataset_id="toy/chain-seed8-v0", seed=8)
    a = load_preference_dataset(build(recipe).relative_to(tmp_path / "minari").as_posix()).table
    b = load_preference_dataset(build(other).relative_to(tmp_path / "minari").as_posix()).table
    assert not np.array_equal(a.start_1, b.start_1)


def test_dict_observations_are_stored_per_key(minari_root):
    recipe = dataclasses.replace(
        load_recipe(TINY), dataset_id="toy/chain-dict-v0", env_kwargs={"length": 10, "slip": 0.3, "dict_obs": True}
    )
    build(recipe)
    ep = minari.load_dataset("toy/chain-dict-v0")[0]
    assert ep.observations["position"].shape == (len(ep) + 1, 1) and ep.observations["lane"].shape == (len(ep) + 1,)
    batch = load_preference_dataset("toy/chain-dict-v0").segments()
    assert batch.observations_1.shape[2] == 3  # position + one-hot lane, like gymnasium.spaces.flatten


def test_failed_build_leaves_nothing_listed_and_the_next_succeeds(minari_root, monkeypatch):
    """A build that raises midway (after the episodes were collected) installs nothing."""

    def broken(*args, **kwargs):
        raise RuntimeError("injected failure")

    with monkeypatch.context() as patch:
        patch.setattr(builder, "label", broken)
        with pytest.raises(RuntimeError, match="injected"):
            build(TINY)
    assert minari.list_local_datasets() == {}
    assert not (minari_root / TINY).exists() and list((minari_root / ".staging").iterdir()) == []
    build(TINY)
    assert list(minari.list_local_datasets()) == [TINY]


SLOW_BUILD = """
import sys, time, pathlib
import risky_envs.datasets.table as table
marker = pathlib.Path(sys.argv[1])
original = table.write_csv
def slow_write(path, prefs):
    marker.write_text("writing")
    time.sleep(float(sys.argv[2]))
    return original(path, prefs)
table.write_csv = slow_write
from risky_envs.datasets.builder import build
print(build("toy/chain-tiny-v0"))
"""


def _spawn(tmp_path, name: str, sleep: float) -> tuple[subprocess.Popen, object]:
    marker = tmp_path / name
    proc = subprocess.Popen([sys.executable, "-c", SLOW_BUILD, str(marker), str(sleep)], stdout=subprocess.PIPE)
    return proc, marker


def _wait_for(path, timeout=60.0):
    deadline = time.monotonic() + timeout
    while not path.exists():
        assert time.monotonic() < deadline, f"{path} never appeared"
        time.sleep(0.05)


def test_build_killed_midway_leaves_nothing_listed(tmp_path, minari_root):
    proc, marker = _spawn(tmp_path, "marker", 60)
    _wait_for(marker)  # the episodes are in Minari's HDF5 file inside staging, the table is being written
    os.kill(proc.pid, signal.SIGKILL)
    proc.wait()
    assert minari.list_local_datasets() == {}
    assert not (minari_root / TINY).exists()
    build(TINY)
    assert list(minari.list_local_datasets()) == [TINY]
    assert list((minari_root / ".staging").iterdir()) == []  # the stale staging folder was cleaned up


def test_concurrent_builds_of_one_id(tmp_path, minari_root):
    first, first_marker = _spawn(tmp_path, "first", 3.0)
    _wait_for(first_marker)  # the first build is inside its locked section
    second, second_marker = _spawn(tmp_path, "second", 0.0)
    outputs = [proc.communicate(timeout=120)[0].decode().strip() for proc in (first, second)]
    assert [first.returncode, second.returncode] == [0, 0]
    assert outputs[0] == outputs[1] == str(minari_root.resolve() / TINY)
    assert not second_marker.exists()  # the second waited on the lock, found the dataset built, did not rebuild
    assert list(minari.list_local_datasets()) == [TINY]
    load_preference_dataset(TINY)  # the table still matches its sha256


class _InfoKeysChange(gym.Env):
    """Breaks Minari's rule: the reset info lacks a key that the step infos have."""

    observation_space = gym.spaces.Discrete(2)
    action_space = gym.spaces.Discrete(2)

    def reset(self, *, seed=None, options=None):
        super().reset(seed=seed)
        return 0, {"cost": 0.0}

    def step(self, action):
        return 1, 0.0, True, False, {"cost": 0.0, "reward_x": 0.0}


def test_info_keys_that_change_between_steps_are_a_clear_error():
    from risky_envs.datasets.collect import run_episode

    class Zero:
        def predict(self, observation, state=None, episode_start=None, deterministic=True):
            return 0, None

    with pytest.raises(ValueError, match=r"info keys at step 1 \['cost', 'reward_x'\] differ from the reset's"):
        run_episode(_InfoKeysChange(), Zero(), seed=0)
