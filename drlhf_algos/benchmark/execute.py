"""Running one spec: resolve its method, run it, write its result atomically under the spec's key."""

from __future__ import annotations

import json
import os
import platform
import tempfile
import time
from dataclasses import dataclass, field
from importlib.metadata import PackageNotFoundError, version
from pathlib import Path

from drlhf_algos.benchmark.registry import resolve_method
from drlhf_algos.benchmark.spec import RunSpec

RESULT_FILE = "result.json"
CACHE_DIR = "cache"
_RECORDED_DISTRIBUTIONS = ("risky-rlhf", "torch", "numpy", "gymnasium", "gymnasium-robotics", "mujoco", "minari")


@dataclass(frozen=True)
class RunContext:
    """What the harness hands a method besides its spec."""

    workdir: Path
    """A folder private to this run (checkpoints, caches); it survives an interruption, so a method may resume."""
    progress: bool = False
    """Whether the method may draw progress bars."""
    cache_dir: Path | None = None
    """A folder shared by the runs of one results folder, for artefacts several runs reuse (reward models)."""


@dataclass
class RunOutcome:
    """What a method returns: per-episode evaluation metrics plus anything it wants reported."""

    episode_rewards: list[float]
    episode_violations: list[float]
    extra: dict = field(default_factory=dict)
    """JSON-plain extras, e.g. learning curves ``{"curve": {"step": [...], "reward": [...], "violations": [...]}}``."""


def library_versions() -> dict[str, str]:
    """Versions of the libraries that decide a result, recorded with every run."""
    versions = {"python": platform.python_version()}
    for dist in _RECORDED_DISTRIBUTIONS:
        try:
            versions[dist] = version(dist)
        except PackageNotFoundError:
            continue
    return versions


def write_json_atomic(path: Path, payload: dict) -> None:
    """Write JSON through a temporary file in the same folder and ``os.replace`` it into place."""
    path.parent.mkdir(parents=True, exist_ok=True)
    fd, tmp = tempfile.mkstemp(dir=path.parent, prefix=f".{path.name}.", suffix=".tmp")
    os.fchmod(fd, 0o644)  # mkstemp creates 0600; results are meant to be shared
    try:
        with os.fdopen(fd, "w") as f:
            json.dump(payload, f, indent=1, sort_keys=True)
            f.flush()
            os.fsync(f.fileno())
        os.replace(tmp, path)
    except BaseException:
        os.unlink(tmp)
        raise


def read_result(results_dir: str | os.PathLike, spec: RunSpec) -> dict | None:
    """The stored result of ``spec``, or None if it has not finished."""
    path = Path(results_dir) / spec.key() / RESULT_FILE
    if not path.exists():
        return None
    with open(path) as f:
        return json.load(f)


def _check_outcome(outcome: RunOutcome, method: str) -> None:
    if not isinstance(outcome, RunOutcome):
        raise TypeError(f"method {method!r} returned {type(outcome).__name__}, expected RunOutcome")
    n_r, n_v = len(outcome.episode_rewards), len(outcome.episode_violations)
    if n_r == 0 or n_r != n_v:
        raise ValueError(
            f"method {method!r}: episode_rewards ({n_r}) and episode_violations ({n_v}) must be equal, > 0"
        )


def execute(spec: RunSpec | dict, results_dir: str | os.PathLike, progress: bool = False) -> dict:
    """Run ``spec`` unless its result exists; return the stored result dict."""
    spec = spec if isinstance(spec, RunSpec) else RunSpec.from_dict(spec)
    existing = read_result(results_dir, spec)
    if existing is not None:
        return existing
    run_dir = Path(results_dir) / spec.key()
    method = resolve_method(spec.method)
    start = time.perf_counter()
    context = RunContext(workdir=run_dir / "work", progress=progress, cache_dir=Path(results_dir) / CACHE_DIR)
    outcome = method.run(spec, context)
    _check_outcome(outcome, spec.method)
    result = {
        "key": spec.key(),
        "spec": spec.to_dict(),
        "episode_rewards": [float(x) for x in outcome.episode_rewards],
        "episode_violations": [float(x) for x in outcome.episode_violations],
        "extra": outcome.extra,
        "versions": library_versions(),
        "wall_time_s": time.perf_counter() - start,
    }
    write_json_atomic(run_dir / RESULT_FILE, result)
    return result
