"""The run contract as a third party meets it: the README's example method, as printed, beside a paper method."""

from __future__ import annotations

import json
import os
import re
import shlex
import subprocess
import sys
from pathlib import Path

import numpy as np
import pytest

from drlhf_algos.cli import main
from drlhf_algos.config import PRESET_EPISODES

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


def write_readme_project(parent: Path) -> Path:
    """The README's example project, written under ``parent`` from the README's own blocks: the layout block's
    files, each from the block whose first line names it (``# my_rlhf/...``), the one marked empty as empty."""
    layout = readme_block("my_rlhf/                 the project folder")
    assert "__init__.py      empty" in layout
    files = {"pyproject.toml": "# my_rlhf/pyproject.toml", "my_rlhf/method.py": "# my_rlhf/my_rlhf/method.py"}
    for rel, first_line in files.items():
        assert Path(rel).name in layout
        (parent / "my_rlhf" / rel).parent.mkdir(parents=True, exist_ok=True)
        (parent / "my_rlhf" / rel).write_text(readme_block(first_line))
    (parent / "my_rlhf" / "my_rlhf" / "__init__.py").write_text("")
    return parent / "my_rlhf"


@pytest.fixture
def third_party(tmp_path, monkeypatch):
    """The README's example project, written out exactly as printed, its folder on the import path."""
    monkeypatch.syspath_prepend(str(write_readme_project(tmp_path / "thirdparty")))


def test_readme_pyproject_is_a_complete_project_naming_the_entry_point(tmp_path):
    """What ``pip install -e my_rlhf`` needs: [build-system], [project] name and version (setuptools' own schema
    check), and an entry point whose module is the package's file."""
    from setuptools.config.pyprojecttoml import read_configuration

    tomllib = pytest.importorskip("tomllib")  # Python 3.11+
    project = write_readme_project(tmp_path)
    toml = tomllib.loads((project / "pyproject.toml").read_text())
    assert toml["build-system"]["build-backend"] == "setuptools.build_meta"
    assert toml["project"]["name"] == "my-rlhf" and toml["project"]["version"] == "0.1.0"
    entry = toml["project"]["entry-points"]["drlhf_algos.methods"]
    assert entry == {"MY-RLHF": THIRD_PARTY}
    module, factory = THIRD_PARTY.split(":")
    assert (project / (module.replace(".", "/") + ".py")).is_file()
    assert f"def {factory}():" in (project / "my_rlhf" / "method.py").read_text()
    config = read_configuration(project / "pyproject.toml")  # raises on a schema error, e.g. no version
    assert config["project"]["entry-points"]["drlhf_algos.methods"] == entry


def test_readme_command_without_packaging_runs_as_printed(minari_root, tmp_path):
    """The README's ``PYTHONPATH=my_rlhf drlhf bench ...`` line, run in a fresh process from the folder holding
    the project, on the tiny Gridworld dataset at the micro preset."""
    write_readme_project(tmp_path)
    block = readme_block("# run from the folder that holds the project folder my_rlhf/")
    (line,) = [line for line in block.splitlines() if line.startswith("PYTHONPATH=")]
    words = shlex.split(line, comments=True)
    assignment, command = words[0], words[1:]
    assert assignment == "PYTHONPATH=my_rlhf" and command[:2] == ["drlhf", "bench"]
    env = {**os.environ, "PYTHONPATH": "my_rlhf", "MINARI_DATASETS_PATH": str(minari_root), "OMP_NUM_THREADS": "1"}
    extra = ["--envs", "RiskyGridworld-v0", "--dataset", DATASETS["RiskyGridworld-v0"], "--preset", "micro"]
    drlhf = str(Path(sys.executable).parent / "drlhf")
    done = subprocess.run(
        [drlhf, *command[1:], *extra, "--results", "runs", "--quiet"],
        cwd=tmp_path,
        env=env,
        capture_output=True,
        text=True,
        timeout=600,
    )
    assert done.returncode == 0, done.stderr
    results = [json.loads(p.read_text()) for p in (tmp_path / "runs").glob("*/result.json")]
    assert sorted(r["spec"]["method"] for r in results) == ["D-RLHF", "RLHF", THIRD_PARTY]
    assert all(len(r["episode_rewards"]) == PRESET_EPISODES["micro"] for r in results)


def test_preset_episodes_are_the_paper_methods_evaluation_budget():
    from drlhf_algos.methods import method_config

    for preset, episodes in PRESET_EPISODES.items():
        assert method_config("D-RLHF", preset).evaluation.episodes == episodes
    assert PRESET_EPISODES["micro"] != 100  # so a method that ignored the preset would be caught above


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
    assert len(mine["episode_rewards"]) == len(paper["episode_rewards"]) == PRESET_EPISODES["micro"]
    for result in (mine, paper):  # both evaluated in the env the dataset records
        assert (result["spec"]["env_id"], result["spec"]["env_kwargs"]) == (env, {"layout": 1})
    assert mine["spec"]["config"] == {} and paper["spec"]["config"]["train"]["n_updates"] == 40
    if env == "RiskyGridworld-v0":  # reward 1 at the goal only; cloning the preferred paths reaches it
        assert set(mine["episode_rewards"]) <= {0.0, 1.0} and np.mean(mine["episode_rewards"]) > 0.5
    else:  # PointMaze reports success: it is carried through to the result and the table
        assert len(mine["episode_successes"]) == PRESET_EPISODES["micro"] and "Success rate" in out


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
