"""An exact reference for discrete datasets: the optimal policy of each objective on the dataset's empirical MDP.

For the reward a learner trains on (true, learned mean, or Gaussian with per-transition std), :func:`solve` gives
the policy the objective prescribes (expectation by value iteration; dynamic CVaR as CODAC's greedy target on a fine
categorical support; static CVaR by dynamic programming over the threshold-augmented state, Bäuerle & Ott), and
:mod:`.paths` the path it takes from the start and whether a recorded path is one it can take; :mod:`.cql` the
values discrete CQL converges to, penalty included. It reads only the dataset
(:class:`~drlhf_algos.offline.OfflineDataset`), never an env.
"""

from __future__ import annotations

from .cql import behaviour_frequencies, branching_margin, solve_cql
from .mdp import EmpiricalMDP, state_labels
from .objectives import solve_dynamic_cvar, solve_expectation
from .paths import follows, nominal_path, path_distribution
from .static_cvar import solve_static_cvar

OBJECTIVES = ("expectation", "cvar", "static_cvar")


def solve(mdp: EmpiricalMDP, objective: str, alpha: float = 0.1):
    """The optimal policy of ``objective`` (one of :data:`OBJECTIVES`; CQL's ``q`` is ``expectation``)."""
    if objective in ("q", "expectation"):
        return solve_expectation(mdp)
    if objective == "cvar":
        return solve_dynamic_cvar(mdp, alpha)
    if objective == "static_cvar":
        return solve_static_cvar(mdp, alpha)
    raise ValueError(f"objective must be one of {list(OBJECTIVES)}, got {objective!r}")


__all__ = [
    "OBJECTIVES",
    "EmpiricalMDP",
    "behaviour_frequencies",
    "branching_margin",
    "follows",
    "nominal_path",
    "path_distribution",
    "solve",
    "solve_cql",
    "solve_dynamic_cvar",
    "solve_expectation",
    "solve_static_cvar",
    "state_labels",
]
