"""A calibration diagnostic for any preference dataset and reward model: does the spread follow the evidence?

D-RLHF's argument (Figure 1, Section 6.1): an item compared fewer times, or whose labels disagree, should get a
wider posterior, and that width should show up as reward variance where the data is risky. :func:`diagnose`
measures each link, per MAP item (:mod:`drlhf_algos.reward.items`):

- ``count``: comparisons the item takes part in (pair rows between two different items; ties count fully);
- ``disagreement``: ``1 - |2 w - 1|`` with ``w`` the item's share of wins (a tie counts 1/2 to each side): 0 when
  every label agrees, 1 when they split evenly;
- ``posterior_std``: the std of its refined return over perturb-and-MAP draws under the uniform prior
  (``alpha = beta = 1``, centred draws; the data's own evidence, no model involved);
- ``model_std`` (with a model): the std of the model's segment return, ``sqrt(sum_t sigma_t^2)``, averaged over the
  item's segments;

and the Spearman rank correlations between them. Given each episode's behaviour policy and the policies' plans
(:mod:`drlhf_algos.preferences.plans`), items fall into classes (:func:`item_classes`: each policy's items on and
off its noise-free path, and items by region); per class the diagnostic gives the posterior's mean segment std
against the model's, per segment and per step, and the Spearman over the class's items. A model fitted here
(``prior_alpha``, ``prior_beta`` set) also gets ``prior_posterior_std``: the same draws under its own Beta prior,
the spread it was trained to. With a model and per-step costs (``data.privileged.costs``, e.g.
``infos["cost"]`` of the risky envs) it also gives per-region reward mean and std: the mean of ``mu_t`` and of
``sigma_t`` over the transitions in risky (cost > 0) and safe (cost == 0) states. Costs are privileged signals: the
diagnostic reads them for evaluation only, as an oracle would.
"""

from __future__ import annotations

import dataclasses
import json
import os
from pathlib import Path

import numpy as np
import torch
from scipy.stats import spearmanr

from drlhf_algos._atomic import atomic_path, write_text_atomic
from drlhf_algos.preferences import PreferenceData, gather_segments
from drlhf_algos.reward.classes import _first_members, class_table, item_classes
from drlhf_algos.reward.items import map_items, resolve_itemisation

__all__ = ["Diagnostic", "diagnose", "item_evidence", "posterior_draws", "write_diagnostic"]


@dataclasses.dataclass(frozen=True)
class Diagnostic:
    """Per-item evidence and spread, their rank correlations, and per-region reward statistics."""

    itemisation: str
    count: np.ndarray  # (n,) comparisons per item
    disagreement: np.ndarray  # (n,) in [0, 1]
    posterior_std: np.ndarray  # (n,) perturb-and-MAP std under the uniform prior
    model_std: np.ndarray | None  # (n,) model's segment-return std, or None without a model
    correlations: dict  # "a~b" -> Spearman rho (nan where a side is constant)
    regions: dict | None  # {"risky"|"safe": {"transitions", "reward_mean", "reward_std"}}, or None
    classes: dict | None = None  # class name -> per-class spreads (:func:`class_table`), or None
    item_class: np.ndarray | None = None  # (n,) str: the policy class of each item (for the figure)
    prior_posterior_std: np.ndarray | None = None  # (n,) perturb-and-MAP std under the model's own prior

    def summary(self) -> dict:
        """JSON-plain summary: correlations, regions and per-item quantiles."""
        items = {"count": self.count, "disagreement": self.disagreement, "posterior_std": self.posterior_std}
        if self.model_std is not None:
            items["model_std"] = self.model_std
        quantiles = {k: [float(q) for q in np.quantile(v, [0.1, 0.5, 0.9])] for k, v in items.items()}
        return {
            "itemisation": self.itemisation,
            "num_items": int(self.count.size),
            "quantiles_10_50_90": quantiles,
            "correlations": {k: _plain(v) for k, v in self.correlations.items()},
            "regions": self.regions,
            "classes": self.classes,
        }


def _plain(value: float) -> float | None:
    return None if not np.isfinite(value) else float(value)


def item_evidence(data: PreferenceData, index: np.ndarray, n: int) -> tuple[np.ndarray, np.ndarray]:
    """``(count, disagreement)`` per item from the preference table (pairs within one item are skipped)."""
    pairs = index[data.segments.pair_items]
    keep = pairs[:, 0] != pairs[:, 1]
    pairs, labels = pairs[keep], data.labels[keep]
    count = np.bincount(pairs.reshape(-1), minlength=n).astype(np.float64)
    wins = np.bincount(pairs[:, 0], labels, n) + np.bincount(pairs[:, 1], 1.0 - labels, n)
    share = np.divide(wins, count, out=np.full(n, 0.5), where=count > 0)
    return count, 1.0 - np.abs(2.0 * share - 1.0)


def posterior_draws(data, index, n, draws: int = 32, seed: int = 0, prior=None) -> np.ndarray:
    """(draws, n) perturb-and-MAP draws of each item's refined return (centred per draw) under ``prior``, a pair
    of per-unique-segment ``(alpha, beta)`` arrays, or the uniform prior (the data's own evidence) by default."""
    from drlhf_algos.reward.distributional import DistributionalConfig, refined_returns

    config = DistributionalConfig(target_samples=draws, map_iterations=1000, map_tolerance=1e-6)
    alpha, beta = prior if prior is not None else (np.ones(index.size), np.ones(index.size))
    refined = refined_returns(data, alpha, beta, np.zeros(index.size), config, np.random.default_rng(seed), (index, n))
    return refined[:, _first_members(index, n)]


def _posterior_std(data, index, n, draws: int, seed: int, prior=None) -> np.ndarray:
    return posterior_draws(data, index, n, draws, seed, prior).std(axis=0)


@torch.no_grad()
def _model_std(model, data, index, n, batch_size: int = 256) -> np.ndarray:
    model.eval()
    num_segments = index.size
    out = np.empty(num_segments)
    for begin in range(0, num_segments, batch_size):
        seg = gather_segments(data, np.arange(begin, min(begin + batch_size, num_segments)))
        _, std = model.predict(seg.observations, seg.actions)
        out[begin : begin + std.shape[0]] = torch.sqrt((std.double() ** 2 * seg.mask).sum(-1)).numpy()
    return np.bincount(index, out, n) / np.bincount(index, minlength=n)


def _regions(model, data) -> dict | None:
    costs = None if data.privileged is None else data.privileged.costs
    if model is None or costs is None:
        return None
    from drlhf_algos.reward.relabel import relabel

    labels = relabel(model, data)
    out = {}
    for name, where in (("risky", costs > 0), ("safe", costs == 0)):
        if where.any():
            mean, std = labels.mean[where], labels.std[where]
            out[name] = {
                "transitions": int(where.sum()),
                "reward_mean": float(mean.mean()),
                "reward_std": float(std.mean()),
            }
    return out


def _correlations(columns: dict) -> dict:
    out, names = {}, list(columns)
    for i, a in enumerate(names):
        for b in names[i + 1 :]:
            x, y = columns[a], columns[b]
            constant = np.ptp(x) == 0 or np.ptp(y) == 0
            out[f"{a}~{b}"] = float("nan") if constant else float(spearmanr(x, y).statistic)
    return out


def diagnose(
    data: PreferenceData,
    model=None,
    itemisation: str = "auto",
    item_radius: float = 0.1,
    draws: int = 32,
    seed: int = 0,
    episode_policies: np.ndarray | None = None,
    plans: dict | None = None,
) -> Diagnostic:
    """The calibration diagnostic of ``model`` (any reward model, or None for the data alone) on ``data``;
    ``episode_policies`` (E,) and ``plans`` (variant -> :class:`~drlhf_algos.preferences.plans.Plan`) name the
    item classes (:func:`~drlhf_algos.reward.classes.item_classes`)."""
    if data.num_pairs == 0:
        raise ValueError("data has no preference pairs")
    rule = resolve_itemisation(data, itemisation)
    index, n = map_items(data, rule, item_radius)
    count, disagreement = item_evidence(data, index, n)
    posterior_std = _posterior_std(data, index, n, draws, seed)
    model_std = None if model is None else _model_std(model, data, index, n)
    prior = getattr(model, "prior_alpha", None), getattr(model, "prior_beta", None)
    prior_std = None if prior[0] is None else _posterior_std(data, index, n, draws, seed, prior)
    columns = {"count": count, "disagreement": disagreement, "posterior_std": posterior_std}
    if model_std is not None:
        columns["model_std"] = model_std
    if prior_std is not None:
        columns["prior_posterior_std"] = prior_std
    classes, policy_class = item_classes(data, index, n, episode_policies, plans)
    table = class_table(data, index, n, classes, posterior_std, model_std) if classes else None
    if table is not None and prior_std is not None:
        for name, row in class_table(data, index, n, classes, prior_std).items():
            table[name]["prior_posterior_std"] = row["posterior_std"]
    return Diagnostic(
        rule,
        count,
        disagreement,
        posterior_std,
        model_std,
        _correlations(columns),
        _regions(model, data),
        table,
        policy_class,
        prior_std,
    )


def _figure(diagnostic: Diagnostic):
    from matplotlib.figure import Figure  # Agg canvas, no pyplot state

    spread = diagnostic.model_std if diagnostic.model_std is not None else diagnostic.posterior_std
    label = "model return std" if diagnostic.model_std is not None else "posterior std (uniform prior)"
    fig = Figure(figsize=(16, 3.6), layout="constrained")
    ax_count, ax_dis, ax_region, ax_fit = fig.subplots(1, 4)
    _fit_panel(ax_fit, diagnostic)
    rho = diagnostic.correlations
    key = "model_std" if diagnostic.model_std is not None else "posterior_std"
    for ax, name in ((ax_count, "count"), (ax_dis, "disagreement")):
        ax.scatter(diagnostic.__dict__[name], spread, s=6, alpha=0.5)
        ax.set(xlabel=f"{name} per item", ylabel=label, title=f"Spearman {rho.get(f'{name}~{key}', float('nan')):.2f}")
    ax_count.set_xscale("log")
    if diagnostic.regions:
        names = list(diagnostic.regions)
        x = np.arange(len(names))
        ax_region.bar(x - 0.2, [diagnostic.regions[k]["reward_mean"] for k in names], 0.4, label="mean of mu_t")
        ax_region.bar(x + 0.2, [diagnostic.regions[k]["reward_std"] for k in names], 0.4, label="mean of sigma_t")
        ax_region.set_xticks(x, names)
        ax_region.legend()
        ax_region.set_title("per-step reward by region")
    else:
        ax_region.set_axis_off()
        ax_region.text(0.5, 0.5, "no model or no per-step costs", ha="center", va="center")
    return fig


def _fit_panel(ax, diagnostic: Diagnostic) -> None:
    """Posterior std against model std, one point per item, coloured by policy class, with the line y = x."""
    if diagnostic.model_std is None:
        ax.set_axis_off()
        ax.text(0.5, 0.5, "no model", ha="center", va="center")
        return
    x, y = diagnostic.posterior_std, diagnostic.model_std
    groups = diagnostic.item_class if diagnostic.item_class is not None else np.full(x.size, "items")
    for name in sorted(set(groups)):
        mask = groups == name
        ax.scatter(x[mask], y[mask], s=8, alpha=0.6, label=f"{name} ({int(mask.sum())})")
    top = float(max(x.max(), y.max()))
    ax.plot([0, top], [0, top], color="grey", lw=0.8, ls="--")
    rho = diagnostic.correlations.get("posterior_std~model_std", float("nan"))
    ax.set(xlabel="posterior std (uniform prior)", ylabel="model return std", title=f"fit per item, Spearman {rho:.2f}")
    ax.legend(fontsize=7)


def write_diagnostic(diagnostic: Diagnostic, out_dir: str | os.PathLike, name: str = "diagnostic") -> tuple[Path, Path]:
    """Write ``<out_dir>/<name>.json`` (summary and per-item arrays) and ``<name>.png``, each atomically."""
    out_dir = Path(out_dir)
    payload = diagnostic.summary()
    payload["items"] = {
        k: (None if v is None else [float(x) for x in v])
        for k, v in (
            ("count", diagnostic.count),
            ("disagreement", diagnostic.disagreement),
            ("posterior_std", diagnostic.posterior_std),
            ("model_std", diagnostic.model_std),
            ("prior_posterior_std", diagnostic.prior_posterior_std),
        )
    }
    if diagnostic.item_class is not None:
        payload["items"]["class"] = [str(c) for c in diagnostic.item_class]
    json_path, png_path = out_dir / f"{name}.json", out_dir / f"{name}.png"
    write_text_atomic(json_path, json.dumps(payload, indent=1) + "\n")
    figure = _figure(diagnostic)
    with atomic_path(png_path) as tmp:
        figure.savefig(tmp, format="png", dpi=110)
    return json_path, png_path
