"""Per v1 layout and learner setting: how many Oracle seeds took the expectation's exact path, and whether their
learning curves kept one path over the last three checkpoints; with ``--policies``, the learner's values at the
branching cell beside the exact ones (from the runs' saved ``policy.pt``, which the packed runs do not keep).

    cd results/learner-causes && PYTHONPATH=../.. python summarise.py runs > table.md
"""

from __future__ import annotations

import argparse
from collections import defaultdict
from pathlib import Path

import numpy as np
import torch

from drlhf_algos.benchmark.results import load_results

FOLLOWS = 0.9
"""A seed follows where at least this fraction of its recorded paths followed the exact path."""


def _same_path_at_the_end(curve: dict) -> bool:
    """The last three checkpoints' greedy episodes all entered the risky area, or none did."""
    touched = [v > 0 for v in curve["violations_mean"][-3:]]
    return len(touched) == 3 and len(set(touched)) == 1


def _branch_values(record, policy_root: Path) -> str:
    """A CQL run's two highest min-over-critics values at the exact path's first cell (its policy.pt), and the exact
    optimum's value there."""
    from drlhf_algos.offline.policies import load_policy

    found = list(policy_root.glob(f"**/{record.path.parent.name}/policy.pt")) if policy_root else []
    if not found or record.config.get("offline", {}).get("class") != "CQLConfig":
        return ""
    op = record.extra["objective_path"]
    n_cols = int(record.extra["geometry"]["n_cols"])
    x, y = op["prescribed_path"][0]
    policy = load_policy(found[0])
    obs = torch.zeros(1, policy.obs_dim)
    obs[0, int(y) * n_cols + int(x)] = 1.0
    with torch.no_grad():
        q = policy.critic(obs).amin(0)[0].numpy()
    return " / ".join(f"{v:.2f}" for v in np.sort(q)[::-1][:2]) + f" (exact {op['value']:.2f})"


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("results", type=Path)
    parser.add_argument("--policies", type=Path, default=None, help="folder holding the runs with their policy.pt")
    args = parser.parse_args()
    groups = defaultdict(list)
    for record in load_results(args.results):
        groups[(record.dataset_id, record.row_label)].append(record)
    print("| dataset | setting | seeds following (>= 0.9 of paths) | mean fraction | same path, last 3 checkpoints |")
    print("|---|---|---:|---:|---:|")
    for (dataset, label), records in sorted(groups.items()):
        fractions = [r.extra["objective_path"]["followed_fraction"] for r in records]
        flat = sum(_same_path_at_the_end(r.extra["curve"]) for r in records)
        n = len(records)
        print(
            f"| {dataset} | {label} | {sum(f >= FOLLOWS for f in fractions)}/{n} | {np.mean(fractions):.2f} "
            f"| {flat}/{n} |"
        )
    if args.policies is not None:
        print("\nCQL's two top values at the branching cell (seed: values; exact: the optimum's value there):\n")
        for (dataset, label), records in sorted(groups.items()):
            cells = [f"{r.seed}: {_branch_values(r, args.policies)}" for r in sorted(records, key=lambda r: r.seed)]
            print(f"- {dataset}, {label}: " + "; ".join(cells))


if __name__ == "__main__":
    main()
