"""Wall time of S seeds of one (dataset, method) run as one population against one seed alone, through the harness.

For each env, ``drlhf bench`` runs the method with seed 0 alone, then with seeds 0..S-1 (their reward models one
batched population, then their offline learners another) into fresh results folders, in one
process with one torch thread; the datasets are provided before any timing. Prints both walls, their ratio and the
stage seconds summed over the seeds (reward model, offline RL, evaluation). ``--seed-by-seed`` also times the S
seeds run one after another, the harness's old way.

    python bench/population_cost.py [--envs RiskyGridworld-v0 RiskyPointMaze-v0] [--method D-RLHF] [--seeds 8]
        [--preset quick] [--seed-by-seed] [--keep-datasets]
"""

from __future__ import annotations

import argparse
import contextlib
import json
import os
import tempfile
import time
from pathlib import Path


def _timed(drlhf, argv: list[str], results: Path) -> tuple[float, dict[str, float]]:
    start = time.perf_counter()
    with open(os.devnull, "w") as quiet, contextlib.redirect_stdout(quiet):  # the tables are not what is measured
        code = drlhf([*argv, "--results", str(results), "--quiet"])
    wall = time.perf_counter() - start
    if code != 0:
        raise SystemExit(f"drlhf {' '.join(argv)} failed")
    stages: dict[str, float] = {}
    for path in results.glob("*/result.json"):
        for stage, seconds in json.loads(path.read_text())["extra"]["stage_seconds"].items():
            stages[stage] = stages.get(stage, 0.0) + seconds
    return wall, stages


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--envs", nargs="+", default=["RiskyGridworld-v0", "RiskyPointMaze-v0"])
    parser.add_argument("--method", default="D-RLHF")
    parser.add_argument("--seeds", type=int, default=8, help="seeds of the population (0..S-1)")
    parser.add_argument("--preset", default="quick")
    parser.add_argument("--seed-by-seed", action="store_true", help="also time the seeds run one after another")
    parser.add_argument("--keep-datasets", action="store_true", help="use the current Minari root")
    args = parser.parse_args()
    scratch = Path(tempfile.mkdtemp(prefix="drlhf-population-cost-"))
    if not args.keep_datasets:
        os.environ["MINARI_DATASETS_PATH"] = str(scratch / "minari")
    import torch

    from drlhf_algos.benchmark.suite import ensure_dataset, suite_entry
    from drlhf_algos.cli import main as drlhf

    torch.set_num_threads(1)
    seeds = [str(s) for s in range(args.seeds)]
    for env in args.envs:
        ensure_dataset(suite_entry(env).dataset_id)
        base = ["bench", "--envs", env, "--methods", args.method, "--preset", args.preset]
        one, one_stages = _timed(drlhf, [*base, "--seeds", "0"], scratch / env / "one")
        many, many_stages = _timed(drlhf, [*base, "--seeds", *seeds], scratch / env / "population")
        print(
            f"{env} {args.method} ({args.preset}): 1 seed {one:.1f} s; {args.seeds} seeds as a population "
            f"{many:.1f} s = {many / one:.2f}x one seed (load average {os.getloadavg()[0]:.1f})",
            flush=True,
        )
        for name, stages in (("1 seed", one_stages), (f"{args.seeds} seeds", many_stages)):
            print(f"  {name:9s} " + ", ".join(f"{k} {v:.1f} s" for k, v in sorted(stages.items())))
        if args.seed_by_seed:
            apart, _ = _timed(drlhf, [*base, "--seeds", *seeds, "--seed-by-seed"], scratch / env / "apart")
            print(f"  {args.seeds} seeds one after another {apart:.1f} s = {apart / one:.2f}x one seed", flush=True)


if __name__ == "__main__":
    main()
