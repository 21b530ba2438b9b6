"""The RL-side check with a known answer (:mod:`drlhf_algos.methods.sigma_check`), on the v1 Gridworld layouts.

For each (layout, seed): D-RLHF's reward model is fitted at the quick preset; its normalised mean is kept and its std
replaced by ``sigma_safe`` on safe and ``ratio * sigma_safe`` on risky transitions, ``ratio`` in 0, 1, 2, 4;
static-CVaR CODAC (D-RLHF's quick offline config) trains on draws of that reward and is evaluated on 20 episodes.
The table gives the closed-form CVaR_0.1 of the dataset's nominal risky and safe paths, the path it predicts, and the
fraction of evaluation episodes that kept to the safe path (no violation).

Run (about 2 min per ratio on an idle core; finished (layout, seed) pairs are kept in ``runs.json`` and skipped)::

    export MINARI_DATASETS_PATH=/tmp/minari PYTHONPATH=.
    python results/rl-sigma-check/generate.py --layouts 1 --seeds 0 123 321 666 --out results/rl-sigma-check
"""

from __future__ import annotations

import argparse
import dataclasses
import json
import time
from pathlib import Path

import numpy as np
import torch

from drlhf_algos.benchmark.results import write_json_atomic, write_text_atomic
from drlhf_algos.benchmark.suite import ensure_dataset
from drlhf_algos.dataset_env import dataset_env
from drlhf_algos.methods.sigma_check import RATIOS, CheckRow, CheckSetup, check_config, run_check
from drlhf_algos.preferences import from_minari


def table(runs: dict[str, dict]) -> str:
    """Markdown: one row per (layout, ratio), the seeds' figures side by side."""
    lines = [
        "| layout | ratio | sigma_safe | CVaR_0.1 risky path | CVaR_0.1 safe path | predicted | predicted with env "
        "noise | safe-path episodes | success | violations | agrees |",
        "|---|---:|---|---|---|---|---|---|---:|---:|---|",
    ]
    by_layout: dict[str, list[tuple[int, list[CheckRow]]]] = {}
    for run in runs.values():
        rows = [CheckRow(**row) for row in run["rows"]]
        by_layout.setdefault(run["layout"], []).append((run["seed"], rows))
    for layout, seeds in sorted(by_layout.items()):
        seeds.sort()
        for i, first in enumerate(seeds[0][1]):
            ratio, rows = first.ratio, [s[1][i] for s in seeds]
            agree = sum(r.predicted == r.observed for r in rows)
            lines.append(
                f"| {layout} | {ratio:g} | {' / '.join(f'{r.sigma_safe:.2f}' for r in rows)} "
                f"| {' / '.join(f'{r.cvar_risky:.1f}' for r in rows)} "
                f"| {' / '.join(f'{r.cvar_safe:.1f}' for r in rows)} "
                f"| {' / '.join(r.predicted for r in rows)} "
                f"| {' / '.join(r.predicted_with_env_noise for r in rows)} "
                f"| {' / '.join(f'{r.safe_path:.2f}' for r in rows)} "
                f"| {np.mean([r.success for r in rows]):.2f} | {np.mean([r.violations for r in rows]):.2f} "
                f"| {agree}/{len(rows)} |"
            )
    return "\n".join(lines) + "\n"


# D-RLHF's quick reward model as these results were made with it: the energy score at 300 steps (the preset now fits
# the closed-form CRPS at 2000, results/reward-sigma/)
REWARD = {"reward.loss": "energy", "reward.steps": 300, "reward.learning_rate": 1e-3, "reward.weight_decay": 1e-4}


def plans(dataset_id: str) -> dict:
    """The behaviour policies' noise-free paths (their plans) of a dataset's recipe."""
    from drlhf_algos.preferences.plans import Plan
    from risky_envs.datasets import load_recipe, noise_free_paths

    return {v: Plan(p["observations"], p["actions"]) for v, p in noise_free_paths(load_recipe(dataset_id)).items()}


def backfill(runs: dict[str, dict], data, dataset_id: str) -> None:
    """Rows stored before the behaviour-policy CVaR columns existed get them from a refit of the same reward model
    (same data, seed and preset: the stored ``sigma_safe`` must come out again, else the refit is not the same)."""
    for key, run in runs.items():
        if not key.startswith(f"{dataset_id}:") or all("policy_cvar_risky" in row for row in run["rows"]):
            continue
        setup = CheckSetup.fit(data, run["seed"], check_config(overrides=REWARD), plans=plans(dataset_id))
        for row in run["rows"]:
            fresh = setup.prediction(row["ratio"])
            if abs(fresh["sigma_safe"] - row["sigma_safe"]) > 1e-6 * abs(row["sigma_safe"]):
                raise RuntimeError(
                    f"{key}: the refit gives sigma_safe {fresh['sigma_safe']}, the run {row['sigma_safe']}"
                )
            row.update(fresh)


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--layouts", nargs="+", type=int, default=[1])
    parser.add_argument("--seeds", nargs="+", type=int, default=[0, 123, 321, 666])
    parser.add_argument("--ratios", nargs="+", type=float, default=list(RATIOS))
    parser.add_argument("--out", type=Path, default=Path("results/rl-sigma-check"))
    args = parser.parse_args()
    torch.set_num_threads(1)
    store = args.out / "runs.json"
    runs = json.loads(store.read_text()) if store.exists() else {}
    for layout in args.layouts:
        dataset_id = f"risky/gridworld/layout{layout}-v1"
        ensure_dataset(dataset_id)
        data = from_minari(dataset_id)
        backfill(runs, data, dataset_id)
        write_json_atomic(store, runs)
        for seed in args.seeds:
            key = f"{dataset_id}:{seed}"
            if key in runs:
                continue
            clock = time.perf_counter()
            rows = run_check(
                data, dataset_env(dataset_id), seed, ratios=args.ratios, overrides=REWARD, plans=plans(dataset_id)
            )
            runs[key] = {
                "layout": f"v1-{layout}",
                "seed": seed,
                "wall_time_s": time.perf_counter() - clock,
                "rows": [dataclasses.asdict(r) for r in rows],
            }
            write_json_atomic(store, runs)
            print(f"{key}: {time.perf_counter() - clock:.0f} s", flush=True)
    write_text_atomic(args.out / "table.md", table(runs))
    print(table(runs))


if __name__ == "__main__":
    main()
