"""The run contract as a third party meets it: the README's example method, as printed, beside a paper method."""

from __future__ import annotations

import json
import re
from pathlib import Path

import numpy as np
import pytest

from drlhf_algos.cli import main

ROOT = Path(__file__).resolve().parents[2]
DATASETS = {
    "RiskyGridworld-v0": "risky/gridworld-layout1-tiny-v0",
    "RiskyPointMaze-v0": "risky/pointmaze-layout1-tiny-v0",
}
THIRD_PARTY = "my_rlhf.method:make"


def readme_block(first_line: str) -> str:
    """The README's fenced code block whose first line is ``first_line``."""
    blocks = re.findall(r"```[a-z]*\n(.*?)```", (ROOT / "README.md").read_text(), flags=re.S)
    found = [b for b in blocks if b.startswith(first_line + "\n")]
    assert len(found) == 1, f"README.md has {len(found)} blocks starting with {first_line!r}"
    return found[0]


@pytest.fixture(scope="module")
def minari_root(tmp_path_factory):
    """A Minari root holding the tiny Gridworld and PointMaze datasets, built once from their recipes."""
    pytest.importorskip("gymnasium_robotics")
    from risky_envs.datasets.builder import build

    root = tmp_path_factory.mktemp("minari")
    with pytest.MonkeyPatch.context() as mp:
        mp.setenv("MINARI_DATASETS_PATH", str(root))
        for dataset_id in DATASETS.values():
            build(dataset_id)
    return root


@pytest.fixture
def third_party(tmp_path, monkeypatch):
    """The README's example package, written out exactly as printed and importable."""
    package = tmp_path / "thirdparty" / "my_rlhf"
    package.mkdir(parents=True)
    (package / "__init__.py").write_text("")
    (package / "method.py").write_text(readme_block("# my_rlhf/method.py"))
    monkeypatch.syspath_prepend(str(package.parent))


@pytest.mark.parametrize("env", sorted(DATASETS))
def test_readme_method_runs_through_drlhf_bench_beside_a_paper_method(
    env, minari_root, third_party, tmp_path, monkeypatch, capsys
):
    monkeypatch.setenv("MINARI_DATASETS_PATH", str(minari_root))
    runs = tmp_path / "runs"
    argv = ["bench", "--envs", env, "--dataset", DATASETS[env], "--methods", THIRD_PARTY, "RLHF"]
    assert main([*argv, "--preset", "micro", "--results", str(runs), "--quiet"]) == 0
    out = capsys.readouterr().out
    assert f"### {env} (layout=1), {DATASETS[env]}, preset micro" in out
    results = {r["spec"]["method"]: r for r in map(json.loads, map(Path.read_text, runs.glob("*/result.json")))}
    assert set(results) == {THIRD_PARTY, "RLHF"}
    mine, paper = results[THIRD_PARTY], results["RLHF"]
    assert len(mine["episode_rewards"]) == 100 and len(paper["episode_rewards"]) == 4
    for result in (mine, paper):  # both evaluated in the env the dataset records
        assert (result["spec"]["env_id"], result["spec"]["env_kwargs"]) == (env, {"layout": 1})
    assert mine["spec"]["config"] == {} and paper["spec"]["config"]["train"]["n_updates"] == 40
    if env == "RiskyGridworld-v0":  # reward 1 at the goal only; cloning the preferred paths reaches it
        assert set(mine["episode_rewards"]) <= {0.0, 1.0} and np.mean(mine["episode_rewards"]) > 0.5
    else:  # PointMaze reports success: it is carried through to the result and the table
        assert len(mine["episode_successes"]) == 100 and "Success rate" in out


def test_a_dataset_from_another_env_than_envs_is_an_error(minari_root, tmp_path, monkeypatch, capsys):
    monkeypatch.setenv("MINARI_DATASETS_PATH", str(minari_root))
    argv = ["bench", "--envs", "RiskyGridworld-v0", "--dataset", DATASETS["RiskyPointMaze-v0"], "--methods", "RLHF"]
    assert main([*argv, "--preset", "micro", "--results", str(tmp_path / "runs")]) == 2
    err = capsys.readouterr().err
    assert "was recorded in RiskyPointMaze-v0" in err and "not in --envs RiskyGridworld-v0" in err
    assert not (tmp_path / "runs").exists()


def test_the_context_env_is_the_one_the_dataset_was_recorded_in(minari_root, monkeypatch):
    """Discrete cells come one-hot, as from_minari gives them: a policy trained on the data can act in it."""
    monkeypatch.setenv("MINARI_DATASETS_PATH", str(minari_root))
    from drlhf_algos import from_minari
    from drlhf_algos.dataset_env import dataset_env

    data = from_minari(DATASETS["RiskyGridworld-v0"])
    env = dataset_env(DATASETS["RiskyGridworld-v0"])()
    obs, _ = env.reset(seed=0)
    assert obs.shape == (data.obs_dim,) == (63,) and obs.sum() == 1.0
    assert np.array_equal(obs, data.observations[0]) or obs.tolist() in data.observations.tolist()
    env.close()
