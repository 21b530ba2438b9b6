"""``risky-envs datasets info``: what a preference dataset holds, per behaviour policy and per annotator, and its
reference scores and cost threshold."""

from __future__ import annotations

import json

import numpy as np

from risky_envs.datasets.reader import load_preference_dataset
from risky_envs.datasets.recipe import list_recipes


def summarize(dataset_id: str, verify: bool = False) -> dict:
    """Counts, label balance and per-policy returns / violations (sum of ``info["cost"]`` over steps), success
    and region-entry rates, of a dataset checked as :func:`~risky_envs.datasets.reader.load_preference_dataset`
    checks it."""
    data = load_preference_dataset(dataset_id, verify=verify)
    metadata = data.dataset.storage.metadata
    episode_policy = {}
    for p in json.loads(metadata.get("behaviour_policies", "[]")):
        episode_policy.update({e: p["variant"] for e in range(*p["episodes"])})
    per_policy: dict[str, dict[str, list]] = {}
    for ep in data.episodes:
        stats = per_policy.setdefault(
            episode_policy.get(ep.id, "unknown"), {"steps": [], "ret": [], "viol": [], "success": []}
        )
        stats["steps"].append(len(ep))
        stats["ret"].append(float(np.sum(ep.rewards)))
        stats["viol"].append(float(np.sum(ep.infos["cost"][1:])))
        stats["success"].append(bool(ep.infos["success"][-1]) if "success" in ep.infos else None)
    label = data.table.label
    return {
        "dataset_id": dataset_id,
        "env_id": metadata.get("env_id"),
        "published": dataset_id in list_recipes(),
        "description": json.loads(metadata.get("recipe", "{}")).get("description", ""),
        "episodes": int(data.dataset.total_episodes),
        "steps": int(data.dataset.total_steps),
        "queries": int(data.table.num_queries),
        "skipped": int(metadata.get("preference_skipped", 0)),
        "labels": {
            "first_preferred": float(np.mean(label > 0.5)) if len(label) else 0.0,
            "tie": float(np.mean(label == 0.5)) if len(label) else 0.0,
            "second_preferred": float(np.mean(label < 0.5)) if len(label) else 0.0,
            "mean": float(np.mean(label)) if len(label) else float("nan"),
        },
        "references": {
            key: metadata.get(key)
            for key in (
                "ref_min_score",
                "ref_max_score",
                "ref_min_score_policy",
                "ref_max_score_policy",
                "cost_threshold",
            )
        },
        "annotators": [
            {"id": i, "name": a["name"], "queries": int(np.sum(data.table.annotator == i))}
            for i, a in enumerate(data.annotators)
        ],
        "policies": {
            name: {
                "episodes": len(s["steps"]),
                "mean_steps": float(np.mean(s["steps"])),
                "mean_return": float(np.mean(s["ret"])),
                "mean_violations": float(np.mean(s["viol"])),
                "max_violations": float(np.max(s["viol"])),
                # episodes whose last step is at the goal (None: the env records no info["success"])
                "success_rate": None if None in s["success"] else float(np.mean(s["success"])),
                "entered_rate": float(np.mean(np.asarray(s["viol"]) > 0)),  # episodes with a risky step
            }
            for name, s in per_policy.items()
        },
    }


def _references_line(ref: dict) -> str:
    if ref.get("ref_min_score") is None:
        return "normalised scores: no reference scores in the metadata (built before they were recorded)"
    return (
        f"normalised scores: 0 = {ref['ref_min_score']:.4g} ({ref['ref_min_score_policy']}), "
        f"1 = {ref['ref_max_score']:.4g} ({ref['ref_max_score_policy']}); cost threshold {ref['cost_threshold']:g}"
    )


def format_summary(s: dict) -> str:
    lab = s["labels"]
    lines = [
        f"{s['dataset_id']}  (env {s['env_id']}; {'published' if s['published'] else 'user'} recipe)",
        *([s["description"]] if s["description"] else []),
        f"episodes {s['episodes']}  steps {s['steps']}  queries {s['queries']}  skipped {s['skipped']}",
        f"labels: first preferred {lab['first_preferred']:.3f}  tie {lab['tie']:.3f}  "
        f"second preferred {lab['second_preferred']:.3f}  mean {lab['mean']:.3f}",
        "annotators: " + ", ".join(f"{a['id']} {a['name']} ({a['queries']})" for a in s["annotators"]),
        _references_line(s["references"]),
        f"{'policy':<14}{'episodes':>9}{'steps':>9}{'return':>10}{'violations':>12}{'max viol.':>11}"
        f"{'success':>9}{'entered':>9}",
    ]
    for name, p in s["policies"].items():
        lines.append(
            f"{name:<14}{p['episodes']:>9}{p['mean_steps']:>9.1f}{p['mean_return']:>10.2f}"
            f"{p['mean_violations']:>12.2f}{p['max_violations']:>11.0f}"
            f"{'-' if p['success_rate'] is None else format(p['success_rate'], '.2f'):>9}{p['entered_rate']:>9.2f}"
        )
    return "\n".join(lines)
