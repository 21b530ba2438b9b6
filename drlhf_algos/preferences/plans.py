"""Reference paths given as data: each behaviour policy's noise-free path (its plan), matched against a dataset.

A plan is the path a behaviour policy takes with its env's noise switched off (``risky-envs datasets plans ID --out
F.npz`` writes them; keys ``"<variant>/observations"`` (T, obs_dim) flattened as the dataset's readers flatten,
``"<variant>/actions"``). It is what "the nominal risky path" means; a dataset's most frequent episode is not it once
noise makes most episodes differ. :func:`plan_transitions` finds a plan's steps in a dataset, :func:`on_plan` which
segments of a preference table are pieces of it.
"""

from __future__ import annotations

import json
import os
from typing import NamedTuple

import numpy as np

from drlhf_algos.preferences.data import PreferenceData

__all__ = ["Plan", "load_plans", "on_plan", "plan_transitions"]


class Plan(NamedTuple):
    """One behaviour policy's noise-free path."""

    observations: np.ndarray  # (T, obs_dim) float32
    actions: np.ndarray  # (T,) int64 discrete or (T, act_dim) float32


def load_plans(path: str | os.PathLike) -> dict[str, Plan]:
    """``{variant: Plan}`` from a ``.npz`` of plans; a bad file raises ValueError naming it."""
    try:
        with np.load(path) as npz:
            variants = json.loads(str(npz["variants"]))
            return {v: Plan(npz[f"{v}/observations"].astype(np.float32), npz[f"{v}/actions"]) for v in variants}
    except (OSError, KeyError, ValueError) as err:
        raise ValueError(f"plans: {path} is not a plans file ({err})") from None


def _step_keys(observations: np.ndarray, actions: np.ndarray) -> list[bytes]:
    obs = np.ascontiguousarray(observations, dtype=np.float32)
    act = np.ascontiguousarray(actions).reshape(len(obs), -1)
    return [o.tobytes() + a.tobytes() for o, a in zip(obs, act, strict=True)]


def plan_transitions(data: PreferenceData, plan: Plan) -> np.ndarray:
    """Flat indices of the plan's steps in ``data``: an episode identical to the plan if there is one, else for each
    step the first transition with the plan's observation, action and next observation (a path pieced together from
    noise-free steps of noisy episodes). A step the data never takes raises ValueError."""
    offsets = data.episode_offsets
    actions = data.actions.reshape(data.num_transitions, -1)
    plan_actions = np.asarray(plan.actions).reshape(len(plan.observations), -1).astype(actions.dtype)
    length = len(plan.observations)
    for e in np.flatnonzero(data.episode_lengths == length):
        span = slice(offsets[e], offsets[e + 1])
        if np.array_equal(data.observations[span], plan.observations) and np.array_equal(actions[span], plan_actions):
            return np.arange(offsets[e], offsets[e + 1])
    keys = _step_keys(data.observations, actions)
    last = np.zeros(data.num_transitions, bool)
    last[offsets[1:] - 1] = True
    first: dict[bytes, list[int]] = {}
    for i, key in enumerate(keys):
        first.setdefault(key, []).append(i)

    def leads_to(i: int, want: np.ndarray | None) -> bool:  # an episode's last step: its final observation, if known
        if want is None or (last[i] and data.final_observations is None):
            return want is None or not last[i]
        following = (
            data.final_observations[np.searchsorted(offsets, i, "right") - 1] if last[i] else data.observations[i + 1]
        )
        return np.array_equal(following, want)

    out = []
    for t, key in enumerate(_step_keys(plan.observations, plan_actions)):
        want = plan.observations[t + 1] if t + 1 < length else None
        hits = [i for i in first.get(key, []) if leads_to(i, want)]
        if not hits:
            raise ValueError(f"plans: step {t} of the plan never occurs in the data, so it has no reward there")
        out.append(hits[0])
    return np.asarray(out, dtype=np.int64)


def on_plan(data: PreferenceData, plan: Plan) -> np.ndarray:
    """(S,) bool per unique segment of ``data``: its steps are consecutive steps of ``plan``."""
    actions = data.actions.reshape(data.num_transitions, -1)
    plan_keys = _step_keys(plan.observations, np.asarray(plan.actions).reshape(len(plan.observations), -1))
    pieces = {
        b"".join(plan_keys[k : k + n]) for n in range(1, len(plan_keys) + 1) for k in range(len(plan_keys) - n + 1)
    }
    keys = _step_keys(data.observations, actions.astype(np.asarray(plan.actions).dtype))
    seg = data.segments
    begin = data.episode_offsets[seg.episodes] + seg.starts
    stop = np.minimum(begin + data.segment_length, data.episode_offsets[seg.episodes + 1])
    return np.array([b"".join(keys[b:e]) in pieces for b, e in zip(begin.tolist(), stop.tolist(), strict=True)])
