"""``drlhf objective-paths``: how often each Gridworld run of a results folder took its objective's prescribed path.

A run that recorded ``extra["objective_path"]`` is read as it is. For an older run the record is computed here,
without training, from its dataset (which must be installed) and what its ``result.json`` holds: the Oracles' true
rewards exactly; for methods with a reward model, the run's reward map (per state: the mean of the per-step means
over the transitions from it, and the model's spread there, normalised with the run's recorded normalisation),
which stands in for the per-transition rewards the learner saw. That approximation is named in the ``reward``
column ("reward map").
"""

from __future__ import annotations

import csv
import hashlib
import io
import json
import sys
import types
from collections import defaultdict
from pathlib import Path

import numpy as np

from drlhf_algos._atomic import write_text_atomic
from drlhf_algos.benchmark.results import ResultsError, RunRecord, load_results
from drlhf_algos.methods.objective_path import cell_positions, objective_path, prescribed_policy
from drlhf_algos.reference import state_labels


def _dataset(dataset_id: str):
    from drlhf_algos.pipeline import offline_dataset
    from drlhf_algos.preferences import from_minari

    data = from_minari(dataset_id)
    return data, offline_dataset(data)


def run_rewards(record: RunRecord, config: dict, data) -> tuple[np.ndarray, np.ndarray, str]:
    """(mean, std, name) per transition of the reward the run's learner trained on, from its ``result.json``
    (``config``: its resolved config) and its dataset ``data``; see the module docstring."""
    if config.get("reward") is None:
        if data.privileged is None or data.privileged.rewards is None:
            raise ResultsError(f"{record.path}: an Oracle run, but {record.dataset_id} records no true rewards")
        return np.asarray(data.privileged.rewards, float), np.zeros(data.num_transitions), "true"
    found, norm = record.extra.get("reward_map"), record.extra.get("reward_normalisation")
    if not found or not norm:
        raise ResultsError(f"{record.path}: fields 'extra.reward_map' and 'extra.reward_normalisation' are needed")
    by_state = {s: (m, sd) for s, m, sd in zip(found["state"], found["mean"], found["std"], strict=True)}
    states = state_labels(data.observations)
    mean = (np.array([by_state[s][0] for s in states]) - norm["offset"]) / norm["scale"]
    if config.get("sample_rewards"):
        return mean, np.array([by_state[s][1] for s in states]) / norm["scale"], "reward map, Gaussian"
    return mean, np.zeros_like(mean), "reward map, mean"


def _touches_risky(path, geometry) -> bool:
    boxes = [r["box"] for r in geometry.get("risky", []) if "box" in r]
    return any(x0 <= x < x1 and y0 <= y < y1 for x, y in path for x0, y0, x1, y1 in boxes)


class _Solver:
    """Records for older runs; datasets and exact policies cached, so runs that share them solve once."""

    def __init__(self):
        self.data, self.policies = {}, {}

    def __call__(self, record: RunRecord) -> dict:
        config = record.config
        if "offline" not in config:
            raise ResultsError(f"{record.path}: field 'spec.config.offline' is needed (a run of a paper method)")
        if record.dataset_id not in self.data:
            self.data[record.dataset_id] = _dataset(record.dataset_id)
        data, dataset = self.data[record.dataset_id]
        mean, std, name = run_rewards(record, config, data)
        offline = types.SimpleNamespace(**config["offline"])
        digest = hashlib.sha256(mean.tobytes() + std.tobytes()).hexdigest()
        key = (record.dataset_id, getattr(offline, "objective", "q"), getattr(offline, "cvar_alpha", 1.0), digest)
        if key not in self.policies:
            self.policies[key] = prescribed_policy(dataset, mean, std, offline)
        trajectories, geometry = record.extra.get("trajectories") or [], record.extra["geometry"]
        return objective_path(dataset, mean, std, name, offline, trajectories, geometry, self.policies[key])


def collect(results_dirs: list[str]) -> list[dict]:
    """One row per Gridworld run (``extra.geometry.kind == "grid"``) of the folders: its spec, its objective path
    record (recorded, or computed as the module docstring says) and which paths touched a risky cell."""
    solver, rows = _Solver(), []
    for folder in results_dirs:
        for record in load_results(folder):
            geometry = record.extra.get("geometry") or {}
            if geometry.get("kind") != "grid":
                continue
            found = record.extra.get("objective_path") or solver(record)
            rows.append(
                {
                    "dataset_id": record.dataset_id,
                    "method": record.row_label,
                    "seed": record.seed,
                    "preset": record.preset,
                    **found,
                    "prescribed_risky": _touches_risky(found["prescribed_path"], geometry),
                    "taken_risky": [_touches_risky(p, geometry) for p in record.extra.get("trajectories") or []],
                }
            )
    return rows


def _fraction(values) -> str:
    return f"{np.mean(values):.2f}" if len(values) else "-"


def format_markdown(rows: list[dict]) -> str:
    """Per (dataset, preset, method): objective, reward, the prescribed path (risky / safe, per seed) and the
    fraction of recorded paths that followed it (per seed and over all)."""
    groups = defaultdict(list)
    for row in sorted(rows, key=lambda r: (r["dataset_id"], r["preset"], r["method"], r["seed"])):
        groups[(row["dataset_id"], row["preset"], row["method"])].append(row)
    lines = [
        "| dataset | preset | method | objective | reward | seeds | prescribed | followed per seed | followed |",
        "|---|---|---|---|---|---|---|---|---:|",
    ]
    for (dataset_id, preset, method), runs in groups.items():
        first = runs[0]
        prescribed = "/".join("risky" if r["prescribed_risky"] else "safe" for r in runs)
        per_seed = " / ".join(_fraction(r["followed"]) for r in runs)
        every = [f for r in runs for f in r["followed"]]
        seeds = " ".join(str(r["seed"]) for r in runs)
        objective = first["objective"] + (f" {first['cvar_alpha']}" if first.get("cvar_alpha") else "")
        lines.append(
            f"| {dataset_id} | {preset} | {method} | {objective} | {first['reward']} | {seeds} | {prescribed} | "
            f"{per_seed} | {_fraction(every)} |"
        )
    return "\n".join(lines) + "\n"


def format_csv(rows: list[dict]) -> str:
    """One row per run: spec, objective, reward, value, whether the prescribed path is risky, followed fraction."""
    out = io.StringIO()
    fields = ["dataset_id", "preset", "method", "seed", "objective", "reward", "value", "converged"]
    writer = csv.writer(out, lineterminator="\n")
    writer.writerow([*fields, "prescribed_risky", "followed_fraction", "taken_risky_fraction", "n_paths"])
    for r in sorted(rows, key=lambda r: (r["dataset_id"], r["preset"], r["method"], r["seed"])):
        followed = _fraction(r["followed"]) if r["followed"] else ""
        taken = _fraction(r["taken_risky"]) if r["taken_risky"] else ""
        writer.writerow([*(r[f] for f in fields), r["prescribed_risky"], followed, taken, len(r["followed"])])
    return out.getvalue()


def sigma_check_rows(runs_json: str, results_dir: str, plans: dict) -> list[dict]:
    """The exact reference for the hand-set-sigma check (:mod:`drlhf_algos.methods.sigma_check`) of ``runs_json``.

    Its learner trains static CVaR on D-RLHF's normalised mean with std ``sigma_safe`` (``ratio * sigma_safe`` on
    risky transitions). The mean is taken from the reward map of the D-RLHF run with the same dataset and seed in
    ``results_dir`` (one model: same reward config and seed), so each row also gives the ``sigma_safe`` that mean
    implies (``sigma_for_switch``), to show how close the map's mean is to the one the check used. ``plans`` maps a
    dataset id to its behaviour policies' noise-free paths (:func:`~drlhf_algos.preferences.plans.load_plans`), which
    locate the check's reference paths.
    """
    from drlhf_algos.methods.sigma_check import path_weights, reference_paths, sigma_for_switch

    runs = json.loads(Path(runs_json).read_text())
    records = {(r.dataset_id, r.seed): r for r in load_results(results_dir) if r.method == "D-RLHF"}
    data_cache, rows = {}, []
    for name, run in sorted(runs.items()):
        dataset_id, seed = name.rsplit(":", 1)
        record = records.get((dataset_id, int(seed)))
        if record is None:
            raise ResultsError(f"{runs_json}: {name} has no D-RLHF run of that dataset and seed in {results_dir}")
        if dataset_id not in plans:
            raise ResultsError(f"{runs_json}: {name} needs --plans {dataset_id}=PLANS.npz (risky-envs datasets plans)")
        config = record.config
        data, dataset = data_cache.setdefault(dataset_id, _dataset(dataset_id))
        mean, _, _ = run_rewards(record, config, data)
        offline, risky = types.SimpleNamespace(**config["offline"]), data.privileged.costs > 0
        weights = {
            k: path_weights(mean, risky, v, offline.gamma) for k, v in reference_paths(data, plans[dataset_id]).items()
        }
        implied = sigma_for_switch(weights["risky"], weights["safe"], offline.cvar_alpha)
        for row in run["rows"]:
            std = np.where(risky, row["ratio"] * row["sigma_safe"], row["sigma_safe"])
            rows.append(
                {
                    "layout": run["layout"],
                    "seed": run["seed"],
                    "ratio": row["ratio"],
                    "sigma_safe": row["sigma_safe"],
                    "sigma_safe_of_map": implied,
                    "closed_form": "safe" if row["cvar_safe"] > row["cvar_risky"] else "risky",
                    "observed": "safe" if row["safe_path"] > 0.5 else "risky",
                    **_sigma_cell(dataset, mean, std, offline, int(seed), record.extra["geometry"]),
                }
            )
    return rows


def _plans(pairs: list[str] | None) -> dict:
    """``ID=FILE.npz`` pairs of ``--plans`` read as {dataset id: plans}."""
    from drlhf_algos.preferences.plans import load_plans

    out = {}
    for pair in pairs or []:
        dataset_id, sep, path = pair.partition("=")
        if not sep or not dataset_id or not path:
            raise ValueError(f"--plans expects DATASET_ID=PLANS.npz, got {pair!r}")
        out[dataset_id] = load_plans(path)
    return out


class _FromThreshold:
    """A static-CVaR policy started from a given threshold instead of its own b0."""

    def __init__(self, policy, threshold: float):
        self.policy, self.threshold = policy, threshold

    def start(self, mdp):
        return self.threshold

    def action_scores(self, s, context):
        return self.policy.action_scores(s, context)

    def advance(self, context, reward):
        return self.policy.advance(context, reward)


def _sigma_cell(dataset, mean, std, offline, seed: int, geometry) -> dict:
    """The exact path of one sigma-check cell, the exact thresholds against the learner's range (as
    ``make_learner`` derives it), and the path the exact policy takes from the q0 that the learner's own candidate
    grid (``n_threshold_candidates`` points over its range) would pick were its critic exact."""
    from drlhf_algos.offline import CODACConfig, GaussianRewards
    from drlhf_algos.offline.static_cvar import threshold_range_from_data
    from drlhf_algos.reference import nominal_path

    mdp, policy = prescribed_policy(dataset, mean, std, offline)
    found = objective_path(dataset, mean, std, "reward map, hand-set std", offline, [], geometry, (mdp, policy))
    low, high = threshold_range_from_data(dataset, GaussianRewards(mean, std), offline.gamma, seed=seed)
    scaled = [2 * (b - low) / (high - low) - 1 for b in found["thresholds"]]
    candidates = np.linspace(low, high, getattr(offline, "n_threshold_candidates", CODACConfig.n_threshold_candidates))
    ru = [np.max(b + policy.scores_at(mdp.start, b)[0] / offline.cvar_alpha) for b in candidates]
    from_grid = nominal_path(_FromThreshold(policy, float(candidates[int(np.argmax(ru))])), mdp)
    n_cols = int(geometry["n_cols"])
    return {
        "exact": "risky" if _touches_risky(found["prescribed_path"], geometry) else "safe",
        "b0": found["thresholds"][0],
        "threshold_range": (low, high),
        "clamped": sum(abs(x) > 1 for x in scaled),
        "decisions": len(scaled),
        "exact_from_grid_q0": "risky" if _touches_risky(cell_positions(from_grid, n_cols), geometry) else "safe",
    }


def format_sigma_check(rows: list[dict]) -> str:
    """Markdown: one row per (layout, seed, ratio) with the three answers."""
    lines = [
        "| layout | seed | ratio | sigma_safe (check / map) | closed form | exact reference | learner | "
        "learner = exact | exact b0 | learner's threshold range | exact b outside it | exact from the learner's q0 "
        "grid |",
        "|---|---:|---:|---|---|---|---|---|---:|---|---|---|",
    ]
    for r in rows:
        lines.append(
            f"| {r['layout']} | {r['seed']} | {r['ratio']:g} | {r['sigma_safe']:.2f} / {r['sigma_safe_of_map']:.2f} "
            f"| {r['closed_form']} | {r['exact']} | {r['observed']} | {'yes' if r['observed'] == r['exact'] else 'no'} "
            f"| {r['b0']:.1f} | [{r['threshold_range'][0]:.1f}, {r['threshold_range'][1]:.1f}] "
            f"| {r['clamped']} of {r['decisions']} decisions | {r['exact_from_grid_q0']} |"
        )
    agree = sum(r["observed"] == r["exact"] for r in rows)
    same = sum(r["closed_form"] == r["exact"] for r in rows)
    grid = sum(r["exact_from_grid_q0"] == r["exact"] for r in rows)
    lines += [
        "",
        f"Learner takes the exact reference's path in {agree} of {len(rows)} cells; the exact reference and the "
        f"closed form agree in {same} of {len(rows)}; started from the threshold the learner's q0 grid picks, the "
        f"exact policy keeps the exact path in {grid} of {len(rows)}.",
    ]
    return "\n".join(lines) + "\n"


def run_objective_paths(args) -> int:
    """The CLI verb: print the Markdown table; with ``--out``, write ``table.md`` and ``runs.csv`` there. With
    ``--sigma-check RUNS_JSON``, the sigma check's table instead (``sigma_check.md``), means from the first folder."""
    try:
        if args.sigma_check:
            markdown = format_sigma_check(sigma_check_rows(args.sigma_check, args.results[0], _plans(args.plans)))
            if args.out:
                write_text_atomic(Path(args.out) / "sigma_check.md", markdown)
            print(markdown, end="")
            return 0
        rows = collect(args.results)
    except ResultsError as exc:
        print(f"drlhf objective-paths: error: {exc}", file=sys.stderr)
        return 2
    markdown = format_markdown(rows)
    if args.out:
        write_text_atomic(Path(args.out) / "table.md", markdown)
        write_text_atomic(Path(args.out) / "runs.csv", format_csv(rows))
    print(markdown, end="")
    return 0
