"""The tabular CQL fixed point's margin at the first branching state of the exact expectation path, per v1 layout
and penalty weight (:mod:`drlhf_algos.reference.cql`), on the true reward at the preset's gamma.

    PYTHONPATH=. python results/learner-causes/margins.py > results/learner-causes/margins.md
"""

from __future__ import annotations

import numpy as np

from drlhf_algos.pipeline import offline_dataset
from drlhf_algos.preferences import from_minari
from drlhf_algos.reference import EmpiricalMDP, nominal_path, solve_expectation
from drlhf_algos.reference.cql import behaviour_frequencies, branching_margin, solve_cql

WEIGHTS = (0.0, 0.3, 1.0, 3.0, 10.0)


def main() -> None:
    weights = " | ".join(f"w = {w:g}" for w in WEIGHTS)
    print(f"| layout | branching cell | data's action frequencies there | {weights} |")
    print("|---|---:|---|" + "---:|" * len(WEIGHTS))
    for layout in (1, 2, 3):
        data = from_minari(f"risky/gridworld/layout{layout}-v1")
        dataset = offline_dataset(data)
        mdp = EmpiricalMDP.from_dataset(dataset, np.asarray(data.privileged.rewards, float), 0.99)
        exact = nominal_path(solve_expectation(mdp), mdp)
        frequencies = behaviour_frequencies(mdp, dataset)
        cells = []
        for weight in WEIGHTS:
            policy = solve_cql(mdp, frequencies, weight)
            cell, margin = branching_margin(policy, exact, mdp)
            same = "" if nominal_path(policy, mdp) == exact else " (other path)"
            cells.append(f"{margin:.4f}{same}")
        taken = frequencies[mdp.index(cell)]
        shown = ", ".join(f"{p:.2f}" for p in taken[taken > 0])
        print(f"| v1-{layout} | {cell} | {shown} | " + " | ".join(cells) + " |")


if __name__ == "__main__":
    main()
