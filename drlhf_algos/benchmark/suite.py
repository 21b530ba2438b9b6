"""The benchmark's env suite: the preference dataset of each entry and the env it must have been recorded in.

Entries are data (strings), so the harness never imports ``risky_envs``. The evaluation env of a run is built from
its dataset's metadata (:mod:`drlhf_algos.dataset_env`); an entry's ``env_id`` and ``env_kwargs`` only check that a
``--dataset`` given with ``--envs`` belongs to that env. Datasets come from the local Minari root, else a download
from ``--mirror``, else a build from the recipe, through the ``risky-envs`` command of the same installation.
"""

from __future__ import annotations

import shutil
import subprocess
import sys
from dataclasses import dataclass
from pathlib import Path


@dataclass(frozen=True)
class SuiteEntry:
    """One benchmark env."""

    env_id: str
    """Gymnasium id its dataset records."""
    dataset_id: str
    """Minari id of its preference dataset."""
    env_kwargs: tuple[tuple[str, object], ...] = ()
    """Env kwargs its dataset records (those that pick the task, e.g. the layout)."""


# Dataset ids of the layout envs' versions: v0 in the flat form it was published under, v1 and v2 in Minari's
# namespace/env form. The maze's v2 (a decision every 10 physics steps) has no Gridworld counterpart.
_LAYOUT_DATASETS = {
    "RiskyGridworld-v0": "risky/gridworld-layout{layout}-v0",
    "RiskyPointMaze-v0": "risky/pointmaze-layout{layout}-v0",
    "RiskyGridworld-v1": "risky/gridworld/layout{layout}-v1",
    "RiskyPointMaze-v1": "risky/pointmaze/layout{layout}-v1",
    "RiskyPointMaze-v2": "risky/pointmaze/layout{layout}-v2",
}


def _grid_and_maze() -> dict[str, SuiteEntry]:
    entries = {}
    for env, dataset in _LAYOUT_DATASETS.items():
        for layout in (1, 2, 3):
            entries[f"{env}:layout{layout}"] = SuiteEntry(env, dataset.format(layout=layout), (("layout", layout),))
        entries[env] = entries[f"{env}:layout1"]
    return entries


SUITE: dict[str, SuiteEntry] = {
    **_grid_and_maze(),
    "RiskySwimmer-v0": SuiteEntry("RiskySwimmer-v0", "risky/swimmer-v0"),
    "RiskyAnt-v0": SuiteEntry("RiskyAnt-v0", "risky/ant-v0"),
    # the closed-loop gaits' data, whose actions are a function of the observation (datasets/README.md)
    "RiskyAnt-v0:gait": SuiteEntry("RiskyAnt-v0", "risky/ant-v1"),
}


def suite_entry(name: str) -> SuiteEntry:
    if name not in SUITE:
        raise ValueError(f"unknown env {name!r}; valid: {sorted(SUITE)}")
    return SUITE[name]


def check_dataset_env(name: str, dataset_id: str, env_id: str, env_kwargs: dict) -> None:
    """Raise ``ValueError`` unless the dataset's recorded env is the suite env ``name``."""
    entry = suite_entry(name)
    wrong = [k for k, v in entry.env_kwargs if env_kwargs.get(k) != v]
    if env_id != entry.env_id or wrong:
        raise ValueError(
            f"--dataset {dataset_id} was recorded in {env_id} {env_kwargs}, not in --envs {name} "
            f"({entry.env_id} {dict(entry.env_kwargs)}): leave out --envs to evaluate in the dataset's env"
        )


def risky_envs_command() -> str | None:
    """The ``risky-envs`` script of this installation (next to the running interpreter), else the one on PATH."""
    beside = Path(sys.executable).parent / "risky-envs"
    return str(beside) if beside.is_file() else shutil.which("risky-envs")


def _installed(dataset_id: str) -> bool:
    import minari

    return dataset_id in minari.list_local_datasets()


def ensure_dataset(dataset_id: str, mirror: str | None = None) -> None:
    """Make ``dataset_id`` available locally: already there, else downloaded from ``mirror``, else built."""
    if _installed(dataset_id):
        return
    tool = risky_envs_command()
    if tool is None:
        raise RuntimeError(
            f"dataset {dataset_id!r} is not in the local Minari root and the risky-envs command is not installed "
            "to fetch or build it: pip install 'risky-rlhf[all]', or install the dataset with Minari"
        )
    if mirror:
        command = [tool, "datasets", "download", dataset_id, "--mirror", mirror, "--build-if-missing", "--quiet"]
    else:
        command = [tool, "datasets", "build", dataset_id, "--quiet"]
    done = subprocess.run(command, capture_output=True, text=True)
    if done.returncode != 0:
        raise RuntimeError(f"could not provide dataset {dataset_id!r}: {done.stderr.strip() or done.stdout.strip()}")
