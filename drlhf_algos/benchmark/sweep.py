"""A sweep over specs that skips finished runs, so an interrupted sweep resumes where it stopped."""

from __future__ import annotations

from collections.abc import Sequence

from drlhf_algos.benchmark.api import RunSpec
from drlhf_algos.benchmark.backends import get_backend
from drlhf_algos.benchmark.execute import read_result, resolve


def run_sweep(
    specs: Sequence[RunSpec],
    results_dir: str,
    backend: str = "local",
    n_workers: int = 1,
    address: str | None = None,
    progress: bool = True,
    populations: bool = True,
) -> list[dict]:
    """Run every spec without a stored result; return all results in the order of ``specs``.

    A spec without its config is resolved first (method, config, overrides), so a bad name or override fails before
    any work; one that carries its config (as ``drlhf bench`` builds them) is not resolved again. With
    ``populations``, the seeds of one (dataset, method, preset, config) run as one population (see ``backends``)."""
    runner = get_backend(backend)
    specs = [resolve(s)[0] for s in specs]
    todo = [s for s in specs if read_result(results_dir, s) is None]
    bar = None
    if progress and todo:
        from tqdm.auto import tqdm

        bar = tqdm(total=len(todo), desc="runs", unit="run")
    try:
        for result in runner(
            todo, results_dir, n_workers, address=address, progress=bar is not None, populations=populations
        ):
            if bar is not None:
                bar.set_postfix_str(f"{result['spec']['method']} seed {result['spec']['seed']}")
                bar.update()
    finally:
        if bar is not None:
            bar.close()
    return [read_result(results_dir, s) for s in specs]
