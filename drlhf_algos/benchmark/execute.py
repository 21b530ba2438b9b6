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
from drlhf_algos.benchmark.registry import resolve_method
from drlhf_algos.benchmark.results import find_result
from drlhf_algos.config import PRESET_EPISODES, apply_overrides, to_plain
from drlhf_algos.preferences.integrity import dataset_digest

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
    """``(method instance, config tree or None, its plain form)`` for ``preset`` with ``overrides`` applied: the one
    place a config is resolved. Bad names or overrides raise ``ValueError`` naming the valid ones (call it before
    any work)."""
    method = resolve_method(method_name)
    make_config = getattr(method, "config", None)
    base = make_config(preset) if callable(make_config) else None
    config = apply_overrides(base, overrides, owner=f"method {method_name!r}")
    return method, config, (to_plain(config) if config is not None else {})


def _stored_tree(spec: RunSpec, method):
    """The config tree a resolved ``spec`` carries, read back from its plain form (not resolved again)."""
    make_config = getattr(method, "config", None)
    if not callable(make_config):
        raise ValueError(f"method {spec.method!r} has no config tree, but its spec carries a config")
    tree = spec.config_tree(type(make_config(spec.preset)))
    if to_plain(tree) != spec.config:
        raise ValueError(f"the config of {spec.method} seed {spec.seed} does not read back as it was stored")
    return tree


def resolve(spec: RunSpec | dict):
    """``(spec with its resolved config and dataset digest, method instance, config tree or None)``. A spec that
    already carries its config (:meth:`RunSpec.with_config`) keeps it; one that does not is resolved by
    :func:`resolve_config`. A spec whose digest is no longer its installed dataset's is refused: the dataset changed
    after the spec was made, and its result would be stored under the old content's key."""
    spec = spec if isinstance(spec, RunSpec) else RunSpec.from_dict(spec)
    if spec.config:
        method = resolve_method(spec.method)
        config = _stored_tree(spec, method)
    else:
        method, config, _ = resolve_config(spec.method, spec.preset, dict(spec.overrides))
        spec = spec.with_config(config)
    digest = dataset_digest(spec.dataset_id) or ""
    if spec.dataset_digest and digest and digest != spec.dataset_digest:
        raise ValueError(
            f"dataset {spec.dataset_id} changed after this run was planned (content {digest}, planned on "
            f"{spec.dataset_digest}): start the sweep again"
        )
    return replace(spec, dataset_digest=spec.dataset_digest or digest), method, config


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


class RunFailed(RuntimeError):
    """A method's run raised; the message names the run key, method, seed and dataset (the cause is chained)."""


def _context(spec: RunSpec, config, results_dir: str | os.PathLike, progress: bool) -> RunContext:
    run_dir = Path(results_dir) / spec.key()
    return RunContext(
        workdir=run_dir / "work",
        run_dir=run_dir,
        seed=spec.seed,
        progress=progress,
        cache_dir=Path(results_dir) / CACHE_DIR,
        config=config,
        env_factory=_env_factory(spec),
        eval_episodes=PRESET_EPISODES[spec.preset],
    )


def _failed(specs: list[RunSpec], err: Exception) -> RunFailed:
    spec = specs[0]
    seeds = ", ".join(str(s.seed) for s in specs)
    keys = ", ".join(s.key() for s in specs)
    what = f"run {keys} ({spec.method} seed {seeds} on {spec.dataset_id})"
    return RunFailed(f"{what}: {err if isinstance(err, ValueError) else f'{type(err).__name__}: {err}'}")


def _write_result(spec: RunSpec, outcome: RunOutcome, run_dir: Path, wall_time_s: float) -> dict:
    result = {
        "format": RESULT_FORMAT,
        "key": spec.key(),
        "spec": spec.to_dict(),
        "episode_rewards": [float(x) for x in outcome.episode_rewards],
        "episode_violations": [float(x) for x in outcome.episode_violations],
        "extra": outcome.extras.to_json(),
        "versions": library_versions(),
        "wall_time_s": wall_time_s,
    }
    if outcome.episode_successes is not None:
        result["episode_successes"] = [bool(x) for x in outcome.episode_successes]
    write_json_atomic(run_dir / RESULT_FILE, result)
    return result


def execute(spec: RunSpec | dict, results_dir: str | os.PathLike, progress: bool = False) -> dict:
    """Run ``spec`` unless its result exists; return the stored result dict. A run that raises (an invalid action
    of its policy included) writes no result and raises :class:`RunFailed` naming it."""
    spec, method, config = resolve(spec)
    existing = read_result(results_dir, spec)
    if existing is not None:
        return existing
    context = _context(spec, config, results_dir, progress)
    start = time.perf_counter()
    try:
        outcome = method.run(spec, context)
        _check_outcome(outcome, spec.method)
    except Exception as err:
        raise _failed([spec], err) from err
    return _write_result(spec, outcome, context.run_dir, time.perf_counter() - start)


def population_key(spec: RunSpec) -> str:
    """What the seeds of one population share: the spec's run key with its seed set to 0."""
    return replace(spec, seed=0).key()


def execute_population(specs, results_dir: str | os.PathLike, progress: bool = False) -> list[dict]:
    """Run ``specs`` (seeds of one dataset, method, preset and config) whose results do not exist yet, as one
    population where the method offers ``run_population`` (the paper methods: their offline learners trained as
    one batched computation); otherwise one after another (:func:`execute`). Each seed's result is written as its
    lone run writes it; ``wall_time_s`` is the population's wall time divided by its seeds. Returns the results in
    the order of ``specs``."""
    resolved = [resolve(s) for s in specs]
    if len({population_key(spec) for spec, _, _ in resolved}) > 1:
        raise ValueError("a population's specs may differ in their seed only")
    todo = [(spec, config) for spec, _, config in resolved if read_result(results_dir, spec) is None]
    method = resolved[0][1]
    if len(todo) < 2 or not callable(getattr(method, "run_population", None)):
        return [execute(spec, results_dir, progress) for spec, _, _ in resolved]
    todo_specs = [spec for spec, _ in todo]
    contexts = [_context(spec, config, results_dir, progress) for spec, config in todo]
    start = time.perf_counter()
    try:
        outcomes = method.run_population(todo_specs, contexts)
        for outcome in outcomes:
            _check_outcome(outcome, todo_specs[0].method)
    except Exception as err:
        raise _failed(todo_specs, err) from err
    wall = (time.perf_counter() - start) / len(todo)
    for spec, outcome, context in zip(todo_specs, outcomes, contexts, strict=True):
        _write_result(spec, outcome, context.run_dir, wall)
    return [read_result(results_dir, spec) for spec, _, _ in resolved]
