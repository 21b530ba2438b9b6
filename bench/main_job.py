"""End-to-end wall time of the README's main job (``drlhf bench --workers 2``) and the share of each stage.

Runs the main job into a fresh results folder (and a fresh Minari root unless ``--keep-datasets``), then reads the
per-run stage times the methods record. Stage shares are of the summed worker time; the last line is the ratio of
worker time to wall time (the parallel speed-up of the local backend).

    python bench/main_job.py [--workers 2] [--seeds 0 1 2 3 4 5 6 7] [--seed-by-seed] [--keep-datasets]

``--seeds``: every method with these seeds (default: the main job's one seed), a population per method;
``--seed-by-seed`` runs the seeds one after another instead.
"""

from __future__ import annotations

import argparse
import json
import os
import tempfile
import time
from pathlib import Path


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--workers", type=int, default=2)
    parser.add_argument("--seeds", nargs="+", default=None, help="seeds of every method (default: the main job's)")
    parser.add_argument("--seed-by-seed", action="store_true", help="run the seeds one after another")
    parser.add_argument("--keep-datasets", action="store_true", help="use the current Minari root")
    args = parser.parse_args()
    scratch = Path(tempfile.mkdtemp(prefix="drlhf-main-job-"))
    if not args.keep_datasets:
        os.environ["MINARI_DATASETS_PATH"] = str(scratch / "minari")
    from drlhf_algos.cli import main as drlhf

    start = time.perf_counter()
    argv = ["bench", "--workers", str(args.workers), "--results", str(scratch / "runs"), "--quiet"]
    argv += [] if args.seeds is None else ["--seeds", *args.seeds]
    argv += ["--seed-by-seed"] if args.seed_by_seed else []
    code = drlhf(argv)
    wall = time.perf_counter() - start
    if code != 0:
        raise SystemExit(f"main job failed with exit code {code}")
    results = [json.loads(p.read_text()) for p in (scratch / "runs").glob("*/result.json")]
    stages: dict[str, float] = {}
    for result in results:
        for stage, seconds in result["extra"]["stage_seconds"].items():
            stages[stage] = stages.get(stage, 0.0) + seconds
    runs = sum(r["wall_time_s"] for r in results)
    print(f"main job: {len(results)} runs, wall {wall:.1f} s with {args.workers} workers")
    for stage, seconds in sorted(stages.items(), key=lambda kv: -kv[1]):
        print(f"  {stage:<14} {seconds:7.1f} s  {seconds / runs:6.1%} of run time")
    other = runs - sum(stages.values())
    print(f"  {'other':<14} {other:7.1f} s  {other / runs:6.1%} of run time (loading data, building learners)")
    print(f"  outside runs   {max(wall - runs / args.workers, 0.0):7.1f} s  (dataset build, process start, report)")
    print(f"worker time / wall time: {runs / wall:.2f}")


if __name__ == "__main__":
    main()
