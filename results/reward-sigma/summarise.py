"""Collect the ``drlhf diagnose`` outputs of this study (commands.sh) into summary.json, table.md and convergence.png.

Reads each run's ``diagnostic.json`` (written by ``drlhf diagnose ... --out DIR``) and keeps the figures the issue
asks for: Spearman(posterior std, model std) over items, each class's mean segment std (model against posterior),
and the per-step model std on risky against safe transitions. "Posterior" is the one the model was trained to (under
D-RLHF's learned Beta prior, ``prior_posterior_std``); the uniform-prior posterior (the data alone) is kept beside it.

    python results/reward-sigma/summarise.py RUNS_DIR --out results/reward-sigma
"""

from __future__ import annotations

import argparse
import json
from pathlib import Path

from drlhf_algos.benchmark.results import atomic_path, write_json_atomic, write_text_atomic

POLICY_CLASSES = ("risk_averse plan", "risk_averse", "risky plan", "risky off plan", "risky")


def run_row(path: Path) -> dict:
    """The compact figures of one diagnostic.json."""
    d = json.loads(path.read_text())
    c, regions, classes = d["correlations"], d["regions"], d["classes"]
    row = {
        "spearman_trained_posterior": c.get("model_std~prior_posterior_std"),
        "spearman_uniform_posterior": c["posterior_std~model_std"],
        "spearman_posteriors": c.get("posterior_std~prior_posterior_std"),
        "model_step_std_risky": regions["risky"]["reward_std"],
        "model_step_std_safe": regions["safe"]["reward_std"],
        "classes": {
            k: {f: v.get(f) for f in ("items", "model_std", "prior_posterior_std", "posterior_std")}
            for k, v in classes.items()
        },
    }
    row["model_step_ratio"] = row["model_step_std_risky"] / row["model_step_std_safe"]
    risky, safe = classes["risky region"], classes["safe region"]
    row["posterior_region_ratio"] = risky["prior_posterior_std"] / safe["prior_posterior_std"]
    errors = {k: v["model_std"] / v["prior_posterior_std"] - 1 for k, v in classes.items() if k in POLICY_CLASSES}
    row["worst_class_error"] = max(errors.values(), key=abs)
    return row


def checks(row: dict) -> dict:
    """The Must-show thresholds, unchanged: Spearman >= 0.7, every class within 20%, ratio >= 1.3 where due."""
    return {
        "spearman>=0.7": row["spearman_trained_posterior"] >= 0.7,
        "classes within 20%": abs(row["worst_class_error"]) <= 0.2,
        "risky/safe >= 1.3 where the posterior's is": row["posterior_region_ratio"] < 1.3
        or row["model_step_ratio"] >= 1.3,
    }


def _fmt_classes(row: dict) -> str:
    parts = []
    for name in POLICY_CLASSES:
        v = row["classes"].get(name)
        if v:
            parts.append(f"{name} {v['model_std']:.3f}/{v['prior_posterior_std']:.3f}")
    return "; ".join(parts)


def table(rows: dict) -> str:
    lines = [
        "| run | Spearman (trained posterior) | Spearman (uniform posterior) | class std model/posterior | worst class "
        "| per-step risky/safe (model) | posterior risky/safe | checks |",
        "|---|---:|---:|---|---:|---:|---:|---|",
    ]
    for name, row in rows.items():
        ok = checks(row)
        lines.append(
            f"| {name} | {row['spearman_trained_posterior']:.2f} | {row['spearman_uniform_posterior']:.2f} "
            f"| {_fmt_classes(row)} | {row['worst_class_error']:+.0%} | {row['model_step_ratio']:.2f} "
            f"| {row['posterior_region_ratio']:.2f} | {' '.join('✓' if v else '✗' for v in ok.values())} |"
        )
    return "\n".join(lines) + "\n"


def convergence_figure(curve: dict, out: Path) -> None:
    """Spearman, worst class error and the per-step ratio against reward-model steps, one line per dataset."""
    from matplotlib.figure import Figure

    fig = Figure(figsize=(12, 3.4), layout="constrained")
    axes = fig.subplots(1, 3)
    for dataset, by_steps in curve.items():
        steps = sorted(by_steps, key=int)
        x = [int(s) for s in steps]
        axes[0].plot(x, [by_steps[s]["spearman_trained_posterior"] for s in steps], "o-", label=dataset)
        axes[1].plot(x, [abs(by_steps[s]["worst_class_error"]) for s in steps], "o-", label=dataset)
        axes[2].plot(x, [by_steps[s]["model_step_ratio"] for s in steps], "o-", label=dataset)
    for ax, (title, line) in zip(
        axes,
        (("Spearman(posterior, model std)", 0.7), ("worst |class error|", 0.2), ("per-step std risky/safe", 1.3)),
        strict=True,
    ):
        ax.axhline(line, color="grey", ls="--", lw=0.8)
        ax.set(xscale="log", xlabel="reward-model steps", title=title)
        ax.minorticks_off()
        ax.set_xticks([250, 500, 1000, 2000], ["250", "500", "1000", "2000"])
    axes[0].legend(fontsize=7)
    with atomic_path(out) as tmp:
        fig.savefig(tmp, format="png", dpi=110)


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("runs", type=Path, help="folder with curve/, final/ and energy/ run folders (commands.sh)")
    parser.add_argument("--out", type=Path, default=Path("results/reward-sigma"))
    args = parser.parse_args()
    summary = {"curve": {}, "final": {}, "energy": {}}
    for path in sorted((args.runs / "curve").glob("*/diagnostic.json")):
        dataset, _, steps = path.parent.name.rpartition("-")
        summary["curve"].setdefault(dataset, {})[steps] = run_row(path)
    for part in ("final", "energy"):
        for path in sorted((args.runs / part).glob("*/diagnostic.json")):
            summary[part][path.parent.name] = run_row(path)
    for dataset, by_steps in summary["curve"].items():  # the curve's 2000-step runs are the held-out finals
        if "2000" in by_steps:
            summary["final"][dataset] = by_steps["2000"]
    write_json_atomic(args.out / "summary.json", summary)
    curve_rows = {
        f"{d} @ {s}": r for d, b in summary["curve"].items() for s, r in sorted(b.items(), key=lambda x: int(x[0]))
    }
    text = "## Convergence (held-out data)\n\n" + table(curve_rows) + "\n## Final budget (2000 steps)\n\n"
    text += table(dict(sorted(summary["final"].items())))
    if summary["energy"]:
        text += "\n## The paper's energy score at the old quick budget (300 steps)\n\n" + table(summary["energy"])
    write_text_atomic(args.out / "table.md", text)
    convergence_figure(summary["curve"], args.out / "convergence.png")
    print(text)


if __name__ == "__main__":
    main()
