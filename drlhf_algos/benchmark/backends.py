"""Where specs run: local worker processes (one torch thread each) or a Ray cluster. Same specs, same results.

Specs that differ only in their seed run as one population (:func:`~drlhf_algos.benchmark.execute.execute_population`:
one task, the offline learners of its seeds trained as one batched computation) unless ``populations=False``.
"""

from __future__ import annotations

import concurrent.futures as cf
import multiprocessing as mp
import os
import sys
from collections.abc import Callable, Iterable, Iterator

from drlhf_algos.benchmark.api import RunSpec
from drlhf_algos.benchmark.execute import execute, execute_population, population_key

BACKENDS = ("local", "ray")


def _init_worker() -> None:
    """One torch thread per worker: small RL nets are bound by per-op overhead, and processes share the cores."""
    os.environ.setdefault("OMP_NUM_THREADS", "1")
    try:
        import torch
    except ImportError:
        return
    torch.set_num_threads(1)


def populations_of(specs: Iterable[RunSpec], populations: bool = True) -> list[list[RunSpec]]:
    """``specs`` grouped by everything but the seed, in order of first appearance (one spec each without
    ``populations``)."""
    if not populations:
        return [[spec] for spec in specs]
    groups: dict[str, list[RunSpec]] = {}
    for spec in specs:
        groups.setdefault(population_key(spec), []).append(spec)
    return list(groups.values())


def _execute_group(specs: list[dict], results_dir: str, progress: bool = False) -> list[dict]:
    if len(specs) == 1:
        return [execute(specs[0], results_dir, progress=progress)]
    return execute_population([RunSpec.from_dict(s) for s in specs], results_dir, progress=progress)


def run_local(
    specs: Iterable[RunSpec],
    results_dir: str,
    n_workers: int,
    address: str | None = None,
    progress: bool = False,
    populations: bool = True,
) -> Iterator[dict]:
    """Yield results as they finish; ``n_workers == 1`` runs in this process, and only then may a run draw its own
    progress bars (``progress``): bars from several worker processes would overwrite each other. ``address`` is
    accepted for the common backend signature and ignored."""
    groups = [[spec.to_dict() for spec in group] for group in populations_of(specs, populations)]
    if n_workers <= 1:
        _init_worker()
        for group in groups:
            yield from _execute_group(group, results_dir, progress=progress)
        return
    # spawn, not fork: forking a process that already holds torch/OpenMP thread pools can deadlock.
    ctx = mp.get_context("spawn")
    with cf.ProcessPoolExecutor(n_workers, mp_context=ctx, initializer=_init_worker) as pool:
        futures = [pool.submit(_execute_group, group, results_dir) for group in groups]
        for future in cf.as_completed(futures):
            yield from future.result()


def describe_run(spec: dict) -> str:
    """``<method> seed <seed> on <dataset id> (<preset>)``: how progress lines name a run."""
    return f"{spec['method']} seed {spec['seed']} on {spec['dataset_id']} ({spec['preset']})"


def _ray_execute(specs: list[dict], results_dir: str, progress: bool = False) -> list[dict]:
    _init_worker()
    if progress:  # forwarded to the driver by Ray (log_to_driver), prefixed with the worker's pid
        for spec in specs:
            print(f"started {describe_run(spec)}", flush=True)
    return _execute_group(specs, results_dir)


def _finished_line(done: int, total: int, result: dict) -> str:
    return f"finished {done}/{total}: {describe_run(result['spec'])} in {result['wall_time_s']:.1f} s"


def run_ray(
    specs: Iterable[RunSpec],
    results_dir: str,
    n_workers: int,
    address: str | None = None,
    progress: bool = False,
    populations: bool = True,
) -> Iterator[dict]:
    """Yield results as they finish on Ray; ``address=None`` starts a local Ray instance with ``n_workers`` CPUs.
    Runs draw no progress bars on Ray; with ``progress`` each run prints a line when it starts (on its worker,
    forwarded by Ray) and the driver one when it finishes (``finished 3/28: D-RLHF seed 1 on ... in 212.0 s``).

    Workers write results to ``results_dir``, so it must be a path every node sees (a shared filesystem).
    """
    try:
        import ray
    except ImportError as exc:
        raise RuntimeError("the ray backend needs Ray: pip install 'risky-rlhf[ray]'") from exc
    started_here = not ray.is_initialized()
    if started_here:
        if address:
            ray.init(address=address, log_to_driver=progress)
        else:
            ray.init(num_cpus=max(n_workers, 1), include_dashboard=False, log_to_driver=progress)
    try:
        remote = ray.remote(num_cpus=1)(_ray_execute)
        groups = [[spec.to_dict() for spec in group] for group in populations_of(specs, populations)]
        pending = [remote.remote(group, os.path.abspath(results_dir), progress) for group in groups]
        total, finished = sum(len(group) for group in groups), 0
        while pending:
            done, pending = ray.wait(pending, num_returns=1)
            for result in ray.get(done[0]):
                finished += 1
                if progress:
                    from tqdm.auto import tqdm

                    tqdm.write(_finished_line(finished, total, result), file=sys.stderr)  # above the runs bar
                yield result
    finally:
        if started_here:
            ray.shutdown()


def get_backend(name: str) -> Callable[..., Iterator[dict]]:
    """The runner ``(specs, results_dir, n_workers, address=None, progress=False, populations=True) -> results`` of
    a backend."""
    runners = {"local": run_local, "ray": run_ray}
    if name not in runners:
        raise ValueError(f"unknown backend {name!r}; valid: {list(BACKENDS)}")
    return runners[name]
