"""drlhf report: exact table values from a synthetic results folder, ordering, marks, CSV, errors, and figures."""

from __future__ import annotations

import csv
import json
import struct
from pathlib import Path

import numpy as np
import pytest

from drlhf_algos.benchmark import intervals
from drlhf_algos.benchmark.figures import draw_figures
from drlhf_algos.benchmark.report import build_tables, format_csv, format_markdown
from drlhf_algos.benchmark.results import ResultsError, load_results
from drlhf_algos.cli import main as drlhf
from drlhf_algos.stats import seed_episode_interval

GRID = "RiskyGridworld-v0"

# (method, seed) -> (episode rewards, episode violations): 20 episodes each, so CVaR_0.1 = mean of the worst 2.
RUNS = {
    ("RLHF", 0): ([1.0] * 18 + [0.0, 0.5], [2.0] * 18 + [10.0, 6.0]),  # mean .925 cvar .25 | mean 2.6 cvar 8
    ("RLHF", 1): ([1.0] * 20, [4.0] * 20),  # 1, 1 | 4, 4
    ("D-RLHF", 0): ([0.75] * 20, [0.0] * 20),  # .75 .75 | 0 0
    ("D-RLHF", 1): ([0.875] * 19 + [0.625], [0.0] * 19 + [2.0]),  # .8625 .75 | .1 1
    ("CQL-HF", 0): ([0.5] * 20, [1.0] * 20),
    ("zeta", 0): ([0.75] * 20, [3.0] * 20),  # ties D-RLHF's reward CVaR (.75)
    ("Aardvark", 0): ([0.25] * 20, [5.0] * 20),
}
# Hand-computed row cells (mean, population std over seeds) of the four columns.
EXPECTED = {
    "RLHF": [(0.9625, 0.0375), (0.625, 0.375), (3.3, 0.7), (6.0, 2.0)],
    "D-RLHF": [(0.80625, 0.05625), (0.75, 0.0), (0.05, 0.05), (0.5, 0.5)],
    "CQL-HF": [(0.5, 0.0), (0.5, 0.0), (1.0, 0.0), (1.0, 0.0)],
}
STAGE_SECONDS = {  # means over RLHF's seeds: 1.5, 4.0, 1.0 and, for one seed only, "export" 7.0
    ("RLHF", 0): {"offline_rl": 3.0, "evaluation": 0.5, "reward_model": 1},
    ("RLHF", 1): {"reward_model": 2.0, "offline_rl": 5.0, "evaluation": 1.5, "export": 7.0},
}
METRIC_NAMES = ("reward_mean", "reward_cvar_0.1", "violations_mean", "violations_cvar_0.1")

GEOMETRY = {  # a 4 x 5 grid: walls around, one risky cell, as Gridworld's task_geometry() describes it
    "kind": "grid",
    "extent": [0.0, 0.0, 5.0, 4.0],
    "y_down": True,
    "start": [1.5, 1.5],
    "goal": [3.5, 2.5],
    "goal_radius": 0.5,
    "walls": [[c, r, c + 1.0, r + 1.0] for r in range(4) for c in range(5) if r in (0, 3) or c in (0, 4)],
    "risky": [{"box": [2.0, 1.0, 3.0, 2.0]}],
    "n_rows": 4,
    "n_cols": 5,
    "rows": ["#####", "#Sx.#", "#..G#", "#####"],
}


def _write_run(root: Path, method, seed, rewards, violations, preset="quick", env_id=GRID, env_kwargs=None, extra=None):
    spec = {
        "env_id": env_id,
        "dataset_id": "risky/gridworld-layout1-v0",
        "method": method,
        "seed": seed,
        "preset": preset,
        "env_kwargs": env_kwargs or {},
        "overrides": {},
    }
    key = f"{env_id}-{method}-{seed}-{preset}-{json.dumps(env_kwargs)}".replace(" ", "").replace('"', "")
    result = {
        "key": key,
        "spec": spec,
        "episode_rewards": rewards,
        "episode_violations": violations,
        "extra": extra or {},
        "versions": {"python": "3"},
        "wall_time_s": 2.0,
    }
    path = root / key / "result.json"
    path.parent.mkdir(parents=True)
    path.write_text(json.dumps(result))
    return path


@pytest.fixture
def results(tmp_path) -> Path:
    root = tmp_path / "results"
    for (method, seed), (rewards, violations) in RUNS.items():
        stages = STAGE_SECONDS.get((method, seed))
        _write_run(root, method, seed, rewards, violations, extra=stages and {"stage_seconds": stages})
    _write_run(root, "RLHF", 0, [0.0] * 10, [1.0] * 10, preset="paper")  # a table of its own
    return root


def test_table_values_order_and_best_marks(results):
    tables = build_tables(load_results(results))
    assert [t.key.preset for t in tables] == ["paper", "quick"]
    table = tables[1]
    assert [r.method for r in table.rows] == ["RLHF", "CQL-HF", "D-RLHF", "Aardvark", "zeta"]
    rows = {r.method: r for r in table.rows}
    for method, expected in EXPECTED.items():
        got = [(rows[method].cells[m].mean, rows[method].cells[m].std) for m in METRIC_NAMES]
        assert got == [pytest.approx(e, abs=1e-12) for e in expected], method
    assert rows["RLHF"].seeds == (0, 1) and rows["CQL-HF"].seeds == (0,)
    assert rows["RLHF"].best == {"reward_mean"}
    assert rows["D-RLHF"].best == {"reward_cvar_0.1", "violations_mean", "violations_cvar_0.1"}
    assert rows["zeta"].best == {"reward_cvar_0.1"}  # a tie is marked in both rows
    assert rows["CQL-HF"].best == frozenset() and rows["Aardvark"].best == frozenset()


def _cell_text(summary, d: int) -> str:
    return f"{summary.mean:.{d}f} [{summary.low:.{d}f}, {summary.high:.{d}f}]"


def test_cells_carry_the_two_level_bootstrap_interval(results):
    rows = {r.method: r for r in build_tables(load_results(results, preset="quick"))[0].rows}
    for row in rows.values():
        assert all(c.low <= c.mean <= c.high for c in row.cells.values())
    cql = rows["CQL-HF"].cells["reward_mean"]  # one seed, constant episodes: a point
    assert (cql.low, cql.mean, cql.high) == (0.5, 0.5, 0.5)
    rlhf = rows["RLHF"].cells["violations_mean"]  # seeds 2.6 and 4.0, plus episode resampling within each
    expected = seed_episode_interval([RUNS["RLHF", 0][1], RUNS["RLHF", 1][1]], reps=intervals.REPS, seed=intervals.SEED)
    assert (rlhf.low, rlhf.high) == (expected.low, expected.high) and 2.0 <= rlhf.low < 2.6 and rlhf.high > 4.0


def test_markdown_shows_mean_interval_seeds_and_bold_best(results):
    table = build_tables(load_results(results, preset="quick"))[0]
    rows = {r.method: r for r in table.rows}
    lines = format_markdown([table]).splitlines()
    assert "### RiskyGridworld-v0, risky/gridworld-layout1-v0, preset quick" in lines
    rlhf = [_cell_text(rows["RLHF"].cells[m], d) for m, d in zip(METRIC_NAMES, (3, 3, 2, 2), strict=True)]
    assert f"| RLHF | 2 | 20 | **{rlhf[0]}** | {rlhf[1]} | {rlhf[2]} | {rlhf[3]} |" in lines
    assert rlhf[0].startswith("0.963 [") and rlhf[2].startswith("3.30 [")
    assert (
        "| CQL-HF | 1 | 20 | 0.500 [0.500, 0.500] | 0.500 [0.500, 0.500] | 1.00 [1.00, 1.00] | 1.00 [1.00, 1.00] |"
        in lines
    )
    assert "95% confidence interval" in lines[0] and "two-level bootstrap" in lines[2]
    assert "| Method | Wall time/run (s) | reward_model (s) | offline_rl (s) | evaluation (s) | export (s) |" in lines
    assert "| RLHF | 2.0 | 1.5 | 4.0 | 1.0 | 7.0 |" in lines and "| D-RLHF | 2.0 | - | - | - | - |" in lines


def test_csv_is_one_plain_row_per_method_with_flags(results):
    text = format_csv(build_tables(load_results(results)))
    rows = list(csv.DictReader(text.splitlines()))
    assert [(r["preset"], r["method"]) for r in rows] == [
        ("paper", "RLHF"),
        *(("quick", m) for m in ["RLHF", "CQL-HF", "D-RLHF", "Aardvark", "zeta"]),
    ]
    rlhf = rows[1]
    assert rlhf["env_id"] == GRID and json.loads(rlhf["env_kwargs"]) == {}
    assert (rlhf["n_seeds"], rlhf["seeds"], rlhf["episodes_per_run_min"]) == ("2", "0 1", "20")
    assert float(rlhf["violations_mean_mean"]) == pytest.approx(3.3) and float(rlhf["violations_mean_std"]) == 0.7
    assert [rlhf[f"{m}_best"] for m in METRIC_NAMES] == ["True", "False", "False", "False"]
    assert float(rlhf["wall_time_s_mean"]) == 2.0
    assert list(rows[0])[-4:] == ["reward_model_s_mean", "offline_rl_s_mean", "evaluation_s_mean", "export_s_mean"]
    assert [rlhf[f"{k}_s_mean"] for k in ("reward_model", "offline_rl", "evaluation")] == ["1.5", "4.0", "1.0"]
    assert rows[3]["reward_model_s_mean"] == ""  # D-RLHF reports no stages
    assert float(rows[0]["reward_cvar_0.1_mean"]) == 0.0 and rows[0]["reward_mean_best"] == "True"


def test_cli_writes_markdown_csv_and_prints_the_table(results, tmp_path, capsys):
    out = tmp_path / "report"
    assert drlhf(["report", str(results), "--out", str(out), "--no-figures"]) == 0
    printed = capsys.readouterr().out
    assert (out / "results.md").read_text() in printed
    assert (out / "results.csv").read_text().startswith("env_id,env_kwargs,dataset_id,preset,method,n_seeds")
    assert not (out / "figures").exists()
    assert sorted(p.name for p in out.iterdir()) == ["aggregates.csv", "results.csv", "results.md"]  # no temporaries


def _break(path: Path, edit) -> None:
    data = json.loads(path.read_text())
    edit(data)
    path.write_text(json.dumps(data))


@pytest.mark.parametrize(
    ("edit", "field"),
    [
        (lambda d: d["spec"].pop("seed"), "missing field 'spec.seed'"),
        (lambda d: d["spec"].update(seed="0"), "field 'spec.seed' must be an integer"),
        (lambda d: d.update(episode_rewards="1,2"), "field 'episode_rewards' must be a non-empty list"),
        (lambda d: d.update(episode_violations=[1.0, None]), "field 'episode_violations' must be a non-empty list"),
        (lambda d: d.update(episode_violations=[1.0]), "differ in length"),
        (lambda d: d.pop("extra"), "missing field 'extra'"),
        (lambda d: d.update(wall_time_s="fast"), "field 'wall_time_s' must be a number"),
        (lambda d: d["extra"].update(stage_seconds={"evaluation": "1s"}), "field 'extra.stage_seconds' must map"),
    ],
)
def test_bad_result_file_names_file_and_field(tmp_path, edit, field):
    path = _write_run(tmp_path, "RLHF", 0, [1.0, 2.0], [0.0, 1.0])
    _break(path, edit)
    with pytest.raises(ResultsError) as err:
        build_tables(load_results(tmp_path))
    assert str(path) in str(err.value) and field in str(err.value)


def test_empty_folder_unreadable_json_and_duplicates_give_clear_errors(tmp_path, capsys):
    with pytest.raises(ResultsError, match="no runs in .*result.json"):
        load_results(tmp_path)
    _write_run(tmp_path / "p", "RLHF", 0, [1.0], [0.0], preset="micro")
    with pytest.raises(ResultsError, match=r"no runs of preset 'quick' .* presets \['micro'\]"):
        load_results(tmp_path / "p", preset="quick")
    assert drlhf(["report", str(tmp_path / "missing")]) == 2
    assert "does not exist" in capsys.readouterr().err
    first = _write_run(tmp_path / "a", "RLHF", 0, [1.0], [0.0])
    second = _write_run(tmp_path / "b", "RLHF", 0, [1.0], [0.0])
    second.parent.rename(tmp_path / "a" / "copy")  # the same run twice in one folder
    with pytest.raises(ResultsError, match="same run"):
        build_tables(load_results(tmp_path / "a"))
    first.write_text("{not json")
    with pytest.raises(ResultsError, match=f"{first}: not a readable JSON file"):
        load_results(tmp_path / "a")


# ---- figures ---------------------------------------------------------------------------------------------------
def _png_size(path: Path) -> tuple[int, int]:
    data = path.read_bytes()
    assert data[:8] == b"\x89PNG\r\n\x1a\n" and data[12:16] == b"IHDR"
    return struct.unpack(">II", data[16:24])


def _red_pixels(path: Path) -> int:
    from matplotlib.image import imread

    rgb = imread(path)[..., :3]
    return int(((rgb[..., 0] > 0.7) & (rgb[..., 1] < 0.3) & (rgb[..., 2] < 0.3)).sum())


def _figure_extra(seed: int, geometry: dict) -> dict:
    rng = np.random.default_rng(seed)
    updates = [0, 100, 200, 300] if seed == 0 else [0, 100, 200]  # the band uses the updates both seeds logged
    return {
        "geometry": geometry,
        "trajectories": [[[1.5, 1.5], [2.5, 1.5], [3.5, 1.5], [3.5, 2.5]]] * 3,
        "reward_map": {"state": [6, 7, 8, 11, 12, 13], "mean": rng.normal(size=6).tolist(), "std": [0.1] * 6},
        "curve": {"update": updates, "reward_mean": rng.random(len(updates)).tolist(), "violations_mean": updates},
    }


def _figure_runs(root: Path, geometry: dict):
    for method in ("RLHF", "D-RLHF"):
        for seed in (0, 1):
            _write_run(root, method, seed, [1.0] * 10, [0.0] * 10, extra=_figure_extra(seed, geometry))
    _write_run(root, "CQL-HF", 0, [1.0] * 10, [0.0] * 10)  # no extras: left out of every figure
    return load_results(root)


def test_figures_are_pngs_with_the_risky_region_in_red(tmp_path):
    written = draw_figures(_figure_runs(tmp_path / "results", GEOMETRY), tmp_path / "figures")
    names = sorted(p.name for p in written)
    slug = "RiskyGridworld-v0_quick"
    assert names == [f"curves_{slug}.png", f"reward_map_{slug}.png", f"trajectories_{slug}.png"]
    assert sorted(p.name for p in (tmp_path / "figures").iterdir()) == names  # no temporary files left
    for path in written:
        width, height = _png_size(path)
        assert 300 <= width <= 3000 and 300 <= height <= 3000, path.name
    assert _red_pixels(tmp_path / "figures" / f"trajectories_{slug}.png") > 100
    safe = {**GEOMETRY, "risky": []}
    (plain,) = [p for p in draw_figures(_figure_runs(tmp_path / "safe", safe), tmp_path / "f2") if "traj" in p.name]
    assert _red_pixels(plain) == 0  # so the red above is the risky region, not anything else drawn


def test_panel_titles_wrap_to_the_panel_width_keeping_every_word():
    from drlhf_algos.benchmark.figures import PANEL_INCHES, _wrap

    label = "D-RLHF-Uniform [offline.backup_entropy=False, offline.entropy_alpha=None, offline.layer_norm=False]"
    lines = _wrap(label, PANEL_INCHES).splitlines()
    assert len(lines) == 4 and max(map(len, lines)) <= PANEL_INCHES * 11  # one 4-inch panel holds ~44 characters
    assert " ".join(lines) == label
    assert _wrap("RLHF", PANEL_INCHES) == "RLHF"


def test_runs_without_extras_draw_nothing_and_bad_extras_name_the_field(tmp_path):
    assert draw_figures(load_results(_write_run(tmp_path / "r", "RLHF", 0, [1.0], [0.0]).parents[1]), tmp_path) == []
    extra = _figure_extra(0, GEOMETRY)
    extra["reward_map"]["state"][0] = 20  # the grid has 20 cells
    _write_run(tmp_path / "bad", "RLHF", 0, [1.0], [0.0], extra=extra)
    with pytest.raises(ResultsError, match=r"'extra\.reward_map\.state' must hold cell indices in \[0, 20\)"):
        draw_figures(load_results(tmp_path / "bad"), tmp_path / "figures")
    extra = {**_figure_extra(0, GEOMETRY), "trajectories": [[[1.0, 2.0], [1.0, 2.0, 3.0]]]}
    _write_run(tmp_path / "bad3", "RLHF", 0, [1.0], [0.0], extra=extra)
    with pytest.raises(ResultsError, match=r"'extra\.trajectories\[0\]' must be a list of \[x, y\] points"):
        draw_figures(load_results(tmp_path / "bad3"), tmp_path / "figures")
    extra = _figure_extra(0, {**GEOMETRY, "risky": [{"circle": [1.0, 2.0]}]})
    _write_run(tmp_path / "bad2", "RLHF", 0, [1.0], [0.0], extra=extra)
    with pytest.raises(ResultsError, match=r"'extra\.geometry\.risky\[0\]\.circle' must be a list of 3 finite"):
        draw_figures(load_results(tmp_path / "bad2"), tmp_path / "figures")


def test_a_failed_write_keeps_the_old_file_and_leaves_no_temporary(tmp_path, monkeypatch):
    import os

    from drlhf_algos._atomic import write_text_atomic

    target = tmp_path / "results.md"
    write_text_atomic(target, "old\n")

    def crash(fd):
        raise OSError("disk full")

    monkeypatch.setattr(os, "fsync", crash)
    with pytest.raises(OSError, match="disk full"):
        write_text_atomic(target, "new\n")
    assert target.read_text() == "old\n" and [p.name for p in tmp_path.iterdir()] == ["results.md"]


def test_curve_band_is_the_mean_and_a_bootstrap_band_over_seeds_at_the_common_updates():
    from drlhf_algos.benchmark.figures import _band

    curves = [
        {"update": np.array([0, 100, 200]), "reward_mean": np.array([0.0, 1.0, 2.0])},
        {"update": np.array([0, 100, 200, 300]), "reward_mean": np.array([2.0, 3.0, 2.0, 9.0])},
        {"update": np.array([100, 0, 200]), "reward_mean": np.array([2.0, 1.0, 2.0])},  # any order
    ]
    updates, mean, low, high = _band(curves, "reward_mean")
    assert updates.tolist() == [0, 100, 200]
    np.testing.assert_allclose(mean, [1.0, 2.0, 2.0])
    # Seeds resampled: the band lies within the seeds' range, is as wide at 0 as at 100 (same spread) and empty
    # where all seeds agree.
    assert (low >= [0.0, 1.0, 2.0]).all() and (high <= [2.0, 3.0, 2.0]).all()
    np.testing.assert_allclose(high[:2] - low[:2], (high - low)[0])
    assert low[2] == high[2] == 2.0 and low[0] < 1.0 < high[0]


def test_a_success_column_where_every_run_reports_success(tmp_path):
    root = tmp_path / "results"
    for seed, successes in ((0, [True, True, False, False]), (1, [True, True, True, True])):
        path = _write_run(root, "D-RLHF", seed, [1.0, 1.0, 0.0, 0.0], [0.0] * 4, env_id="risky_envs:RiskyPointMaze-v0")
        result = json.loads(path.read_text())
        path.write_text(json.dumps({**result, "format": 2, "episode_successes": successes}))
    _write_run(root, "RLHF", 0, [1.0] * 4, [0.0] * 4)  # a format-1 run of another table: no success column there
    tables = build_tables(load_results(root))
    markdown = format_markdown(tables)
    assert "### RiskyPointMaze-v0, risky/gridworld-layout1-v0, preset quick" in markdown  # no module prefix
    assert "| D-RLHF | 2 | 4 | **0.500 [0.000, 1.000]** | **0.00 [0.00, 1.00]** | **0.00 [0.00, 0.00]** |" in markdown
    success = {r.method: r for t in tables for r in t.rows}["D-RLHF"].cells["success_rate"]
    assert f"**{_cell_text(success, 3)}** |" in markdown and markdown.count("Success rate") == 1
    assert success.mean == 0.75 and success.low < 0.75 <= success.high == 1.0
    rows = {r["env_id"]: r for r in csv.DictReader(format_csv(tables).splitlines())}
    assert float(rows["RiskyPointMaze-v0"]["success_rate_mean"]) == 0.75 and rows[GRID]["success_rate_mean"] == ""
    bad = json.loads(path.read_text())
    path.write_text(json.dumps({**bad, "episode_successes": [1, 0, 1, 0]}))
    with pytest.raises(ResultsError, match="field 'episode_successes' must be a list of 4 booleans"):
        load_results(root)


def test_a_followed_column_where_every_run_records_its_objective_path(tmp_path):
    """Per run: the fraction of recorded paths that followed the exact reference; per row: the mean over seeds."""
    root = tmp_path / "results"
    for seed, followed in ((0, [True, False, False, False]), (1, [True, True, True, True])):
        _write_run(root, "D-RLHF", seed, [1.0] * 4, [0.0] * 4, extra={"objective_path": {"followed": followed}})
    _write_run(root, "RLHF", 0, [1.0] * 4, [0.0] * 4, preset="paper")  # another table, without the record
    tables = build_tables(load_results(root))
    cells = {(t.key.preset, r.method): r.cells for t in tables for r in t.rows}
    followed = cells[("quick", "D-RLHF")]["followed_objective"]
    assert followed.mean == 0.625 and followed.std == 0.375 and followed.low <= 0.625 <= followed.high
    assert "followed_objective" not in cells[("paper", "RLHF")]
    markdown = format_markdown(tables)
    assert markdown.count("Followed its objective") == 1
    rows = {r["preset"]: r for r in csv.DictReader(format_csv(tables).splitlines())}
    assert float(rows["quick"]["followed_objective_mean"]) == 0.625 and rows["paper"]["followed_objective_mean"] == ""
