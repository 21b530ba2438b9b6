"""The reward maps of Figures 2 and 6 in numbers: each run's learned reward on risky against safe cells.

For every run of a results folder that learned a reward on a grid env (``extra["reward_map"]``: per cell the mean
of ``mu_t`` and the model's own spread ``sqrt(mean sigma_t^2)`` over the dataset's transitions from that cell,
:func:`drlhf_algos.methods.rollouts.reward_map`), it averages both over the risky cells (``x`` in the map's rows)
and over the other visited cells, after the run's own reward normalisation (so seeds share one scale: a cost
per step, 0 at the best transition, one unit the per-step spread of the mean). The paper's claim (Figures 2 and 6)
is that D-RLHF's mean **and** std are higher on the risky cells. Printed as a Markdown table per method and
layout, seeds side by side; ``--out FILE`` also writes it.

    python results/table1-gridworld-v1/reward_regions.py results/table1-gridworld-v1 \\
        --out results/table1-gridworld-v1/reward_regions.md
"""

from __future__ import annotations

import argparse
from collections import defaultdict
from pathlib import Path

import numpy as np

from drlhf_algos.benchmark.results import load_results, write_text_atomic

METHOD_ORDER = ("RLHF", "E-RLHF", "CQL-HF", "CODAC-HF", "D-RLHF-Uniform", "D-RLHF-Neutral", "D-RLHF")


def regions(extra: dict) -> dict | None:
    """Mean of the cell means and of the cell stds over risky and over safe visited cells (normalised scale)."""
    cells, geometry = extra.get("reward_map"), extra.get("geometry")
    if not cells or not geometry or geometry.get("kind") != "grid":
        return None
    rows, n_cols = geometry["rows"], geometry["n_cols"]
    norm = extra.get("reward_normalisation") or {"offset": 0.0, "scale": 1.0}
    risky = np.array([rows[s // n_cols][s % n_cols] == "x" for s in cells["state"]])
    mean = (np.asarray(cells["mean"]) - norm["offset"]) / norm["scale"]
    std = np.asarray(cells["std"]) / norm["scale"]
    return {
        "mean_risky": float(mean[risky].mean()),
        "mean_safe": float(mean[~risky].mean()),
        "std_risky": float(std[risky].mean()),
        "std_safe": float(std[~risky].mean()),
    }


def table(folder: Path) -> str:
    found: dict[tuple[str, str], list[tuple[int, dict]]] = defaultdict(list)
    for record in load_results(folder):  # its run folders or its packed runs.jsonl.xz
        stats = regions(record.extra)
        if stats is not None:
            found[(record.dataset_id, record.method)].append((record.seed, stats))
    lines = [
        "| dataset | method | seeds | mean risky − safe per seed | std risky / safe per seed | "
        "seeds with both higher on risky |",
        "|---|---|---:|---|---|---:|",
    ]
    order = {m: i for i, m in enumerate(METHOD_ORDER)}
    for (dataset, method), runs in sorted(found.items(), key=lambda kv: (kv[0][0], order.get(kv[0][1], 99))):
        runs.sort(key=lambda r: r[0])
        gaps = [s["mean_risky"] - s["mean_safe"] for _, s in runs]
        ratios = [s["std_risky"] / s["std_safe"] if s["std_safe"] > 0 else None for _, s in runs]
        both = sum(g > 0 and r is not None and r > 1 for g, r in zip(gaps, ratios, strict=True))
        shown = " / ".join("—" if r is None else f"{r:.2f}" for r in ratios)  # — : a point model (no std)
        lines.append(
            f"| {dataset} | {method} | {len(runs)} | {' / '.join(f'{g:+.2f}' for g in gaps)} "
            f"| {shown} | {both}/{len(runs)} |"
        )
    return "\n".join(lines) + "\n"


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("folder", type=Path)
    parser.add_argument("--out", type=Path)
    args = parser.parse_args()
    text = table(args.folder)
    if args.out:
        write_text_atomic(args.out, text)
    print(text)


if __name__ == "__main__":
    main()
