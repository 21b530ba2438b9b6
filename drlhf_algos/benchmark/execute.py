"""Running one spec: resolve its method and config, run it, write its result atomically under the spec's key.

``result.json`` (format 2) holds ``key``, ``spec`` (with the resolved ``config``), ``episode_rewards``,
``episode_violations``, ``episode_successes`` (where the env reports success), ``extra`` (the method's
:class:`~drlhf_algos.benchmark.api.RunExtras`), ``versions`` and ``wall_time_s``. Format-1 folders (no config, no
successes) stay readable by the report.
"""

from __future__ import annotations

import os
import platform
import time
from dataclasses import replace
from importlib.metadata import PackageNotFoundError, version
from pathlib import Path

from drlhf_algos._atomic import write_json_atomic
from drlhf_algos.benchmark.api import RESULT_FILE, RunContext, RunExtras, RunOutcome, RunSpec
from drlhf_algos.benchmark.config_tree import apply_overrides, to_plain
from drlhf_algos.benchmark.registry import resolve_method
from drlhf_algos.benchmark.results import find_result

RESULT_FORMAT = 2
CACHE_DIR = "cache"
_RECORDED_DISTRIBUTIONS = ("risky-rlhf", "torch", "numpy", "gymnasium", "gymnasium-robotics", "mujoco", "minari")


def library_versions() -> dict[str, str]:
    """Versions of the libraries that decide a result, recorded with every run."""
    versions = {"python": platform.python_version()}
    for dist in _RECORDED_DISTRIBUTIONS:
        try:
            versions[dist] = version(dist)
        except PackageNotFoundError:
            continue
    return versions


def resolve_config(method_name: str, preset: str, overrides: dict):
    """``(method instance, config tree or None, its plain form)`` for ``preset`` with ``overrides`` applied; bad
    names or overrides raise ``ValueError`` naming the valid ones (call it before any work)."""
    method = resolve_method(method_name)
    make_config = getattr(method, "config", None)
    base = make_config(preset) if callable(make_config) else None
    config = apply_overrides(base, overrides, owner=f"method {method_name!r}")
    return method, config, (to_plain(config) if config is not None else {})


def resolve(spec: RunSpec | dict):
    """``(spec with its resolved config, method instance, config tree or None)``; see :func:`resolve_config`."""
    spec = spec if isinstance(spec, RunSpec) else RunSpec.from_dict(spec)
    method, config, plain = resolve_config(spec.method, spec.preset, dict(spec.overrides))
    return replace(spec, config=plain), method, config


def read_result(results_dir: str | os.PathLike, spec: RunSpec) -> dict | None:
    """The stored result of ``spec`` (resolved, see :func:`resolve`), or None if it has not finished: its
    ``result.json``, else its line of the folder's packed runs (:func:`~drlhf_algos.benchmark.results.find_result`)."""
    return find_result(results_dir, spec.key())


def _check_outcome(outcome: RunOutcome, method: str) -> None:
    if not isinstance(outcome, RunOutcome):
        raise TypeError(f"method {method!r} returned {type(outcome).__name__}, expected RunOutcome")
    if not isinstance(outcome.extras, RunExtras):
        raise TypeError(f"method {method!r}: RunOutcome.extras must be a RunExtras, got {type(outcome.extras)}")
    n_r, n_v = len(outcome.episode_rewards), len(outcome.episode_violations)
    if n_r == 0 or n_r != n_v:
        raise ValueError(
            f"method {method!r}: episode_rewards ({n_r}) and episode_violations ({n_v}) must be equal, > 0"
        )
    if outcome.episode_successes is not None and len(outcome.episode_successes) != n_r:
        raise ValueError(f"method {method!r}: episode_successes must have one entry per episode ({n_r})")


def _env_factory(spec: RunSpec):
    """The dataset's evaluation env, looked up only when a method asks for it (toy methods never do)."""
    from drlhf_algos.dataset_env import dataset_env

    factory = None

    def make():
        nonlocal factory
        if factory is None:
            factory = dataset_env(spec.dataset_id)
        return factory()

    return make


def execute(spec: RunSpec | dict, results_dir: str | os.PathLike, progress: bool = False) -> dict:
    """Run ``spec`` unless its result exists; return the stored result dict."""
    spec, method, config = resolve(spec)
    existing = read_result(results_dir, spec)
    if existing is not None:
        return existing
    run_dir = Path(results_dir) / spec.key()
    start = time.perf_counter()
    context = RunContext(
        workdir=run_dir / "work",
        run_dir=run_dir,
        seed=spec.seed,
        progress=progress,
        cache_dir=Path(results_dir) / CACHE_DIR,
        config=config,
        env_factory=_env_factory(spec),
    )
    outcome = method.run(spec, context)
    _check_outcome(outcome, spec.method)
    result = {
        "format": RESULT_FORMAT,
        "key": spec.key(),
        "spec": spec.to_dict(),
        "episode_rewards": [float(x) for x in outcome.episode_rewards],
        "episode_violations": [float(x) for x in outcome.episode_violations],
        "extra": outcome.extras.to_json(),
        "versions": library_versions(),
        "wall_time_s": time.perf_counter() - start,
    }
    if outcome.episode_successes is not None:
        result["episode_successes"] = [bool(x) for x in outcome.episode_successes]
    write_json_atomic(run_dir / RESULT_FILE, result)
    return result
