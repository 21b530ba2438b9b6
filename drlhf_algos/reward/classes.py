"""Item classes of the calibration diagnostic: which MAP items are the safe path, the nominal risky path, the noisy
detours, and which lie in the risky region, and how well a model's spread fits the posterior's in each.

An item's class is that of its first member segment (content items have identical members). Policy classes need the
behaviour policy of every episode (:func:`policies_from_metadata` reads what the risky-envs datasets record); with a
policy's plan (:mod:`drlhf_algos.preferences.plans`) its items split into ``"<policy> plan"`` (pieces of the
noise-free path) and ``"<policy> off plan"`` (detours that noise made); a policy without a plan, or whose plan no
segment matches (continuous data, where no two paths coincide), is one class ``"<policy>"``. Region classes need
per-step costs: ``"risky region"`` items have a step with cost, ``"safe region"`` items none.
"""

from __future__ import annotations

import json

import numpy as np
from scipy.stats import spearmanr

from drlhf_algos.preferences import PreferenceData
from drlhf_algos.preferences.plans import Plan, on_plan

__all__ = ["class_table", "item_classes", "policies_from_metadata"]


def policies_from_metadata(metadata: dict, episode_ids: np.ndarray) -> np.ndarray | None:
    """(E,) behaviour-policy variant of each episode from a dataset's ``behaviour_policies`` metadata (a JSON list
    of ``{"variant", "episodes": [first, stop]}``), or None where the metadata records none."""
    raw = metadata.get("behaviour_policies")
    if not raw:
        return None
    out = np.full(len(episode_ids), "unknown", dtype=object)
    for policy in json.loads(raw):
        first, stop = policy["episodes"]
        out[(episode_ids >= first) & (episode_ids < stop)] = policy["variant"]
    return out


def _first_members(index: np.ndarray, n: int) -> np.ndarray:
    first = np.zeros(n, np.int64)
    first[index[::-1]] = np.arange(index.size)[::-1]
    return first


def item_classes(
    data: PreferenceData,
    index: np.ndarray,
    n: int,
    episode_policies: np.ndarray | None = None,
    plans: dict[str, Plan] | None = None,
) -> tuple[dict[str, np.ndarray], np.ndarray | None]:
    """``(classes, policy_class)``: class name -> (n,) bool mask over items, and each item's policy class (or None)."""
    first = _first_members(index, n)
    episodes = data.segments.episodes[first]
    classes, policy_class = {}, None
    if episode_policies is not None:
        policy_class = np.asarray(episode_policies, dtype=object)[episodes].astype(str)
        for variant in sorted(set(policy_class)):
            mine = policy_class == variant
            planned = on_plan(data, plans[variant])[first] if plans and variant in plans else np.zeros(n, bool)
            if (mine & planned).any():
                policy_class = np.where(
                    mine & planned, f"{variant} plan", np.where(mine, f"{variant} off plan", policy_class)
                )
            else:
                policy_class = np.where(mine, variant, policy_class)
        for name in sorted(set(policy_class)):
            classes[name] = policy_class == name
    costs = None if data.privileged is None else data.privileged.costs
    if costs is not None:
        begin = data.episode_offsets[episodes] + data.segments.starts[first]
        stop = np.minimum(begin + data.segment_length, data.episode_offsets[episodes + 1])
        risky = np.array([costs[b:e].sum() > 0 for b, e in zip(begin.tolist(), stop.tolist(), strict=True)])
        classes["risky region"], classes["safe region"] = risky, ~risky
    return classes, policy_class


def _steps(data: PreferenceData, index: np.ndarray, n: int) -> np.ndarray:
    first = _first_members(index, n)
    seg = data.segments
    return np.minimum(data.episode_lengths[seg.episodes[first]] - seg.starts[first], data.segment_length)


def class_table(
    data: PreferenceData, index: np.ndarray, n: int, classes: dict, posterior_std: np.ndarray, model_std=None
) -> dict:
    """Per class: items, mean posterior and model segment std (and per step, std / sqrt(steps)), their ratio, and
    the Spearman over the class's items (None with fewer than 3 or a constant side)."""
    per_step = np.sqrt(_steps(data, index, n))
    out = {}
    for name, mask in classes.items():
        if not mask.any():
            continue
        row = {"items": int(mask.sum()), "posterior_std": float(posterior_std[mask].mean())}
        row["posterior_step_std"] = float((posterior_std / per_step)[mask].mean())
        if model_std is not None:
            row["model_std"] = float(model_std[mask].mean())
            row["model_step_std"] = float((model_std / per_step)[mask].mean())
            row["model_over_posterior"] = row["model_std"] / row["posterior_std"]
            x, y = posterior_std[mask], model_std[mask]
            ok = mask.sum() >= 3 and np.ptp(x) > 0 and np.ptp(y) > 0
            row["spearman"] = float(spearmanr(x, y).statistic) if ok else None
        out[name] = row
    return out
