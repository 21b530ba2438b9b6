"""The report's intervals, normalised columns, IQM and probability-of-improvement tables, on hand-made runs."""

from __future__ import annotations

import csv
import io
import json
from dataclasses import dataclass

import numpy as np
import pytest

from drlhf_algos.benchmark import intervals
from drlhf_algos.benchmark.intervals import Reference
from drlhf_algos.benchmark.results import TableKey


@dataclass(frozen=True)
class Run:
    episode_rewards: np.ndarray
    episode_violations: np.ndarray


def _key(dataset: str, preset: str = "quick") -> TableKey:
    return TableKey("Env-v0", json.dumps({}), dataset, preset)


def _run(rewards, violations) -> Run:
    return Run(np.asarray(rewards, dtype=float), np.asarray(violations, dtype=float))


# Two envs (datasets a, b); A beats B on reward on both, and has fewer violations on both.
GROUPED = {
    _key("toy/a-v0"): {
        "A": [_run([2.0] * 10, [0.0] * 10), _run([4.0] * 10, [1.0] * 10)],
        "B": [_run([1.0] * 10, [3.0] * 10), _run([1.0] * 9 + [0.0], [3.0] * 10)],
    },
    _key("toy/b-v0"): {
        "A": [_run([10.0] * 5, [2.0] * 5)],
        "B": [_run([0.0] * 5, [8.0] * 5)],
    },
}
REFERENCES = {"toy/a-v0": Reference(0.0, 4.0, 2.0), "toy/b-v0": Reference(0.0, 10.0, 0.0)}


def test_cells_with_intervals_and_normalised_columns():
    cells = intervals.cell_intervals(GROUPED[_key("toy/a-v0")]["A"])
    assert cells["reward_mean"].estimate == pytest.approx(3.0) and cells["violations_mean"].estimate == 0.5
    assert cells["reward_mean"].low == 2.0 and cells["reward_mean"].high == 4.0  # constant seeds: their range
    b = intervals.cell_intervals(GROUPED[_key("toy/a-v0")]["B"])
    assert b["reward_cvar_0.1"].estimate == pytest.approx((1.0 + 0.0) / 2)  # worst 1 of 10 episodes per seed
    # ref_min 0, ref_max 4: score = R / 4; threshold 2: cost = C / 2. Affine, so the interval maps too.
    normalised = intervals.normalised_cells(cells, REFERENCES["toy/a-v0"])
    score = normalised["score_mean"]
    assert (score.estimate, score.low, score.high) == (0.75, 0.5, 1.0)
    assert normalised["cost_mean"].estimate == pytest.approx(0.25)
    assert intervals.normalised_cells(cells, None) == {"score_mean": None, "cost_mean": None}


def test_report_table_gets_normalised_columns_where_the_dataset_has_references(tmp_path):
    from test_report import _write_run

    from drlhf_algos.benchmark.report import build_tables, format_csv, format_markdown
    from drlhf_algos.benchmark.results import load_results

    _write_run(tmp_path, "RLHF", 0, [2.0, 4.0], [0.0, 2.0])
    _write_run(tmp_path, "RLHF", 1, [4.0, 4.0], [2.0, 2.0])
    records = load_results(tmp_path)
    plain = build_tables(records)
    assert "score_mean" not in plain[0].rows[0].cells
    (table,) = build_tables(records, {records[0].dataset_id: Reference(0.0, 4.0, 2.0)})
    score, cost = table.rows[0].cells["score_mean"], table.rows[0].cells["cost_mean"]
    assert score.mean == pytest.approx(0.875) and score.std == pytest.approx(0.125)  # per-run scores .75, 1
    assert cost.mean == pytest.approx(0.75) and cost.low <= cost.mean <= cost.high
    assert "Normalised score" in format_markdown([table]) and "Normalised cost" in format_markdown([table])
    row = next(csv.DictReader(io.StringIO(format_csv([table]))))
    assert float(row["score_mean_mean"]) == pytest.approx(0.875) and row["score_mean_ci_low"] != ""
    assert next(csv.DictReader(io.StringIO(format_csv(plain))))["score_mean_mean"] == ""


def test_reference_normalisation_matches_minari_and_dsrl():
    ref = Reference(-2.0, 8.0, 0.0)
    np.testing.assert_allclose(ref.score([-2.0, 8.0, 3.0]), [0.0, 1.0, 0.5])
    np.testing.assert_allclose(ref.cost([0.0, 2.0]), [1.0, 3.0])  # threshold 0: eps = 1
    np.testing.assert_allclose(Reference(0.0, 1.0, 4.0).cost([2.0, 4.0]), [0.5, 1.0])


def test_iqm_over_envs_with_references_hand_computed():
    rows = {r[0]: r for r in intervals.iqm_table(GROUPED, REFERENCES, "quick")}
    # A's per-run scores: env a 2/4, 4/4; env b 10/10 -> pooled (0.5, 1, 1); trim_mean(0.25) cuts int(0.75) = 0.
    assert rows["A"][1:3] == (2, 3)
    assert rows["A"][3].estimate == pytest.approx(np.mean([0.5, 1.0, 1.0]))
    # A's costs: env a 0/2, 1/2; env b (2 + 1) / (0 + 1) = 3.
    assert rows["A"][4].estimate == pytest.approx(np.mean([0.0, 0.5, 3.0]))
    only_a = intervals.iqm_table(GROUPED, {"toy/a-v0": REFERENCES["toy/a-v0"]}, "quick")
    assert only_a[0][1] == 1  # env b has no reference: left out


def test_probability_of_improvement_matrix_hand_computed():
    reward = intervals.improvement_matrix(GROUPED, "quick", "reward")
    assert reward["A", "B"].estimate == 1.0 and reward["B", "A"].estimate == 0.0 and reward["A", "A"] is None
    fewer = intervals.improvement_matrix(GROUPED, "quick", "violations")
    assert fewer["A", "B"].estimate == 1.0  # fewer violations is better
    # Env b only: A (10) vs B (0) -> 1; a pair sharing no env gets None.
    grouped = {**GROUPED, _key("toy/c-v0"): {"C": [_run([1.0], [0.0])]}}
    assert intervals.improvement_matrix(grouped, "quick", "reward")["A", "C"] is None


def test_aggregate_markdown_and_csv_are_reproducible_and_complete():
    md = intervals.format_markdown(GROUPED, REFERENCES)
    assert md == intervals.format_markdown(GROUPED, REFERENCES)
    assert "IQM normalised score" in md and "P(row > column)" in md
    assert "| A |  | 1.00 [1.00, 1.00] |" in md  # A over B, diagonal empty
    rows = list(csv.DictReader(io.StringIO(intervals.format_csv(GROUPED, REFERENCES))))
    assert tuple(rows[0]) == intervals.CSV_COLUMNS
    stats = {(r["statistic"], r["method"], r["versus"]) for r in rows}
    assert ("iqm_cost", "B", "") in stats and ("improvement_violations", "B", "A") in stats
    assert len(rows) == 2 * 2 + 2 * 2  # IQM (2 methods x 2), improvement (2 pairs x 2)


def test_dataset_reference_reads_the_minari_metadata(monkeypatch):
    minari = pytest.importorskip("minari")

    class Storage:
        metadata = {"ref_min_score": -1.0, "ref_max_score": 3.0, "cost_threshold": 5}

    class Dataset:
        storage = Storage()

    monkeypatch.setattr(minari, "load_dataset", lambda dataset_id: Dataset())
    assert intervals.dataset_reference("x/y-v0") == Reference(-1.0, 3.0, 5.0)
    Storage.metadata = {"ref_min_score": -1.0}
    assert intervals.dataset_reference("x/y-v0") is None

    def missing(dataset_id):
        raise FileNotFoundError(dataset_id)

    monkeypatch.setattr(minari, "load_dataset", missing)
    assert intervals.dataset_reference("x/y-v0") is None


def test_report_says_when_normalised_columns_are_missing_because_the_dataset_is_not_installed(
    tmp_path, monkeypatch, capsys
):
    minari = pytest.importorskip("minari")
    from test_report import _write_run

    from drlhf_algos.cli import main

    _write_run(tmp_path, "RLHF", 0, [2.0, 4.0], [0.0, 2.0])

    def missing(dataset_id):
        raise FileNotFoundError(dataset_id)

    monkeypatch.setattr(minari, "load_dataset", missing)
    assert main(["report", str(tmp_path), "--no-figures"]) == 0
    out, err = capsys.readouterr()
    assert "Normalised score" not in out
    assert "risky/gridworld-layout1-v0 is not installed here" in err and "normalised score" in err

    class Dataset:  # installed, but records no reference scores: nothing to install, so no note
        class storage:
            metadata = {"ref_min_score": -1.0}

    monkeypatch.setattr(minari, "load_dataset", lambda dataset_id: Dataset())
    assert main(["report", str(tmp_path), "--no-figures"]) == 0
    assert "not installed" not in capsys.readouterr().err
