"""Where specs run: local worker processes (one torch thread each) or a Ray cluster. Same specs, same results."""

from __future__ import annotations

import concurrent.futures as cf
import multiprocessing as mp
import os
from collections.abc import Callable, Iterable, Iterator

from drlhf_algos.benchmark.api import RunSpec
from drlhf_algos.benchmark.execute import execute

BACKENDS = ("local", "ray")


def _init_worker() -> None:
    """One torch thread per worker: small RL nets are bound by per-op overhead, and processes share the cores."""
    os.environ.setdefault("OMP_NUM_THREADS", "1")
    try:
        import torch
    except ImportError:
        return
    torch.set_num_threads(1)


def run_local(
    specs: Iterable[RunSpec], results_dir: str, n_workers: int, address: str | None = None, progress: bool = False
) -> Iterator[dict]:
    """Yield results as they finish; ``n_workers == 1`` runs in this process, and only then may a run draw its own
    progress bars (``progress``): bars from several worker processes would overwrite each other. ``address`` is
    accepted for the common backend signature and ignored."""
    specs = list(specs)
    if n_workers <= 1:
        _init_worker()
        for spec in specs:
            yield execute(spec, results_dir, progress=progress)
        return
    # spawn, not fork: forking a process that already holds torch/OpenMP thread pools can deadlock.
    ctx = mp.get_context("spawn")
    with cf.ProcessPoolExecutor(n_workers, mp_context=ctx, initializer=_init_worker) as pool:
        futures = [pool.submit(execute, spec.to_dict(), results_dir) for spec in specs]
        for future in cf.as_completed(futures):
            yield future.result()


def _ray_execute(spec: dict, results_dir: str) -> dict:
    _init_worker()
    return execute(spec, results_dir)


def run_ray(
    specs: Iterable[RunSpec], results_dir: str, n_workers: int, address: str | None = None, progress: bool = False
) -> Iterator[dict]:
    """Yield results as they finish on Ray; ``address=None`` starts a local Ray instance with ``n_workers`` CPUs.
    Runs draw no progress bars of their own on Ray (``progress`` is ignored).

    Workers write results to ``results_dir``, so it must be a path every node sees (a shared filesystem).
    """
    try:
        import ray
    except ImportError as exc:
        raise RuntimeError("the ray backend needs Ray: pip install 'risky-rlhf[ray]'") from exc
    started_here = not ray.is_initialized()
    if started_here:
        if address:
            ray.init(address=address, log_to_driver=False)
        else:
            ray.init(num_cpus=max(n_workers, 1), include_dashboard=False, log_to_driver=False)
    try:
        remote = ray.remote(num_cpus=1)(_ray_execute)
        pending = [remote.remote(spec.to_dict(), os.path.abspath(results_dir)) for spec in specs]
        while pending:
            done, pending = ray.wait(pending, num_returns=1)
            yield ray.get(done[0])
    finally:
        if started_here:
            ray.shutdown()


def get_backend(name: str) -> Callable[..., Iterator[dict]]:
    """The runner ``(specs, results_dir, n_workers, address=None, progress=False) -> results`` of a backend."""
    runners = {"local": run_local, "ray": run_ray}
    if name not in runners:
        raise ValueError(f"unknown backend {name!r}; valid: {list(BACKENDS)}")
    return runners[name]
