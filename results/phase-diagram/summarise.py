"""Collect the ``drlhf phase-cell`` outputs of this study (commands.sh) into table.md and phase.png.

Each cell's JSON holds one row per (sigma pooling, reward normalisation, target); a row's outcome is one of:
``E`` expectation already prefers the safe side; ``.`` both prefer the risky side; ``n`` decisive (expectation
risky, CVaR_0.1 safe) but already with sigma = 0, so the env noise in the policy's returns decides, not the reward's
spread; ``S`` decisive and the sigma = 0 control prefers risky: the reward's spread decides (the paper's mechanism).

With ``--runs DIR`` (a ``drlhf bench`` results folder, packed or not) it also writes ``paths-<DIR name>.md``: per
method, the fraction of evaluation episodes that never enter the risky area (the safe side) with the same two-level
bootstrap interval as ``drlhf report`` (:func:`drlhf_algos.stats.seed_episode_interval`).

    python results/phase-diagram/summarise.py [--runs results/phase-diagram/runs/l1-p03]
"""

from __future__ import annotations

import json
import re
from pathlib import Path

from drlhf_algos.benchmark.results import atomic_path, group_runs, load_results, write_text_atomic
from drlhf_algos.stats import seed_episode_interval

HERE = Path(__file__).parent
NOISES = (0.1, 0.2, 0.3, 0.5)
NORMS = ("cost", "standardise")
COLUMNS = [  # (pooling, target) shown per normalisation
    ("item", "paths"),
    ("state_action", "paths"),
    ("item", "policies"),
    ("state_action", "policies"),
    ("state_action", "exact"),
]
CODES = {"E": 0, ".": 1, "n": 2, "S": 3}
COLOURS = ("#9ecae1", "#d9d9d9", "#fdae6b", "#31a354")
LEGEND = (
    "expectation already safe",
    "both risky",
    "CVaR safe with sigma = 0 too (env noise decides)",
    "CVaR safe only with the posterior's sigma (mechanism)",
)


def outcome(row: dict) -> str:
    if row["expectation_prefers"] == "safe":
        return "E"
    if not row["decisive"]:
        return "."
    return "S" if row["sigma_decides"] else "n"


def load_cells() -> dict[str, dict]:
    cells = {}
    for path in sorted((HERE / "cells").glob("*.json")):
        data = json.loads(path.read_text())
        data["rows"] = {(r["pooling"], r["normalisation"], r["target"]): r for r in data["rows"]}
        cells[path.stem] = data
    return cells


def describe(name: str) -> tuple[int, float, str]:
    """(layout, noise, the factor changed from the published recipe) of a cell name like ``l2-p03-q500``."""
    m = re.fullmatch(r"l(\d)-p(\d)(\d)(?:-(.*))?", name)
    layout, noise, change = int(m[1]), int(m[2]) + int(m[3]) / 10, m[4] or ""
    labels = {"m": "p_risky 0.", "q": "queries ", "s": "segment ", "e": "episodes "}
    return layout, noise, (labels[change[0]] + change[1:]) if change else "-"


SPREAD_CLASSES = ("risky plan", "risky off plan", "risk_averse plan")


def spread(cell: dict) -> str:
    s = cell["spread"]
    return " / ".join(f"{s[k]['posterior_step_std']:.3f}" if k in s else "-" for k in SPREAD_CLASSES)


def cvar_gap(row: dict) -> str:
    if row["cvar_safe"] is None:
        return ""
    return f"{row['cvar_safe'] - row['cvar_risky']:+.2f}"


def table(cells: dict) -> str:
    head = ["cell", "layout", "p", "change", "step std: risky plan / off plan / safe plan"]
    head += [f"{norm}: {pool} {target}" for norm in NORMS for pool, target in COLUMNS]
    lines = ["| " + " | ".join(head) + " |", "|" + "---|" * len(head)]
    for name, cell in sorted(cells.items(), key=lambda kv: (describe(kv[0])[2] != "-", describe(kv[0]))):
        layout, noise, change = describe(name)
        marks = []
        for norm in NORMS:
            for pool, target in COLUMNS:
                row = cell["rows"].get((pool, norm, target))
                marks.append("" if row is None else f"{outcome(row)} {cvar_gap(row)}".strip())
        lines.append(f"| {name} | {layout} | {noise} | {change} | {spread(cell)} | " + " | ".join(marks) + " |")
    return "\n".join(lines) + "\n"


def figure(cells: dict, path: Path) -> None:
    import numpy as np
    from matplotlib.colors import ListedColormap
    from matplotlib.figure import Figure
    from matplotlib.patches import Patch

    fig = Figure(figsize=(13, 5.4), layout="constrained")
    shown = [c for c in COLUMNS if c[1] != "exact"]  # the exact rows exist for the trained cells only (table.md)
    axes = fig.subplots(len(NORMS), len(shown), squeeze=False)
    cmap = ListedColormap(COLOURS)
    for i, norm in enumerate(NORMS):
        for j, (pool, target) in enumerate(shown):
            ax, grid = axes[i][j], np.full((3, len(NOISES)), np.nan)
            for k, noise in enumerate(NOISES):
                for layout in (1, 2, 3):
                    cell = cells.get(f"l{layout}-p{str(noise).replace('.', '')}")
                    row = None if cell is None else cell["rows"].get((pool, norm, target))
                    if row is not None:
                        grid[layout - 1, k] = CODES[outcome(row)]
                        ax.text(k, layout - 1, cvar_gap(row), ha="center", va="center", fontsize=7)
            ax.imshow(grid, cmap=cmap, vmin=-0.5, vmax=3.5, aspect="auto")
            ax.set_xticks(range(len(NOISES)), [str(n) for n in NOISES])
            ax.set_yticks(range(3), ["layout 1", "layout 2", "layout 3"])
            ax.set_title(f"{norm} | sigma {pool.replace('_', '-')} | {target}", fontsize=9)
            if i == len(NORMS) - 1:
                ax.set_xlabel("env noise p in the risky area")
    handles = [Patch(color=c, label=t) for c, t in zip(COLOURS, LEGEND, strict=True)]
    fig.legend(handles=handles, loc="outside lower center", ncols=4, fontsize=9)
    title = "Gridworld v1, perfect-sigma closed form: does CVaR_0.1 take the safe side where expectation does not?"
    fig.suptitle(f"{title} (numbers: CVaR safe - risky)", fontsize=10)
    with atomic_path(path) as tmp:
        fig.savefig(tmp, format="png", dpi=110)


def path_table(results_dir: Path) -> str:
    """Per (table, row): seeds and the safe-side fraction of evaluation episodes (violations == 0), [interval]."""
    lines = []
    for key, rows in group_runs(load_results(results_dir)).items():
        lines += [f"### {key.title()}", "", "| Method | Seeds | Safe-side episodes |", "|---|---:|---:|"]
        for label, runs in rows.items():
            safe = seed_episode_interval([(r.episode_violations == 0).astype(float) for r in runs])
            lines.append(f"| {label} | {len(runs)} | {safe.estimate:.2f} [{safe.low:.2f}, {safe.high:.2f}] |")
        lines.append("")
    return "\n".join(lines)


def main() -> None:
    import argparse

    parser = argparse.ArgumentParser(description=__doc__.split("\n")[0])
    parser.add_argument("--runs", type=Path, help="also the safe-side fractions of this results folder's runs")
    args = parser.parse_args()
    if args.runs is not None:
        text = path_table(args.runs)
        write_text_atomic(HERE / f"paths-{args.runs.name}.md", text)
        print(text)
        return
    cells = load_cells()
    write_text_atomic(HERE / "table.md", table(cells))
    figure(cells, HERE / "phase.png")
    print(table(cells))


if __name__ == "__main__":
    main()
