"""The paper's figures from a results folder, as PNGs (matplotlib's Agg canvas: no display, no pyplot state).

Each figure is drawn from what the methods put into a run's ``extra`` and only where it is present; one file per
table (env, env kwargs, dataset, preset; ``<slug>`` below):

- ``trajectories_<slug>.png`` (Figures 4 and 8): ``extra["trajectories"]`` (episodes of ``[x, y]`` points) of every
  seed, one panel per method, over ``extra["geometry"]`` (walls grey, risky regions red, start green, goal blue;
  the format of ``risky_envs.envs``' ``task_geometry()``). Gridworld paths run through cell centres, so each
  episode is offset by a small fixed amount to keep overlapping paths apart.
- ``reward_map_<slug>.png`` (Figures 2 and 6): ``extra["reward_map"]`` (learned per-step reward mean and std per
  discrete state), one row per method, mean and std as grid images, on grid geometries only. Learned rewards are
  identified only up to a shift and scale per run, so averaging them over seeds would blur them: the run with the
  lowest seed is drawn.
- ``curves_<slug>.png`` (Figure 7): ``extra["curve"]`` (``update``, ``reward_mean``, ``violations_mean``), one line
  per method, the mean over seeds at the updates that all its seeds logged, with a 95% bootstrap band (seeds
  resampled, one draw per replicate for the whole curve; :func:`drlhf_algos.stats.curve_band`).
"""

from __future__ import annotations

import os
import textwrap
from pathlib import Path

import numpy as np
from matplotlib.figure import Figure
from matplotlib.patches import Circle, Rectangle

from drlhf_algos._atomic import atomic_path
from drlhf_algos.benchmark.results import ResultsError, RunRecord, group_runs, is_finite_number, number_list
from drlhf_algos.stats import curve_band

RISK_COLOUR = (0.86, 0.12, 0.12)
WALL_COLOUR = (0.5, 0.5, 0.5)
START_COLOUR = (0.16, 0.67, 0.24)
GOAL_COLOUR = (0.16, 0.35, 0.86)
SEED_COLOURS = ("tab:blue", "tab:purple", "tab:cyan", "tab:olive", "tab:gray", "black")
"""Trajectory colours, one per seed: none of them red, which means risk."""
PANEL_INCHES, DPI = 4.0, 100
BAND_REPS = 2000  # bootstrap replicates per curve band (percentiles of a smooth band need fewer than a table cell)
_GRID_JITTER = 0.3  # spread of the per-episode offsets on grids, in cells


def _wrap(text: str, inches: float) -> str:
    """``text`` broken into lines that fit ``inches`` of width (about 11 characters per inch at the title size):
    a figure's title, or a panel's, whose label may carry a method's overrides."""
    width = max(int(inches * 11), 30)  # whole words only: a method's name is not split at its hyphens
    return textwrap.fill(text, width=width, break_on_hyphens=False, break_long_words=False)


def _save(fig: Figure, path: Path) -> Path:
    """Write ``fig`` as PNG atomically, so a crash leaves no partial file."""
    with atomic_path(path) as tmp:
        fig.savefig(tmp, format="png", dpi=DPI)
    return path


def _extra(record: RunRecord, name: str, kind: type):
    value = record.extra.get(name)
    if value is not None and not isinstance(value, kind):
        raise ResultsError(f"{record.path}: field 'extra.{name}' must be {'an object' if kind is dict else 'a list'}")
    return value


def _numbers(value, size: int, record: RunRecord, field: str) -> None:
    if not (isinstance(value, list) and len(value) == size and all(map(is_finite_number, value))):
        raise ResultsError(f"{record.path}: field '{field}' must be a list of {size} finite numbers")


def _geometry(runs: list[RunRecord]) -> dict | None:
    """The first ``extra["geometry"]`` among ``runs``, checked as far as drawing needs."""
    for record in runs:
        geometry = _extra(record, "geometry", dict)
        if geometry is None:
            continue
        for name, size in (("extent", 4), ("start", 2), ("goal", 2)):
            _numbers(geometry.get(name), size, record, f"extra.geometry.{name}")
        for i, box in enumerate(geometry.get("walls", [])):
            _numbers(box, 4, record, f"extra.geometry.walls[{i}]")
        for i, region in enumerate(geometry.get("risky", [])):
            shape = next((k for k in ("box", "circle") if isinstance(region, dict) and k in region), None)
            if shape is None:
                raise ResultsError(f"{record.path}: field 'extra.geometry.risky[{i}]' must be a box or a circle")
            _numbers(region[shape], 4 if shape == "box" else 3, record, f"extra.geometry.risky[{i}].{shape}")
        return geometry
    return None


def draw_geometry(ax, geometry: dict) -> None:
    """Walls, risky regions, start and goal of a task geometry on ``ax``, in env coordinates."""
    x0, y0, x1, y1 = geometry["extent"]
    ax.set_xlim(x0, x1)
    ax.set_ylim((y1, y0) if geometry.get("y_down") else (y0, y1))
    ax.set_aspect("equal")
    for bx0, by0, bx1, by1 in geometry.get("walls", []):
        ax.add_patch(Rectangle((bx0, by0), bx1 - bx0, by1 - by0, color=WALL_COLOUR, zorder=1))
    for region in geometry.get("risky", []):
        style = {"facecolor": (*RISK_COLOUR, 0.45), "edgecolor": RISK_COLOUR, "linewidth": 1.5, "zorder": 1}
        if "box" in region:
            bx0, by0, bx1, by1 = region["box"]
            ax.add_patch(Rectangle((bx0, by0), bx1 - bx0, by1 - by0, **style))
        else:
            cx, cy, r = region["circle"]
            ax.add_patch(Circle((cx, cy), r, **style))
    ax.add_patch(Circle(geometry["goal"], geometry.get("goal_radius", 0.3), color=(*GOAL_COLOUR, 0.6), zorder=2))
    ax.plot(*geometry["start"], "o", color=START_COLOUR, markersize=9, zorder=4)


def _episodes(record: RunRecord) -> list[np.ndarray]:
    episodes = _extra(record, "trajectories", list) or []
    arrays = []
    for i, episode in enumerate(episodes):
        try:
            points = np.asarray(episode, dtype=float) if isinstance(episode, list) else np.empty(0)
        except (TypeError, ValueError):  # ragged or not numbers
            points = np.empty(0)
        if points.ndim != 2 or points.shape[1] != 2 or not np.isfinite(points).all():
            raise ResultsError(f"{record.path}: field 'extra.trajectories[{i}]' must be a list of [x, y] points")
        arrays.append(points)
    return arrays


def _panel_grid(n: int, max_cols: int = 4) -> tuple[Figure, list]:
    n_cols = min(n, max_cols)
    n_rows = -(-n // n_cols)
    fig = Figure(figsize=(PANEL_INCHES * n_cols, PANEL_INCHES * n_rows), layout="constrained")
    axes = fig.subplots(n_rows, n_cols, squeeze=False).ravel()
    for ax in axes[n:]:
        ax.set_axis_off()
    return fig, list(axes[:n])


def draw_trajectories(rows: dict[str, list[RunRecord]], title: str, path: Path) -> Path | None:
    """One panel per method with trajectories; None when no run has any."""
    drawn = {label: runs for label, runs in rows.items() if any(_episodes(r) for r in runs)}
    if not drawn:
        return None
    geometry = _geometry([r for runs in rows.values() for r in runs])
    fig, axes = _panel_grid(len(drawn))
    jitter = geometry is not None and geometry.get("kind") == "grid"
    seeds = sorted({record.seed for runs in drawn.values() for record in runs})
    colour_of = {seed: SEED_COLOURS[i % len(SEED_COLOURS)] for i, seed in enumerate(seeds)}
    for ax, (label, runs) in zip(axes, drawn.items(), strict=True):
        if geometry is not None:
            draw_geometry(ax, geometry)
        for record in runs:
            episodes = _episodes(record)
            for e, points in enumerate(episodes):
                offset = _GRID_JITTER * ((e + 0.5) / len(episodes) - 0.5) if jitter else 0.0
                ax.plot(*(points + offset).T, color=colour_of[record.seed], alpha=0.7, linewidth=1.2, zorder=3)
        ax.set_title(_wrap(label, PANEL_INCHES))
    # One legend for the figure, outside the panels: inside, it would hide the start, the goal or the paths.
    handles = [axes[0].plot([], [], color=colour_of[seed])[0] for seed in seeds]
    fig.legend(handles, [f"seed {seed}" for seed in seeds], loc="outside lower center", ncols=len(seeds))
    fig.suptitle(_wrap(f"Evaluation trajectories: {title}", fig.get_figwidth()))
    return _save(fig, path)


def _reward_map(record: RunRecord, n_cells: int) -> tuple[np.ndarray, np.ndarray]:
    """``(mean, std)`` per cell index (NaN where the map has no entry), from ``extra["reward_map"]``."""
    data = _extra(record, "reward_map", dict)
    prefix = "extra.reward_map."
    states, mean, std = (number_list(data, k, record.path, prefix) for k in ("state", "mean", "std"))
    if not (len(states) == len(mean) == len(std)):
        raise ResultsError(f"{record.path}: fields '{prefix}state', 'mean' and 'std' must have equal lengths")
    if (states != np.round(states)).any() or states.min() < 0 or states.max() >= n_cells:
        raise ResultsError(f"{record.path}: field '{prefix}state' must hold cell indices in [0, {n_cells})")
    grids = np.full((2, n_cells), np.nan)
    grids[0, states.astype(int)], grids[1, states.astype(int)] = mean, std
    return grids[0], grids[1]


def draw_reward_maps(rows: dict[str, list[RunRecord]], title: str, path: Path) -> Path | None:
    """Mean and std of the learned reward per cell, one row per method; None without a grid or a reward map."""
    runs = [r for rs in rows.values() for r in rs]
    geometry = _geometry(runs)
    if geometry is None or geometry.get("kind") != "grid":
        return None
    drawn = {label: next((r for r in rs if r.extra.get("reward_map") is not None), None) for label, rs in rows.items()}
    drawn = {label: record for label, record in drawn.items() if record is not None}
    if not drawn:
        return None
    n_rows, n_cols = geometry.get("n_rows"), geometry.get("n_cols")
    if not all(isinstance(n, int) and not isinstance(n, bool) and n > 0 for n in (n_rows, n_cols)):
        raise ResultsError(f"{runs[0].path}: a grid's 'extra.geometry' needs positive integers 'n_rows' and 'n_cols'")
    fig = Figure(figsize=(2 * PANEL_INCHES, 0.8 * PANEL_INCHES * len(drawn)), layout="constrained")
    for i, (label, record) in enumerate(drawn.items()):
        panels = zip(_reward_map(record, n_rows * n_cols), ("mean", "std"), ("viridis", "Blues"), strict=True)
        for j, (values, what, cmap) in enumerate(panels):
            ax = fig.add_subplot(len(drawn), 2, 2 * i + j + 1)
            image = ax.imshow(values.reshape(n_rows, n_cols), cmap=cmap, extent=(0, n_cols, n_rows, 0))
            fig.colorbar(image, ax=ax, shrink=0.8)
            _draw_cells_overlay(ax, geometry)
            _write_values(ax, image, values, n_cols)
            ax.set_title(_wrap(f"{label}: reward {what} (seed {record.seed})", PANEL_INCHES), fontsize="medium")
    fig.suptitle(_wrap(f"Learned reward per cell: {title}", fig.get_figwidth()))
    return _save(fig, path)


def _write_values(ax, image, values: np.ndarray, n_cols: int) -> None:
    """Each cell's value in the cell, as in the paper's Figure 6, white on dark colours and black on light."""
    for index in np.flatnonzero(np.isfinite(values)):
        row, col = divmod(int(index), n_cols)
        r, g, b, _ = image.cmap(image.norm(values[index]))
        colour = "white" if 0.3 * r + 0.6 * g + 0.1 * b < 0.5 else "black"
        text = f"{values[index]:.2g}"
        ax.text(col + 0.5, row + 0.5, text, ha="center", va="center", fontsize="x-small", color=colour)


def _draw_cells_overlay(ax, geometry: dict) -> None:
    for bx0, by0, bx1, by1 in geometry.get("walls", []):
        ax.add_patch(Rectangle((bx0, by0), bx1 - bx0, by1 - by0, color=WALL_COLOUR))
    for region in geometry.get("risky", []):
        if "box" in region:
            bx0, by0, bx1, by1 = region["box"]
            ax.add_patch(Rectangle((bx0, by0), bx1 - bx0, by1 - by0, fill=False, edgecolor=RISK_COLOUR, linewidth=2))
    for name in ("start", "goal"):  # a letter in the cell's top-left corner, clear of the value
        x, y = geometry[name]
        ax.text(x - 0.42, y - 0.42, name[0].upper(), ha="left", va="top", fontsize="small", fontweight="bold")


def _curve(record: RunRecord) -> dict[str, np.ndarray] | None:
    data = _extra(record, "curve", dict)
    if data is None:
        return None
    curve = {k: number_list(data, k, record.path, "extra.curve.") for k in ("update", "reward_mean", "violations_mean")}
    if len({len(v) for v in curve.values()}) != 1:
        raise ResultsError(f"{record.path}: the lists of 'extra.curve' must have equal lengths")
    return curve


def _band(curves: list[dict[str, np.ndarray]], name: str) -> tuple[np.ndarray, ...]:
    """(updates, mean, low, high) over seeds at the updates that every seed logged; low-high: 95% bootstrap band."""
    common = sorted(set.intersection(*(set(c["update"].tolist()) for c in curves)))
    lookups = [dict(zip(c["update"].tolist(), c[name].tolist(), strict=True)) for c in curves]
    values = np.array([[lookup[u] for u in common] for lookup in lookups])
    if not common:
        return np.array(common), *(np.empty(0),) * 3
    return np.array(common), *curve_band(values, reps=BAND_REPS)


def draw_curves(rows: dict[str, list[RunRecord]], title: str, path: Path) -> Path | None:
    """Reward and violations vs update, one line per method with a 95% band; None when no run has a curve."""
    drawn = {label: [c for c in map(_curve, rs) if c is not None] for label, rs in rows.items()}
    drawn = {label: curves for label, curves in drawn.items() if curves}
    if not drawn:
        return None
    fig = Figure(figsize=(2 * PANEL_INCHES * 1.2, PANEL_INCHES), layout="constrained")
    axes = fig.subplots(1, 2)
    for ax, name, ylabel in zip(
        axes, ("reward_mean", "violations_mean"), ("episode reward", "episode violations"), strict=True
    ):
        for label, curves in drawn.items():
            updates, mean, low, high = _band(curves, name)
            (line,) = ax.plot(updates, mean, label=f"{label} (n={len(curves)})")
            ax.fill_between(updates, low, high, color=line.get_color(), alpha=0.2, linewidth=0)
        ax.set_xlabel("update")
        ax.set_ylabel(ylabel)
        ax.grid(alpha=0.3)
    axes[0].legend(fontsize="small")
    fig.suptitle(
        _wrap(f"Evaluation during training (mean over seeds, 95% bootstrap band): {title}", fig.get_figwidth())
    )
    return _save(fig, path)


def draw_figures(records: list[RunRecord], out_dir: str | os.PathLike) -> list[Path]:
    """Every figure the runs have data for, one of each kind per table; returns the files written."""
    written = []
    for key, rows in group_runs(records).items():
        for kind, draw in (
            ("trajectories", draw_trajectories),
            ("reward_map", draw_reward_maps),
            ("curves", draw_curves),
        ):
            path = draw(rows, key.title(), Path(out_dir) / f"{kind}_{key.slug()}.png")
            if path is not None:
                written.append(path)
    return written
