"""The paper's reward-side mechanism, measured on the Gridworld datasets (Figure 1, Section 6.1, Appendix D.1).

Parts (``--parts``, default all), each printed as a Markdown table and written to ``--out``:

- ``evidence``: per item class (safe, nominal risky = the noise-free risky trajectory, noisy risky), the number of
  MAP items, comparisons per item and the perturb-and-MAP posterior std under the uniform prior, per itemisation.
- ``prior``: alpha + beta of the Beta-prior network (quick preset) against the conjugate per-item count
  ``alpha_0 + beta_0 + comparisons`` (medians per class).
- ``literal``: spread across 16 starts ``r^0 ~ N(0, 1)`` after K plain Eq. 8 iterations (Algorithm 1 line 9 as
  printed), beside the perturb-and-MAP spread, both under the quick Beta prior.
- ``ablation``: D-RLHF (quick preset) with its defaults (content items, centred draws, Beta prior with 2000 steps,
  segment length 8) on every layout, and one change at a time on v1 layout 1, ``--seeds`` seeds: per-path mean, std and
  Monte-Carlo CVaR_0.1 (20000 draws) of the sampled return on the nominal risky and the safe path, and of the risky
  *policy* (a risky-policy episode of the dataset drawn uniformly, noisy ones included, then its per-step rewards),
  and the mean of ``mu_t`` and ``sigma_t`` over risky and safe transitions (cost of the state a step leads to).

Run (the ablation: 44 fits of 40-60 s each on an idle core; finished fits are kept and skipped)::

    export MINARI_DATASETS_PATH=/tmp/minari PYTHONPATH=.
    python results/reward-mechanism/generate.py --out results/reward-mechanism
"""

from __future__ import annotations

import argparse
import collections
import dataclasses
import json
import time
from pathlib import Path

import numpy as np
import torch

from drlhf_algos.config import apply_overrides
from drlhf_algos.methods.presets import DISTRIBUTIONAL
from drlhf_algos.pipeline import fit_reward, relabel_rewards
from drlhf_algos.preferences import from_minari
from drlhf_algos.reward.beta_prior import fit_beta_prior, prior_concentrations
from drlhf_algos.reward.diagnostics import item_evidence
from drlhf_algos.reward.distributional import DistributionalConfig, item_problem, refined_returns
from drlhf_algos.reward.items import map_items
from drlhf_algos.reward.map_update import eq8_iterations

LAYOUTS = {"v1-1": "risky/gridworld/layout1-v1", "v1-2": "risky/gridworld/layout2-v1",
           "v1-3": "risky/gridworld/layout3-v1", "v0-1": "risky/gridworld-layout1-v0"}  # fmt: skip
CLASSES = ("safe", "nominal", "noisy")
# D-RLHF's quick preset as these results were made with it: the energy score at 300 steps (the preset now fits the
# closed-form CRPS at 2000, results/reward-sigma/)
QUICK = dataclasses.replace(DISTRIBUTIONAL["quick"], loss="energy", steps=300, learning_rate=1e-3, weight_decay=1e-4)


def dataset(layout: str, segment_length: int = 8):
    """Preference data of a layout (built from its recipe if missing; another segment length under its own id)."""
    import minari

    from risky_envs.datasets import build
    from risky_envs.datasets.recipe import load_recipe

    recipe = load_recipe(LAYOUTS[layout])
    if segment_length != recipe.segment_length:
        name, version = recipe.dataset_id.rsplit("-v", 1)
        recipe = dataclasses.replace(
            recipe, dataset_id=f"{name}-seg{segment_length}-v{version}", segment_length=segment_length
        )
    if recipe.dataset_id not in minari.list_local_datasets():
        build(recipe)
    return from_minari(recipe.dataset_id)


def episode_classes(data, layout: str) -> np.ndarray:
    """0 safe, 1 nominal risky, 2 noisy risky per episode (the first half of the episodes is the risky policy's);
    nominal: identical to the risky policy's plan, its path with the env's noise off (risky_envs.datasets.plans)."""
    from risky_envs.datasets import noise_free_paths
    from risky_envs.datasets.recipe import load_recipe

    plan = noise_free_paths(load_recipe(LAYOUTS[layout]))["risky"]
    risky = np.arange(data.num_episodes) < data.num_episodes // 2
    o = data.episode_offsets
    nominal = np.array(
        [
            np.array_equal(data.observations[o[e] : o[e + 1]], plan["observations"])
            and np.array_equal(data.actions[o[e] : o[e + 1]], plan["actions"])
            for e in range(data.num_episodes)
        ]
    )
    if not (nominal & risky).any():
        raise ValueError(f"layout {layout}: no risky episode follows the plan")
    return np.where(~risky, 0, np.where(nominal, 1, 2))


def _first_members(index, n):
    first = np.zeros(n, np.int64)
    first[index[::-1]] = np.arange(index.size)[::-1]
    return first


def part_evidence(rows, layout):
    data = dataset(layout)
    cls = episode_classes(data, layout)[data.segments.episodes]
    for rule in ("segment", "content"):
        index, n = map_items(data, rule)
        count, _ = item_evidence(data, index, n)
        ones = np.ones(index.size)
        config = DistributionalConfig(target_samples=64, map_iterations=1000)
        draws = refined_returns(data, ones, ones, np.zeros(index.size), config, np.random.default_rng(0), (index, n))
        first = _first_members(index, n)
        std, item_cls = draws[:, first].std(0), cls[first]
        for c, name in enumerate(CLASSES):
            m = item_cls == c
            rows.append({"layout": layout, "items": rule, "class": name, "n_items": int(m.sum()),
                         "comparisons_per_item": round(float(count[m].mean()), 1),
                         "posterior_std_median": round(float(np.median(std[m])), 2)})  # fmt: skip


def part_prior(rows, layout):
    data = dataset(layout)
    cls = episode_classes(data, layout)[data.segments.episodes]
    items = map_items(data, "content")
    count, _ = item_evidence(data, *items)
    conjugate = (2.0 + count)[items[0]]
    for steps in (300, QUICK.beta_prior.steps):
        start = time.perf_counter()
        model = fit_beta_prior(data, dataclasses.replace(QUICK.beta_prior, steps=steps), 0, items)
        alpha, beta = prior_concentrations(model, data)
        row = {"layout": layout, "prior_steps": steps, "fit_s": round(time.perf_counter() - start, 1)}
        for c, name in enumerate(CLASSES):
            row[f"{name} a+b / conjugate"] = (
                f"{np.median((alpha + beta)[cls == c]):.1f} / {np.median(conjugate[cls == c]):.1f}"
            )
        rows.append(row)


def part_literal(rows, layout):
    data = dataset(layout)
    cls = episode_classes(data, layout)[data.segments.episodes]
    index, n = map_items(data, "content")
    first = _first_members(index, n)
    model = fit_beta_prior(data, QUICK.beta_prior, 0, (index, n))
    alpha_s, beta_s = prior_concentrations(model, data)
    alpha, beta, (winners, losers, weights), _ = item_problem(data, alpha_s, beta_s, index, n)
    starts = np.random.default_rng(0).normal(size=(16, n))
    perturbed = refined_returns(data, alpha_s, beta_s, np.zeros(index.size), DistributionalConfig(target_samples=16),
                                np.random.default_rng(0), (index, n))[:, first]  # fmt: skip
    spreads = {
        f"K={k}": eq8_iterations(winners, losers, weights, alpha, beta, starts, k).std(0) for k in (0, 1, 2, 5, 10)
    }
    spreads["perturb-and-MAP"] = perturbed.std(0)
    for c, name in enumerate(CLASSES):
        m = cls[first] == c
        rows.append(
            {"layout": layout, "class": name, **{k: round(float(np.median(v[m])), 3) for k, v in spreads.items()}}
        )


def _sampled_returns(labels, data, episodes, rng, num=20000) -> np.ndarray:
    """Monte-Carlo returns under the learned reward: an episode drawn uniformly from ``episodes``, then its steps."""
    picks = rng.choice(np.asarray(episodes), size=num)
    out = np.empty(num)
    for episode in np.unique(picks):
        where = picks == episode
        steps = slice(data.episode_offsets[episode], data.episode_offsets[episode + 1])
        noise = rng.standard_normal((int(where.sum()), steps.stop - steps.start))
        out[where] = (labels.mean[steps] + labels.std[steps] * noise).sum(1)
    return out


def _mean_std_cvar(draws: np.ndarray, level: float = 0.1) -> tuple[float, float, float]:
    tail = np.sort(draws)[: int(len(draws) * level)]
    return float(draws.mean()), float(draws.std()), float(tail.mean())


def fit_condition(layout, seed, segment_length=8, overrides=()):
    """One fit of D-RLHF's quick reward model with ``overrides`` (dotted paths into it): path statistics and
    per-region reward statistics."""
    torch.set_num_threads(1)
    data = dataset(layout, segment_length)
    config = apply_overrides(QUICK, dict(overrides), owner="D-RLHF's quick reward model")
    start = time.perf_counter()
    labels = relabel_rewards(fit_reward(data, config, seed), data)
    classes, rng = episode_classes(data, layout), np.random.default_rng(seed)
    out = {"fit_s": time.perf_counter() - start}
    paths = {"risky": [int(np.argmax(classes == 1))], "safe": [int(np.argmax(classes == 0))],
             "risky_policy": np.flatnonzero(classes > 0)}  # fmt: skip
    for name, episodes in paths.items():
        stats = _mean_std_cvar(_sampled_returns(labels, data, episodes, rng))
        out.update(zip((f"{name}_mean", f"{name}_std", f"{name}_cvar"), stats, strict=True))
    costs = data.privileged.costs
    for name, where in (("risky", costs > 0), ("safe", costs == 0)):
        out[f"mu_{name}"], out[f"sigma_{name}"] = float(labels.mean[where].mean()), float(labels.std[where].mean())
    return out


CONDITIONS = {  # (dataset segment length, overrides of the reward config as drlhf --override reward.PATH=V takes them)
    "default": (8, {}),
    "items=segment": (8, {"itemisation": "segment"}),
    "no centring": (8, {"centre_draws": False}),
    "prior=uniform": (8, {"prior": "uniform"}),
    "prior steps=300": (8, {"beta_prior.steps": 300}),
    "segment length 4": (4, {}),
    "segment length 16": (16, {}),
    "reward steps=1500": (8, {"steps": 1500}),  # 5x the quick reward-model budget: is the break in the model's fit?
}


def _job(args):
    layout, condition, seed = args
    segment_length, overrides = CONDITIONS[condition]
    return layout, condition, seed, fit_condition(layout, seed, segment_length, overrides)


def ablation_jobs(seeds):
    """Defaults on every layout first, then each change on v1 layout 1 (the decisive rows finish first)."""
    jobs = [(lay, "default", s) for s in seeds for lay in LAYOUTS]
    return jobs + [("v1-1", c, s) for s in seeds for c in CONDITIONS if c != "default"]


def ablation_rows(results) -> list[dict]:
    grouped = collections.defaultdict(list)
    for layout, condition, _, out in results:
        grouped[(layout, condition)].append(out)
    rows = []
    for (layout, condition), outs in sorted(grouped.items(), key=lambda kv: (kv[0][0] != "v1-1", kv[0])):
        agg = {k: np.array([o[k] for o in outs]) for k in outs[0]}
        row = {"layout": layout, "condition": condition, "seeds": len(outs)}
        for path in ("risky", "safe", "risky_policy"):
            for k in (f"{path}_mean", f"{path}_std", f"{path}_cvar"):
                row[k] = f"{agg[k].mean():.2f} ± {agg[k].std():.2f}"
        safer = agg["safe_cvar"] > agg["risky_cvar"], agg["safe_cvar"] > agg["risky_policy_cvar"]
        row["CVaR prefers safe (path, policy)"] = f"{int(safer[0].sum())}, {int(safer[1].sum())} of {len(outs)}"
        for k in ("mu_risky", "mu_safe", "sigma_risky", "sigma_safe"):
            row[k] = f"{agg[k].mean():.3f}"
        row["mu, sigma risky > safe"] = (
            f"{int((agg['mu_risky'] > agg['mu_safe']).sum())}, {int((agg['sigma_risky'] > agg['sigma_safe']).sum())}"
        )
        row["fit_s"] = round(float(agg["fit_s"].mean()), 1)
        rows.append(row)
    return rows


def part_ablation(seeds, workers, out_dir: Path):
    """Runs the jobs not yet in ``ablation_runs.json``, rewriting it and ``ablation.{md,json}`` after each."""
    import multiprocessing

    runs = out_dir / "ablation_runs.json"
    results = [tuple(r) for r in json.loads(runs.read_text())] if runs.exists() else []  # resume: keep finished runs
    done = {tuple(r[:3]) for r in results}
    todo = [job for job in ablation_jobs(seeds) if job not in done]
    with multiprocessing.get_context("spawn").Pool(workers) as pool:
        for result in pool.imap_unordered(_job, todo):
            results.append(result)
            rows = ablation_rows(results)
            (out_dir / "ablation.md").write_text(markdown(rows) + "\n")
            (out_dir / "ablation.json").write_text(json.dumps(rows, indent=1) + "\n")
            (out_dir / "ablation_runs.json").write_text(json.dumps(results, indent=1) + "\n")
            print(result[:3], flush=True)
    return rows


def markdown(rows) -> str:
    keys = list(rows[0])
    lines = ["| " + " | ".join(keys) + " |", "|" + "---|" * len(keys)]
    lines += ["| " + " | ".join(str(r[k]) for k in keys) + " |" for r in rows]
    return "\n".join(lines)


def main():
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--parts", nargs="+", default=["evidence", "prior", "literal", "ablation"])
    parser.add_argument("--seeds", nargs="+", type=int, default=[0, 1, 2, 3])
    parser.add_argument("--workers", type=int, default=1)
    parser.add_argument("--out", type=Path, default=Path("results/reward-mechanism"))
    args = parser.parse_args()
    torch.set_num_threads(1)
    args.out.mkdir(parents=True, exist_ok=True)
    for part in args.parts:
        rows = []
        if part == "ablation":
            rows = part_ablation(args.seeds, args.workers, args.out)
        else:
            for layout in LAYOUTS:
                {"evidence": part_evidence, "prior": part_prior, "literal": part_literal}[part](rows, layout)
        table = markdown(rows)
        print(f"\n## {part}\n\n{table}", flush=True)
        (args.out / f"{part}.md").write_text(table + "\n")
        (args.out / f"{part}.json").write_text(json.dumps(rows, indent=1) + "\n")


if __name__ == "__main__":
    main()
