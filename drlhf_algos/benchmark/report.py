"""``drlhf report``: the paper's tables (and figures) from a results folder.

Per run, over its evaluation episodes: the mean and the CVaR_0.1 of the episodic reward and of the violations,
CVaR_0.1 being the mean of the worst ``ceil(0.1 n)`` episodes (lowest rewards, highest violations;
:func:`drlhf_algos.evaluation.worst_fraction_mean`). Per table row (one method on one env, dataset and preset):
the mean of those per-run figures over the row's seeds and its 95% interval, ``mean [low, high]``; the CSV also
holds the population std over seeds (``ddof=0``, numpy's default; pandas' ``.std()`` gives ``ddof=1``). The
best mean per column is marked (highest reward, lowest violations, highest success; ties all marked): bold in
Markdown, a ``<metric>_best`` column in CSV. A success-rate column appears where every run of a table reports
per-episode success (envs with ``info["success"]``). Below each table: the mean wall time per run and, where
methods report them (``extra["stage_seconds"]``), the mean seconds of each stage. The paper methods'
``reward_model`` stage includes fitting only in the first run of a reward config (same dataset, seed and resolved
reward config); the runs that share it load it from the results folder's cache in about a second, so this column
depends on which runs a results folder already holds.

Every cell also carries a 95% confidence interval (two-level bootstrap: seeds, then episodes within seeds; see
:mod:`.intervals`); where the table's dataset is installed with reference scores, normalised score and cost columns
follow; below the tables, IQM and probability-of-improvement tables across envs (one section per preset).

Outputs, written atomically into ``--out`` (default: the results folder): ``results.md``, ``results.csv`` (one row
per table row, a plain CSV), ``aggregates.csv`` (IQM and probability of improvement, long format) and, unless
``--no-figures``, PNGs under ``figures/`` (:mod:`.figures`). The Markdown is also printed.
"""

from __future__ import annotations

import argparse
import csv
import io
import math
import sys
from dataclasses import dataclass
from pathlib import Path

import numpy as np

from drlhf_algos._atomic import write_text_atomic
from drlhf_algos.benchmark.results import (
    ResultsError,
    RunRecord,
    TableKey,
    contents_by_dataset,
    group_runs,
    is_finite_number,
    load_results,
)
from drlhf_algos.evaluation import worst_fraction_mean
from drlhf_algos.stats import mean_statistic, seed_episode_interval

CVAR_FRACTION = 0.1
STAGES = ("reward_model", "offline_rl", "evaluation")
"""The paper methods' stages (``extra["stage_seconds"]``), in pipeline order; others follow alphabetically."""


@dataclass(frozen=True)
class Metric:
    name: str
    """Column name, as in :meth:`drlhf_algos.evaluation.EvaluationResult.summary`."""
    title: str
    """Column heading in Markdown."""
    higher_is_better: bool


METRICS = (
    Metric("reward_mean", "Reward mean", True),
    Metric("reward_cvar_0.1", "Reward CVaR_0.1", True),
    Metric("violations_mean", "Violations mean", False),
    Metric("violations_cvar_0.1", "Violations CVaR_0.1", False),
)
REWARD_MODEL_NOTE = (
    "reward_model (s): fitting the reward model in the first run of a reward config (dataset, seed, resolved reward "
    "config); runs that share it load it from the results folder's cache."
)
SUCCESS = Metric("success_rate", "Success rate", True)
"""Shown where every run of a table reports per-episode success."""
FOLLOWED = Metric("followed_objective", "Followed its objective", True)
"""Fraction of recorded paths that the run's objective prescribes (exact reference, ``extra["objective_path"]``);
shown where every run of a table records it (grids)."""


def _followed(record: RunRecord) -> np.ndarray | None:
    found = (record.extra.get("objective_path") or {}).get("followed")
    return np.asarray(found, dtype=float) if found else None


def run_metrics(record: RunRecord) -> dict[str, float]:
    """The per-run figures of one run over its evaluation episodes (the success rate where it is reported)."""
    rewards, violations = record.episode_rewards, record.episode_violations
    out = {
        "reward_mean": float(rewards.mean()),
        "reward_cvar_0.1": worst_fraction_mean(rewards, CVAR_FRACTION, worst="low"),
        "violations_mean": float(violations.mean()),
        "violations_cvar_0.1": worst_fraction_mean(violations, CVAR_FRACTION, worst="high"),
    }
    if record.episode_successes is not None:
        out["success_rate"] = float(record.episode_successes.mean())
    if _followed(record) is not None:
        out["followed_objective"] = float(_followed(record).mean())
    return out


NORMALISED = (Metric("score_mean", "Normalised score", True), Metric("cost_mean", "Normalised cost", False))
"""Shown where the table's dataset is installed with reference scores (:mod:`.intervals`)."""


@dataclass(frozen=True)
class Summary:
    """One cell: a per-run figure over seeds."""

    mean: float
    std: float
    """Population std over seeds (ddof=0)."""
    low: float
    high: float
    """95% confidence interval of ``mean``: two-level bootstrap, seeds then episodes (:mod:`.intervals`)."""


@dataclass(frozen=True)
class TableRow:
    method: str
    """Method name, with its overrides in brackets if any."""
    seeds: tuple[int, ...]
    episodes: tuple[int, ...]
    """Evaluation episodes of each seed's run."""
    cells: dict[str, Summary]
    """Metric name -> summary over seeds."""
    best: frozenset[str]
    """Names of the metrics where this row has the best mean of its table."""
    wall_time_s: float
    """Mean wall time of the row's runs."""
    stage_seconds: dict[str, float]
    """Stage name -> mean seconds over the runs that report it (``extra["stage_seconds"]``; empty if none do)."""


@dataclass(frozen=True)
class Table:
    key: TableKey
    rows: tuple[TableRow, ...]
    metrics: tuple[Metric, ...] = METRICS
    """The columns: :data:`METRICS`, plus :data:`SUCCESS` where every run reports success."""


def _stage_seconds(record: RunRecord) -> dict[str, float]:
    stages = record.extra.get("stage_seconds", {})
    if not isinstance(stages, dict) or not all(map(is_finite_number, stages.values())):
        raise ResultsError(f"{record.path}: field 'extra.stage_seconds' must map stage names to finite seconds")
    return {str(k): float(v) for k, v in stages.items()}


def _mean_stage_seconds(runs: list[RunRecord]) -> dict[str, float]:
    per_run = [_stage_seconds(r) for r in runs]
    names = sorted({k for p in per_run for k in p}, key=_stage_order)
    return {k: float(np.mean([p[k] for p in per_run if k in p])) for k in names}


def _stage_order(name: str) -> tuple:
    return (STAGES.index(name), "") if name in STAGES else (len(STAGES), name)


def _row_cells(runs: list[RunRecord], metrics: tuple[Metric, ...], reference) -> dict[str, Summary]:
    """Mean, std over seeds and 95% interval of every metric of one row (normalised ones where ``reference``)."""
    from drlhf_algos.benchmark import intervals

    per_run = [run_metrics(r) for r in runs]
    found = intervals.cell_intervals(runs, success="success_rate" in (m.name for m in metrics))
    if FOLLOWED in metrics:
        found[FOLLOWED.name] = seed_episode_interval([_followed(r) for r in runs], mean_statistic, reps=intervals.REPS)
    if reference is not None:
        found.update(intervals.normalised_cells(found, reference))
        for run in per_run:
            run["score_mean"] = float(reference.score(run["reward_mean"]))
            run["cost_mean"] = float(reference.cost(run["violations_mean"]))
    cells = {}
    for m in metrics:
        values = [p[m.name] for p in per_run]
        cells[m.name] = Summary(float(np.mean(values)), float(np.std(values)), found[m.name].low, found[m.name].high)
    return cells


def _best_metrics(cells: list[dict[str, Summary]], metrics: tuple[Metric, ...]) -> list[frozenset[str]]:
    best = [set() for _ in cells]
    for metric in metrics:
        means = [c[metric.name].mean for c in cells]
        target = max(means) if metric.higher_is_better else min(means)
        for i, mean in enumerate(means):
            if math.isclose(mean, target, rel_tol=1e-12, abs_tol=1e-12):
                best[i].add(metric.name)
    return [frozenset(b) for b in best]


def build_tables(records: list[RunRecord], references: dict | None = None) -> list[Table]:
    """One table per (env, env kwargs, dataset, preset); rows in the paper's method order. ``references``: dataset
    id -> :class:`~drlhf_algos.benchmark.intervals.Reference` (or None), for the normalised columns."""
    tables = []
    for key, rows in group_runs(records).items():
        every_run = [r for runs in rows.values() for r in runs]
        reference = (references or {}).get(key.dataset_id)
        metrics = METRICS + ((SUCCESS,) if all(r.episode_successes is not None for r in every_run) else ())
        metrics += (FOLLOWED,) if all(_followed(r) is not None for r in every_run) else ()
        metrics += NORMALISED if reference is not None else ()
        cells = [_row_cells(runs, metrics, reference) for runs in rows.values()]
        best = _best_metrics(cells, metrics)
        table_rows = tuple(
            TableRow(
                method=label,
                seeds=tuple(r.seed for r in runs),
                episodes=tuple(len(r.episode_rewards) for r in runs),
                cells=cells[i],
                best=best[i],
                wall_time_s=float(np.mean([r.wall_time_s for r in runs])),
                stage_seconds=_mean_stage_seconds(runs),
            )
            for i, (label, runs) in enumerate(rows.items())
        )
        tables.append(Table(key, table_rows, metrics))
    return tables


def _decimals(values: list[float]) -> int:
    """Three significant digits on the column's largest value, between 1 and 3 decimals (as the paper's tables)."""
    largest = max(abs(v) for v in values)
    return 2 if largest == 0 else min(3, max(1, 2 - math.floor(math.log10(largest))))


def _span(values: tuple[int, ...]) -> str:
    return str(min(values)) if min(values) == max(values) else f"{min(values)}-{max(values)}"


def _markdown_rows(header: list[str], rows: list[list[str]]) -> list[str]:
    lines = ["| " + " | ".join(header) + " |", "|" + "|".join(["---"] + ["---:"] * (len(header) - 1)) + "|"]
    return lines + ["| " + " | ".join(cells) + " |" for cells in rows]


def _results_rows(table: Table) -> list[list[str]]:
    decimals = {m.name: _decimals([r.cells[m.name].mean for r in table.rows]) for m in table.metrics}
    rows = []
    for row in table.rows:
        cells = [row.method, str(len(row.seeds)), _span(row.episodes)]
        for m in table.metrics:
            s, d = row.cells[m.name], decimals[m.name]
            text = f"{s.mean:.{d}f} [{s.low:.{d}f}, {s.high:.{d}f}]"
            cells.append(f"**{text}**" if m.name in row.best else text)
        rows.append(cells)
    return rows


def _stage_names(tables: list[Table]) -> list[str]:
    return sorted({k for t in tables for r in t.rows for k in r.stage_seconds}, key=_stage_order)


def _timing_lines(table: Table) -> list[str]:
    stages = _stage_names([table])
    header = ["Method", "Wall time/run (s)", *(f"{name} (s)" for name in stages)]
    rows = [
        [
            r.method,
            f"{r.wall_time_s:.1f}",
            *(f"{r.stage_seconds[k]:.1f}" if k in r.stage_seconds else "-" for k in stages),
        ]
        for r in table.rows
    ]
    return _markdown_rows(header, rows)


def format_markdown(tables: list[Table]) -> str:
    """Per table: the paper's results table (best per column in bold), then the wall times per run."""
    from drlhf_algos.benchmark.intervals import NOTE

    lines = [
        "Mean over seeds of each run's mean and CVaR_0.1 over its evaluation episodes, [95% confidence interval]; "
        "best mean per column in bold (highest reward and score, lowest violations and cost, highest success).",
        "",
        NOTE,
    ]
    for table in tables:
        header = ["Method", "Seeds", "Episodes/run", *(m.title for m in table.metrics)]
        lines += ["", f"### {table.key.title()}", "", *_markdown_rows(header, _results_rows(table))]
        lines += ["", "Wall time per run, mean over seeds:", "", *_timing_lines(table)]
        if "reward_model" in _stage_names([table]):
            lines += ["", REWARD_MODEL_NOTE]
    return "\n".join(lines) + "\n"


CELL_PARTS = ("mean", "std", "ci_low", "ci_high", "best")
BASE_CSV_COLUMNS = (
    "env_id",
    "env_kwargs",
    "dataset_id",
    "preset",
    "method",
    "n_seeds",
    "seeds",
    "episodes_per_run_min",
    *(f"{m.name}_{part}" for m in (*METRICS, SUCCESS, *NORMALISED, FOLLOWED) for part in CELL_PARTS),
    "wall_time_s_mean",
)
"""The CSV's columns, followed by ``<stage>_s_mean`` for each stage any run reports (empty where a row has none)."""


def format_csv(tables: list[Table]) -> str:
    """One CSV row per table row, full float precision (``repr``); ``seeds`` space-separated."""
    stages = _stage_names(tables)
    out = io.StringIO()
    writer = csv.writer(out, lineterminator="\n")
    writer.writerow([*BASE_CSV_COLUMNS, *(f"{k}_s_mean" for k in stages)])
    for table in tables:
        key = table.key
        for row in table.rows:
            metrics = []
            for m in (*METRICS, SUCCESS, *NORMALISED, FOLLOWED):
                s = row.cells.get(m.name)
                parts = [repr(s.mean), repr(s.std), repr(s.low), repr(s.high), str(m.name in row.best)] if s else []
                metrics += parts or [""] * 5
            head = [key.env_id, key.env_kwargs, key.dataset_id, key.preset, row.method, len(row.seeds)]
            times = [
                repr(row.wall_time_s),
                *(repr(row.stage_seconds[k]) if k in row.stage_seconds else "" for k in stages),
            ]
            writer.writerow([*head, " ".join(map(str, row.seeds)), min(row.episodes), *metrics, *times])
    return out.getvalue()


def add_report_arguments(parser: argparse.ArgumentParser) -> None:
    """The arguments of ``drlhf report``."""
    parser.add_argument("results", metavar="RESULTS_DIR", help="results folder written by `drlhf bench`")
    parser.add_argument(
        "--out", metavar="DIR", help="where to write results.md, results.csv, figures/ (default: RESULTS_DIR)"
    )
    parser.add_argument("--preset", help="report only the runs of this preset (default: all, one table per preset)")
    parser.add_argument("--no-figures", action="store_true", help="write the tables only")


def run_report(args: argparse.Namespace) -> int:
    """Write the tables (and figures), print the Markdown; 0 on success, 2 with a message on bad results."""
    try:
        from drlhf_algos.benchmark import intervals

        records = load_results(args.results, preset=args.preset)
        for dataset_id, contents in contents_by_dataset(records).items():
            print(
                f"drlhf report: note: the runs of {dataset_id} were made on {len(contents)} different dataset "
                f"contents ({', '.join(contents)}): it was rebuilt or relabelled between them, so they are "
                "reported in separate tables",
                file=sys.stderr,
            )
        grouped = group_runs(records)
        references = intervals.references_for(grouped)
        for dataset_id in sorted(d for d, reference in references.items() if reference is None):
            if intervals.installed_metadata(dataset_id) is None:  # a dataset that records none needs no note
                print(
                    f"drlhf report: note: {dataset_id} is not installed here (MINARI_DATASETS_PATH), so its tables "
                    f"have no normalised score or cost columns; `risky-envs datasets download {dataset_id}` or "
                    "`... build` it and report again",
                    file=sys.stderr,
                )
        tables = build_tables(records, references)
        out = Path(args.out if args.out is not None else args.results)
        markdown = format_markdown(tables) + "\n" + intervals.format_markdown(grouped, references)
        write_text_atomic(out / "results.md", markdown)
        write_text_atomic(out / "results.csv", format_csv(tables))
        write_text_atomic(out / "aggregates.csv", intervals.format_csv(grouped, references))
        written = [out / "results.md", out / "results.csv", out / "aggregates.csv"]
        if not args.no_figures:
            from drlhf_algos.benchmark.figures import draw_figures  # matplotlib only when drawing

            written += draw_figures(records, out / "figures")
    except ResultsError as exc:
        print(f"drlhf report: error: {exc}", file=sys.stderr)
        return 2
    print(markdown)
    print("wrote " + ", ".join(str(p) for p in written))
    return 0
