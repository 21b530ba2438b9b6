"""drlhf objective-paths on runs that predate the record: the exact path from the dataset and the run's extras."""

from __future__ import annotations

import json

import numpy as np
import pytest

from drlhf_algos.cli import main as drlhf
from drlhf_algos.methods.objective_path import cell_positions
from drlhf_algos.methods.sigma_check import reference_paths
from drlhf_algos.preferences import from_minari
from drlhf_algos.reference import state_labels

DATASET = "risky/gridworld-layout1-v0"


@pytest.fixture(scope="module")
def minari_root(tmp_path_factory):
    from risky_envs.datasets.builder import build

    root = tmp_path_factory.mktemp("minari")
    with pytest.MonkeyPatch.context() as mp:
        mp.setenv("MINARI_DATASETS_PATH", str(root))
        build(DATASET)
    return root


def _plans():
    from drlhf_algos.preferences.plans import Plan
    from risky_envs.datasets import load_recipe, noise_free_paths

    return {v: Plan(p["observations"], p["actions"]) for v, p in noise_free_paths(load_recipe(DATASET)).items()}


def _episode_path(data, indices, n_cols):
    """The [x, y] path of the flat transitions ``indices``: their observations, then the last next observation."""
    labels = state_labels(data.observations[indices]).tolist() + [int(data.next_observations()[indices[-1]].argmax())]
    return cell_positions(labels, n_cols)


def _write(root, method, seed, config, extra):
    spec = {"env_id": "RiskyGridworld-v0", "dataset_id": DATASET, "method": method, "seed": seed, "preset": "quick"}
    spec.update(env_kwargs={"layout": 1}, overrides={}, config=config)
    result = {"key": f"{method}-{seed}", "spec": spec, "episode_rewards": [1.0, 1.0], "episode_violations": [3, 0]}
    path = root / f"{method}-{seed}" / "result.json"
    path.parent.mkdir(parents=True)
    path.write_text(json.dumps({**result, "extra": extra, "versions": {}, "wall_time_s": 1.0}))
    return path


def test_an_oracle_run_follows_on_the_short_path_only(minari_root, tmp_path, monkeypatch, capsys):
    """The true reward (1 at the goal, gamma 0.99) prefers the dataset's nominal risky path (8 steps) to its safe
    one (12): a run that recorded one path of each followed on the first only; a learned-reward run without a reward
    map gets one error line naming its file and the field."""
    import gymnasium as gym

    monkeypatch.setenv("MINARI_DATASETS_PATH", str(minari_root))
    data = from_minari(DATASET)
    geometry = gym.make("risky_envs:RiskyGridworld-v0", layout=1).unwrapped.task_geometry()
    paths = {k: _episode_path(data, v, geometry["n_cols"]) for k, v in reference_paths(data, _plans()).items()}
    assert len(paths["risky"]) == 9 and len(paths["safe"]) == 13
    oracle = {"reward": None, "offline": {"gamma": 0.99, "class": "CQLConfig"}, "sample_rewards": False}
    extra = {"geometry": geometry, "trajectories": [paths["risky"], paths["safe"]]}
    _write(tmp_path / "results", "Oracle", 0, oracle, extra)
    assert drlhf(["objective-paths", str(tmp_path / "results"), "--out", str(tmp_path / "out")]) == 0
    table = capsys.readouterr().out
    assert "| Oracle | expectation | true | 0 | risky | 0.50 | 0.50 |" in table
    runs = (tmp_path / "out" / "runs.csv").read_text().splitlines()
    assert runs[1].startswith(f"{DATASET},quick,Oracle,0,expectation,true,") and runs[1].endswith("True,0.50,0.50,2")
    value = float(runs[1].split(",")[6])
    assert value == pytest.approx(0.99**7, abs=0.01)  # the goal reward 7 steps after the first, noise aside
    bad = _write(tmp_path / "bad", "RLHF", 0, {**oracle, "reward": {"class": "BradleyTerryConfig"}}, extra)
    assert drlhf(["objective-paths", str(tmp_path / "bad")]) == 2
    err = capsys.readouterr().err
    assert str(bad) in err and "'extra.reward_map'" in err


def test_sigma_check_cells_get_the_exact_path_from_the_d_rlhf_runs_reward_map(minari_root, tmp_path, monkeypatch):
    """A D-RLHF run's reward map (here: the true reward per state, cost-normalised) gives the check's mean; with
    sigma_safe set for a closed-form switch at ratio 3 on that mean, the exact reference takes the risky path at
    ratio 0 and the safe one at ratio 4, as the closed form does."""
    import gymnasium as gym

    from drlhf_algos.methods.objective_report import format_sigma_check, sigma_check_rows
    from drlhf_algos.methods.sigma_check import path_weights, sigma_for_switch
    from drlhf_algos.offline.normalise import fit_normaliser

    monkeypatch.setenv("MINARI_DATASETS_PATH", str(minari_root))
    data = from_minari(DATASET)
    geometry = gym.make("risky_envs:RiskyGridworld-v0", layout=1).unwrapped.task_geometry()
    states = state_labels(data.observations)
    unique = np.unique(states)
    by_state = np.array([data.privileged.rewards[states == s].mean() for s in unique])
    mean = by_state[np.searchsorted(unique, states)]
    normaliser = fit_normaliser(mean, "cost")
    reward_map = {"state": unique.tolist(), "mean": by_state.tolist(), "std": [0.1] * len(unique), "count": []}
    offline = {"gamma": 0.99, "cvar_alpha": 0.1, "objective": "static_cvar"}
    config = {"reward": {"class": "DistributionalConfig"}, "offline": offline, "sample_rewards": True}
    extra = {"geometry": geometry, "reward_map": reward_map, "reward_normalisation": normaliser.record()}
    _write(tmp_path / "results", "D-RLHF", 0, config, extra)
    risky = data.privileged.costs > 0
    weights = {k: path_weights(normaliser(mean), risky, v, 0.99) for k, v in reference_paths(data, _plans()).items()}
    sigma = sigma_for_switch(weights["risky"], weights["safe"], 0.1)
    rows = []
    for ratio in (0.0, 4.0):
        cvar = {f"cvar_{k}": w.cvar(sigma, ratio, 0.1) for k, w in weights.items()}
        rows.append({"ratio": ratio, "sigma_safe": sigma, "safe_path": 0.0, **cvar})
    runs = tmp_path / "runs.json"
    runs.write_text(json.dumps({f"{DATASET}:0": {"layout": "v0-1", "seed": 0, "rows": rows}}))
    found = sigma_check_rows(str(runs), str(tmp_path / "results"), {DATASET: _plans()})
    assert [(r["closed_form"], r["exact"], r["observed"]) for r in found] == [("risky",) * 3, ("safe", "safe", "risky")]
    assert found[0]["sigma_safe_of_map"] == pytest.approx(sigma)
    assert "takes the exact reference's path in 1 of 2 cells" in format_sigma_check(found)
