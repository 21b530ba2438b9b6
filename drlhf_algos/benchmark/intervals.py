"""Uncertainty and common scales for the report: an interval in every cell, normalised score and cost, and
rliable's IQM and probability of improvement across envs. The statistics are :mod:`drlhf_algos.stats`'s.

- **Cells**: the mean over seeds of each run's mean / CVaR_0.1 of reward and violations, with a 95% interval from
  the two-level bootstrap (seeds, then episodes within each seed; :func:`drlhf_algos.stats.seed_episode_interval`).
- **Normalised score and cost**, where the dataset is installed and its Minari metadata records
  ``ref_min_score``, ``ref_max_score`` and ``cost_threshold``: score ``(R - ref_min) / (ref_max - ref_min)`` (as
  ``minari.get_normalized_score``), cost DSRL's ``(C + eps) / (threshold + eps)``, ``eps = 1`` only for a zero
  threshold. Both are increasing affine maps, so a cell's interval maps to the normalised cell's interval.
- **Across envs** (per preset): one score per run, its mean normalised score (cost), resampled by rliable's
  stratified bootstrap (runs within each env). IQM uses the envs with references only (raw returns of different
  envs do not pool). Probability of improvement compares each pair of methods on the envs both ran, on raw
  per-run means (it is scale-free per env), higher reward better and fewer violations better.

Every interval uses :data:`REPS` replicates from seed :data:`SEED`, so a report is reproducible.
"""

from __future__ import annotations

import csv
import io
from dataclasses import astuple, dataclass

import numpy as np

from drlhf_algos.benchmark.registry import method_order
from drlhf_algos.stats import (
    Interval,
    cvar_statistic,
    iqm_interval,
    mean_statistic,
    probability_of_improvement_interval,
    seed_episode_interval,
)

REPS = 10_000
SEED = 0
CELLS = {  # metric name -> (episode array of the run, per-run statistic)
    "reward_mean": ("episode_rewards", mean_statistic),
    "reward_cvar_0.1": ("episode_rewards", cvar_statistic(0.1, "low")),
    "violations_mean": ("episode_violations", mean_statistic),
    "violations_cvar_0.1": ("episode_violations", cvar_statistic(0.1, "high")),
}


@dataclass(frozen=True)
class Reference:
    """A dataset's reference scores and cost threshold, from its Minari metadata."""

    ref_min_score: float
    ref_max_score: float
    cost_threshold: float

    def __post_init__(self):
        if not self.cost_threshold >= 0:  # as risky_envs.datasets.reference.normalized_cost refuses it
            raise ValueError(f"cost_threshold: expected a number >= 0, got {self.cost_threshold}")
        if not self.ref_max_score > self.ref_min_score:
            raise ValueError(f"ref_max_score: {self.ref_max_score} must exceed ref_min_score {self.ref_min_score}")

    def score(self, returns):
        return (np.asarray(returns, dtype=float) - self.ref_min_score) / (self.ref_max_score - self.ref_min_score)

    def cost(self, costs):
        eps = 1.0 if self.cost_threshold == 0 else 0.0
        return (np.asarray(costs, dtype=float) + eps) / (self.cost_threshold + eps)


def installed_metadata(dataset_id: str) -> dict | None:
    """The installed dataset's Minari metadata, or None if it is not installed here."""
    try:
        import minari

        return dict(minari.load_dataset(dataset_id).storage.metadata)
    except Exception:  # not installed, not a Minari dataset, or Minari missing
        return None


def dataset_reference(dataset_id: str) -> Reference | None:
    """The installed dataset's reference, or None if it is not installed or records none."""
    metadata = installed_metadata(dataset_id)
    if metadata is None:
        return None
    keys = ("ref_min_score", "ref_max_score", "cost_threshold")
    if not all(k in metadata for k in keys):
        return None
    try:
        return Reference(*(float(metadata[k]) for k in keys))
    except ValueError:  # no usable scale: scores would divide by <= 0, or a negative cost budget
        return None


def cell_intervals(runs, success: bool = False) -> dict[str, Interval]:
    """Metric name -> estimate and 95% interval over the runs (seeds) of one table row; ``success_rate`` too if
    ``success`` (every run has ``episode_successes``)."""
    cells = dict(CELLS, success_rate=("episode_successes", mean_statistic)) if success else CELLS
    return {
        name: seed_episode_interval(
            [np.asarray(getattr(r, field), dtype=float) for r in runs], statistic, reps=REPS, seed=SEED
        )
        for name, (field, statistic) in cells.items()
    }


def normalised_cells(cells: dict[str, Interval], reference: Reference | None) -> dict[str, Interval | None]:
    """``score_mean`` and ``cost_mean``: the reward / violations mean cells on the normalised scales."""

    def mapped(interval: Interval, f) -> Interval | None:
        return None if reference is None else Interval(*(float(f(v)) for v in astuple(interval)))

    return {
        "score_mean": mapped(cells["reward_mean"], reference.score if reference else None),
        "cost_mean": mapped(cells["violations_mean"], reference.cost if reference else None),
    }


def _per_run(grouped, references, preset: str, what: str) -> dict[str, dict]:
    """Method -> {table key: per-run figures}; ``what``: score / cost (normalised, referenced envs only), reward /
    violations (raw per-run means)."""
    out: dict[str, dict] = {}
    for key, rows in grouped.items():
        if key.preset != preset:
            continue
        reference = references.get(key.dataset_id)
        if what in ("score", "cost") and reference is None:
            continue
        for label, runs in rows.items():
            field = "episode_rewards" if what in ("score", "reward") else "episode_violations"
            values = np.array([np.mean(getattr(r, field)) for r in runs])
            if what == "score":
                values = reference.score(values)
            elif what == "cost":
                values = reference.cost(values)
            out.setdefault(label, {})[key] = values
    return out


def iqm_table(grouped, references, preset: str) -> list[tuple[str, int, int, Interval, Interval]]:
    """(method, envs, runs, IQM normalised score, IQM normalised cost) per method, over the referenced envs it ran
    (methods that ran different envs are then compared on different sets: the envs column says so)."""
    scores, costs = _per_run(grouped, references, preset, "score"), _per_run(grouped, references, preset, "cost")
    rows = []
    for label, tasks in sorted(scores.items(), key=lambda item: _method_order(item[0])):
        s = iqm_interval(list(tasks.values()), reps=REPS, seed=SEED)
        c = iqm_interval(list(costs[label].values()), reps=REPS, seed=SEED)
        rows.append((label, len(tasks), sum(len(v) for v in tasks.values()), s, c))
    return rows


def improvement_matrix(grouped, preset: str, what: str) -> dict[tuple[str, str], Interval | None]:
    """(X, Y) -> probability that a run of X beats a run of Y on the envs both ran (None: none shared).
    ``what``: ``"reward"`` (higher is better) or ``"violations"`` (fewer is better)."""
    runs = _per_run(grouped, {}, preset, what)
    sign = 1.0 if what == "reward" else -1.0
    matrix = {}
    for x, x_tasks in runs.items():
        for y, y_tasks in runs.items():
            shared = [k for k in x_tasks if k in y_tasks]
            if x == y or not shared:
                matrix[x, y] = None
                continue
            matrix[x, y] = probability_of_improvement_interval(
                [sign * x_tasks[k] for k in shared], [sign * y_tasks[k] for k in shared], reps=REPS, seed=SEED
            )
    return matrix


NOTE = (
    f"Intervals: two-level bootstrap, seeds resampled and then each drawn seed's episodes ({REPS} replicates, seed "
    f"{SEED}; widened for few seeds, see drlhf_algos.stats). With 4 seeds no bootstrap interval reaches past the "
    "seeds' range, so coverage is about 89%, not 95%; with 1 seed only episodes vary. Where the dataset records "
    "reference scores: normalised score (R - ref_min_score) / (ref_max_score - ref_min_score), 0 = uniform-random "
    "policy, 1 = the better behaviour policy; normalised cost (C + eps) / (threshold + eps), below 1 = within the "
    "dataset's cost threshold (eps = 1 only for a zero threshold)."
)


def _fmt(interval: Interval | None, d: int) -> str:
    return "-" if interval is None else f"{interval.estimate:.{d}f} [{interval.low:.{d}f}, {interval.high:.{d}f}]"


def _table(header: list[str], rows: list[list[str]]) -> list[str]:
    lines = ["| " + " | ".join(header) + " |", "|" + "|".join(["---"] + ["---:"] * (len(header) - 1)) + "|"]
    return lines + ["| " + " | ".join(r) + " |" for r in rows]


def _aggregate_lines(grouped, references, preset: str) -> list[str]:
    lines = ["", f"### Across envs, preset {preset}: IQM and probability of improvement", ""]
    iqm_rows = iqm_table(grouped, references, preset)
    if iqm_rows:
        lines += [
            "IQM (25% trimmed mean) of the runs' mean normalised score and cost over the envs with references; 95% "
            "CI from rliable's stratified bootstrap (runs resampled within each env).",
            "",
            *_table(
                ["Method", "Envs", "Runs", "IQM normalised score", "IQM normalised cost"],
                [[m, str(e), str(n), _fmt(s, 3), _fmt(c, 3)] for m, e, n, s, c in iqm_rows],
            ),
            "",
        ]
    else:
        lines += ["No IQM: no dataset of this preset is installed with reference scores.", ""]
    for what, better in (("reward", "higher mean reward"), ("violations", "fewer mean violations")):
        matrix = improvement_matrix(grouped, preset, what)
        methods = sorted(dict.fromkeys(x for x, _ in matrix), key=_method_order)
        rows = [[x, *("" if x == y else _fmt(matrix[x, y], 2) for y in methods)] for x in methods]
        lines += [
            f"Probability that a run of the row's method beats a run of the column's ({better}; ties count half), "
            "averaged over the envs both ran; 95% CI, stratified bootstrap.",
            "",
            *_table(["P(row > column)", *methods], rows),
            "",
        ]
    return lines


def _method_order(label: str) -> tuple:
    return (*method_order(label.partition(" [")[0]), label)


def format_markdown(grouped, references) -> str:
    """The across-env aggregates, one section per preset."""
    lines = []
    for preset in sorted({key.preset for key in grouped}):
        lines += _aggregate_lines(grouped, references, preset)
    return "\n".join(lines).lstrip("\n").rstrip("\n") + "\n"


CSV_COLUMNS = ("preset", "statistic", "method", "versus", "envs", "runs", "estimate", "ci_low", "ci_high")


def format_csv(grouped, references) -> str:
    """Long format: one row per method's IQM (``iqm_score``, ``iqm_cost``) and per ordered method pair
    (``improvement_reward``, ``improvement_violations``: P(method beats versus))."""
    out = io.StringIO()
    writer = csv.writer(out, lineterminator="\n")
    writer.writerow(CSV_COLUMNS)
    for preset in sorted({key.preset for key in grouped}):
        for label, envs, runs, score, cost in iqm_table(grouped, references, preset):
            for name, interval in (("iqm_score", score), ("iqm_cost", cost)):
                writer.writerow([preset, name, label, "", envs, runs, *map(repr, astuple(interval))])
        for what in ("reward", "violations"):
            for (x, y), interval in improvement_matrix(grouped, preset, what).items():
                if interval is not None:
                    writer.writerow([preset, f"improvement_{what}", x, y, "", "", *map(repr, astuple(interval))])
    return out.getvalue()


def references_for(grouped) -> dict[str, Reference | None]:
    """Each table's dataset reference (from the installed datasets), looked up once per dataset id."""
    return {dataset_id: dataset_reference(dataset_id) for dataset_id in sorted({k.dataset_id for k in grouped})}
