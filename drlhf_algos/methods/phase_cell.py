"""One cell of the mechanism's phase diagram: on one discrete dataset, does CVaR_alpha prefer the safe path where
expectation prefers the risky one, given a reward whose spread is exactly the posterior's (the perfect-sigma case)?

The posterior is the data's own: perturb-and-MAP draws of every MAP item's return under the uniform Beta prior
(:func:`~drlhf_algos.reward.diagnostics.posterior_draws`, what ``drlhf diagnose`` measures). From it:

- **spread**: the posterior's std per item class (:func:`~drlhf_algos.reward.classes.item_classes`: each policy's
  items on and off its plan, items with and without a risky step), per segment and per step;
- **per-step mean**: the tabular reward ``mu(s, a)`` whose segment sums best fit the items' posterior means (least
  squares, minimum norm: what a reward model r(s, a) can represent at best);
- **per-step std**, zero (the control) or pooled two ways: ``"item"``, each transition gets the per-step variance
  ``var_item / steps`` of the items of the segments that cover it (averaged over them), so the risky plan's items
  keep their own (narrow) posterior; ``"state_action"``, that variance averaged over every transition with the same
  (state, action), what a model sigma(s, a) can represent (the nominal path's cells then share the noisy detours'
  width);
- for each reward normalisation the pipeline offers (:data:`~drlhf_algos.offline.normalise.NORMALISATIONS`, fitted
  on the per-step means as the pipeline fits it) the expectation and CVaR_alpha of the discounted return, for the
  two behaviour policies' noise-free paths (``"paths"``: Gaussian in closed form, steps independent) and for each
  policy's whole return distribution (``"policies"``: an episode of that policy drawn uniformly, noisy detours
  included, then Gaussian rewards along it; :func:`~drlhf_algos.methods.sigma_check.policy_cvar`).

With ``exact``, rows of target ``"exact"`` add the side of the path the exact optimum takes on the dataset's
empirical MDP (:mod:`drlhf_algos.reference`: expectation by value iteration, static CVaR by dynamic programming
over the threshold, what D-RLHF's learner optimises), for sigma zero and pooled per state-action (the MDP holds one
reward distribution per outcome, so per-item pooling has no exact counterpart) under the ``cost`` and
``standardise`` normalisations; a path is risky where it enters a state some costly transition starts from.

A row is **decisive** where expectation prefers the risky side and CVaR_alpha the safe one: there a risk-averse
learner given this reward should take the safe path and a risk-neutral one should not. ``sigma_decides`` marks the
decisive rows whose sigma = 0 control (same normalisation and target) still prefers the risky side: there the
reward's spread, not the env noise in the policies' returns, is what turns CVaR to the safe side. Costs are read
for the item classes and the exact rows' risky states only (an oracle's view, for evaluation).
"""

from __future__ import annotations

import dataclasses

import numpy as np

from drlhf_algos.methods.sigma_check import gaussian_cvar, policy_cvar, reference_paths
from drlhf_algos.offline.data import OfflineDataset
from drlhf_algos.offline.normalise import NORMALISATIONS, fit_normaliser
from drlhf_algos.preferences import PreferenceData
from drlhf_algos.reference import EmpiricalMDP, nominal_path, solve, state_labels
from drlhf_algos.reward.classes import _first_members, class_table, item_classes
from drlhf_algos.reward.diagnostics import posterior_draws
from drlhf_algos.reward.items import map_items

__all__ = ["POOLINGS", "CellReport", "cell_rows", "exact_rows", "phase_cell", "step_moments"]

POOLINGS = ("zero", "item", "state_action")
"""How the per-step std is set: ``"zero"`` (sigma = 0, the control: what the transitions alone give a CVaR learner,
CODAC-HF's view), or the posterior's variance pooled per ``"item"`` or per ``"state_action"``."""
SIDES = {"risky": "risky", "safe": "risk_averse"}  # side of the comparison -> behaviour-policy variant


def _segment_spans(data: PreferenceData) -> tuple[np.ndarray, np.ndarray]:
    """Flat ``[begin, stop)`` of every unique segment's real steps."""
    seg = data.segments
    begin = data.episode_offsets[seg.episodes] + seg.starts
    return begin, np.minimum(begin + data.segment_length, data.episode_offsets[seg.episodes + 1])


def _state_action_keys(data: PreferenceData) -> tuple[np.ndarray, int]:
    """(N,) index of each transition's (observation, action) among the distinct ones, and their number."""
    rows = np.concatenate([data.observations.reshape(data.num_transitions, -1), data.actions.reshape(-1, 1)], 1)
    _, keys = np.unique(rows, axis=0, return_inverse=True)
    keys = keys.reshape(-1)
    return keys, int(keys.max()) + 1


def step_moments(
    data: PreferenceData, index: np.ndarray, n: int, item_mean: np.ndarray, item_var: np.ndarray
) -> tuple[np.ndarray, dict[str, np.ndarray]]:
    """Per-step reward mean (N,) and std (N,) for each of :data:`POOLINGS`, from the items' return posterior
    mean and variance (n,); ``index`` maps each unique segment to its item (:func:`map_items`)."""
    begin, stop = _segment_spans(data)
    keys, num_keys = _state_action_keys(data)
    first = _first_members(index, n)
    design = np.zeros((n, num_keys))
    for item, s in enumerate(first.tolist()):
        np.add.at(design[item], keys[begin[s] : stop[s]], 1.0)
    coef = np.linalg.lstsq(design, item_mean, rcond=None)[0]
    steps = (stop - begin).astype(np.float64)
    total = np.zeros(data.num_transitions)
    cover = np.zeros(data.num_transitions)
    for s, (b, e) in enumerate(zip(begin.tolist(), stop.tolist(), strict=True)):
        total[b:e] += item_var[index[s]] / steps[s]
        cover[b:e] += 1.0
    covered = cover > 0
    per_item = np.divide(total, cover, out=np.zeros_like(total), where=covered)
    by_key = np.bincount(keys[covered], per_item[covered], num_keys)
    counts = np.bincount(keys[covered], minlength=num_keys)
    fallback = per_item[covered].mean()  # a (state, action) no segment covers: the average per-step variance
    pooled = np.divide(by_key, counts, out=np.full(num_keys, fallback), where=counts > 0)[keys]
    per_item = np.where(covered, per_item, pooled)
    zero = np.zeros(data.num_transitions)
    return coef[keys], {"zero": zero, "item": np.sqrt(per_item), "state_action": np.sqrt(pooled)}


def _discounted(values: np.ndarray, indices: np.ndarray, gamma: float, power: int = 1) -> float:
    return float(np.sum(gamma ** (power * np.arange(len(indices))) * values[indices]))


def _row(values: dict[str, tuple[float, float]]) -> dict:
    """Expectation and CVaR per side, which side each prefers, and whether the pair is decisive."""
    row = {f"{k}_{side}": v[i] for side, v in values.items() for i, k in enumerate(("expectation", "cvar"))}
    row["expectation_prefers"] = "risky" if row["expectation_risky"] > row["expectation_safe"] else "safe"
    row["cvar_prefers"] = "risky" if row["cvar_risky"] > row["cvar_safe"] else "safe"
    row["decisive"] = row["expectation_prefers"] == "risky" and row["cvar_prefers"] == "safe"
    return row


def cell_rows(
    data: PreferenceData,
    mean: np.ndarray,
    stds: dict[str, np.ndarray],
    paths: dict[str, np.ndarray],
    policy_episodes: dict[str, np.ndarray],
    gamma: float,
    alpha: float,
) -> list[dict]:
    """One row per (pooling, normalisation, target): expectation and CVaR_alpha of the risky and safe side, and
    ``sigma_decides`` where ``stds`` has a ``"zero"`` control (module docstring).

    ``paths`` and ``policy_episodes`` map ``"risky"``/``"safe"`` to a path's flat transition indices and to a
    policy's episode positions."""
    rows = []
    for pooling, std in stds.items():
        for mode in NORMALISATIONS:
            norm = fit_normaliser(mean, mode)
            mu, sigma = norm(mean), std / norm.scale
            path_values, policy_values = {}, {}
            for side, idx in paths.items():
                m, s = _discounted(mu, idx, gamma), np.sqrt(_discounted(sigma**2, idx, gamma, power=2))
                path_values[side] = (m, gaussian_cvar(m, s, alpha))
            for side, episodes in policy_episodes.items():
                offsets = data.episode_offsets
                means = [_discounted(mu, np.arange(offsets[e], offsets[e + 1]), gamma) for e in episodes]
                policy_values[side] = (float(np.mean(means)), policy_cvar(data, mu, sigma, episodes, gamma, alpha))
            for target, values in (("paths", path_values), ("policies", policy_values)):
                rows.append({"pooling": pooling, "normalisation": mode, "target": target, **_row(values)})
    return _mark_sigma(rows)


EXACT_POOLINGS = ("zero", "state_action")
EXACT_NORMALISATIONS = ("cost", "standardise")


def _exact_side(dataset: OfflineDataset, mean, std, risky_labels: set, objective: str, gamma, alpha) -> str:
    mdp = EmpiricalMDP.from_dataset(dataset, mean, gamma, reward_std=std)
    path = nominal_path(solve(mdp, objective, alpha), mdp)
    return "risky" if risky_labels.intersection(path) else "safe"


def exact_rows(data: PreferenceData, mean, stds: dict[str, np.ndarray], gamma: float, alpha: float) -> list[dict]:
    """Rows of target ``"exact"``: the side of the exact optimum's nominal path (module docstring)."""
    if data.privileged is None or data.privileged.costs is None:
        raise ValueError("phase_cell: the exact rows need the dataset's true costs (privileged.costs)")
    from drlhf_algos.pipeline import offline_dataset

    dataset = offline_dataset(data)
    risky_labels = set(state_labels(data.observations)[data.privileged.costs > 0].tolist())
    rows = []
    for mode in EXACT_NORMALISATIONS:
        norm = fit_normaliser(mean, mode)
        neutral = _exact_side(dataset, norm(mean), None, risky_labels, "expectation", gamma, alpha)
        for pooling in EXACT_POOLINGS:
            averse = _exact_side(
                dataset, norm(mean), stds[pooling] / norm.scale, risky_labels, "static_cvar", gamma, alpha
            )
            values = dict.fromkeys(("expectation_risky", "cvar_risky", "expectation_safe", "cvar_safe"))
            decisive = neutral == "risky" and averse == "safe"
            rows.append(
                {"pooling": pooling, "normalisation": mode, "target": "exact", **values, "expectation_prefers": neutral}
                | {"cvar_prefers": averse, "decisive": decisive}
            )
    return rows


def _mark_sigma(rows: list[dict]) -> list[dict]:
    """``sigma_decides``: decisive where the sigma = 0 row of the same normalisation and target prefers risky."""
    control = {(r["normalisation"], r["target"]): r["cvar_prefers"] for r in rows if r["pooling"] == "zero"}
    for r in rows:
        r["sigma_decides"] = r["decisive"] and control.get((r["normalisation"], r["target"])) == "risky"
    return rows


@dataclasses.dataclass(frozen=True)
class CellReport:
    """The closed-form answer of one dataset: the posterior's spread per item class and the rows of
    :func:`cell_rows`."""

    spread: dict  # class name -> {"items", "posterior_std", "posterior_step_std"}
    rows: list[dict]

    def summary(self) -> dict:
        """JSON-plain: the spread, the rows, and the (pooling, normalisation, target) triples that are decisive and
        those where sigma decides."""
        names = {
            flag: [f"{r['pooling']}/{r['normalisation']}/{r['target']}" for r in self.rows if r[flag]]
            for flag in ("decisive", "sigma_decides")
        }
        return {"spread": self.spread, "rows": self.rows, **names}


def phase_cell(
    data: PreferenceData,
    plans: dict,
    episode_policies: np.ndarray,
    gamma: float = 0.99,
    alpha: float = 0.1,
    draws: int = 32,
    seed: int = 0,
    exact: bool = False,
) -> CellReport:
    """The :class:`CellReport` of a discrete dataset; ``plans``: variant -> noise-free path
        (:func:`~drlhf_algos.preferences.plans.load_plans`), ``episode_policies`` (E,): each episode's variant
        (:func:`~drlhf_algos.reward.classes.policies_from_metadata`); ``exact`` adds the exact optimum's rows (a minute
    or so of dynamic programming on a Gridworld)."""
    if data.num_actions is None:
        raise ValueError("phase_cell: needs discrete actions (a tabular reward per state and action)")
    if episode_policies is None:
        raise ValueError("phase_cell: the dataset records no behaviour policy per episode (behaviour_policies)")
    index, n = map_items(data, "content")
    draws_ = posterior_draws(data, index, n, draws, seed)
    mean, stds = step_moments(data, index, n, draws_.mean(0), draws_.var(0))
    paths = reference_paths(data, plans)
    policy_episodes = {}
    for side, variant in SIDES.items():
        policy_episodes[side] = np.flatnonzero(np.asarray(episode_policies) == variant)
        if policy_episodes[side].size == 0:
            raise ValueError(f"phase_cell: no episode of the {variant!r} behaviour policy")
    classes, _ = item_classes(data, index, n, episode_policies, plans)
    spread = class_table(data, index, n, classes, draws_.std(0))
    rows = cell_rows(data, mean, stds, paths, policy_episodes, gamma, alpha)
    if exact:
        rows += _mark_sigma(exact_rows(data, mean, stds, gamma, alpha))
    return CellReport(spread, rows)
