"""The benchmark's env suite: evaluation env id + kwargs and the preference dataset of each entry.

Entries are data (strings), so the harness never imports ``risky_envs``: the ``risky_envs:`` prefix of the env
ids makes Gymnasium import the suite when an env is made. Datasets come from the local Minari root, else a
download from ``--mirror``, else a build from the recipe, through the ``risky-envs`` command line.
"""

from __future__ import annotations

import shutil
import subprocess
from dataclasses import dataclass


@dataclass(frozen=True)
class SuiteEntry:
    """One benchmark env."""

    env_id: str
    """Gymnasium id used for evaluation."""
    dataset_id: str
    """Minari id of its preference dataset."""
    env_kwargs: tuple[tuple[str, object], ...] = ()
    """Evaluation env kwargs (the dataset recipe's)."""


def _grid_and_maze() -> dict[str, SuiteEntry]:
    entries = {}
    for env, name in (("RiskyGridworld-v0", "gridworld"), ("RiskyPointMaze-v0", "pointmaze")):
        for layout in (1, 2, 3):
            entry = SuiteEntry(f"risky_envs:{env}", f"risky/{name}-layout{layout}-v0", (("layout", layout),))
            entries[f"{env}:layout{layout}"] = entry
        entries[env] = entries[f"{env}:layout1"]
    return entries


SUITE: dict[str, SuiteEntry] = {
    **_grid_and_maze(),
    "RiskySwimmer-v0": SuiteEntry("risky_envs:RiskySwimmer-v0", "risky/swimmer-v0"),
    "RiskyAnt-v0": SuiteEntry("risky_envs:RiskyAnt-v0", "risky/ant-v0"),
}


def suite_entry(name: str) -> SuiteEntry:
    if name not in SUITE:
        raise ValueError(f"unknown env {name!r}; valid: {sorted(SUITE)}")
    return SUITE[name]


def _installed(dataset_id: str) -> bool:
    import minari

    return dataset_id in minari.list_local_datasets()


def ensure_dataset(dataset_id: str, mirror: str | None = None) -> None:
    """Make ``dataset_id`` available locally: already there, else downloaded from ``mirror``, else built."""
    if _installed(dataset_id):
        return
    tool = shutil.which("risky-envs")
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
