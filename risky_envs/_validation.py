"""Argument checks shared by the env constructors and their ``step`` methods: each error names the argument (or
the env, for an action) and its allowed range.

Actions are checked by the envs themselves, not by a wrapper: a wrapper is left out by whoever builds the env class
directly or unwraps it, while ``step`` is the one place every caller goes through (the dataset builder, the
evaluation of ``drlhf_algos``, a user's own loop), and the check costs one ``isfinite`` per step."""

from __future__ import annotations

import math
from collections.abc import Sequence

import numpy as np


def check_range(name: str, value: float, low: float, high: float = math.inf, *, open_low: bool = False) -> float:
    """Return ``float(value)`` if ``low <= value <= high`` (``low < value`` when ``open_low``)."""
    try:
        v = float(value)
    except (TypeError, ValueError):
        raise ValueError(f"{name} must be a number, got {value!r}") from None
    low_ok = v > low if open_low else v >= low
    if not math.isfinite(v) or not low_ok or v > high:
        bracket = "(" if open_low else "["
        raise ValueError(f"{name} must be in {bracket}{low}, {high}], got {value!r}")
    return v


def check_int(name: str, value: int, low: int, high: int | None = None) -> int:
    """Return ``value`` if it is an int in ``[low, high]``."""
    if isinstance(value, bool) or not isinstance(value, int) or value < low or (high is not None and value > high):
        upper = "inf" if high is None else high
        raise ValueError(f"{name} must be an integer in [{low}, {upper}], got {value!r}")
    return value


def check_choice(name: str, value, choices: Sequence):
    """Return ``value`` if it is one of ``choices``."""
    if value not in choices:
        raise ValueError(f"{name} must be one of {list(choices)}, got {value!r}")
    return value


def check_point(name: str, value: Sequence[float], dim: int = 2) -> tuple[float, ...]:
    """Return ``value`` as a tuple of ``dim`` finite floats (JSON-plain, so Minari can store env kwargs)."""
    try:
        point = tuple(float(v) for v in value)
    except (TypeError, ValueError):
        raise ValueError(f"{name} must be a sequence of {dim} numbers, got {value!r}") from None
    if len(point) != dim or not all(math.isfinite(v) for v in point):
        raise ValueError(f"{name} must be a sequence of {dim} finite numbers, got {value!r}")
    return point


def _env_name(env) -> str:
    spec = getattr(env, "spec", None)
    return spec.id if spec is not None else type(env).__name__


def check_box_action(env, action, size: int) -> None:
    """Refuse an action of a continuous env that is not ``size`` finite numbers: MuJoCo would run a NaN as zero
    control (with a warning only), and the episode would be scored as if the policy had chosen to stand still."""
    try:
        values = np.asarray(action, dtype=np.float64)
    except (TypeError, ValueError):
        raise ValueError(f"{_env_name(env)}: action must be {size} numbers, got {action!r:.80}") from None
    if values.size != size:
        raise ValueError(f"{_env_name(env)}: action must be {size} numbers, got shape {values.shape}")
    if not np.isfinite(values).all():
        raise ValueError(f"{_env_name(env)}: action {values.reshape(-1).tolist()} is not finite")


def check_discrete_action(env, action, n: int) -> int:
    """The action as an int if it is an integral number in ``[0, n)``; ``1.5`` or NaN is refused, not truncated."""
    values = np.asarray(action)
    value = values.reshape(-1)[0] if values.size == 1 else None
    if value is None or values.dtype.kind not in "iuf" or not np.isfinite(value) or value != np.floor(value):
        raise ValueError(f"{_env_name(env)}: action must be an integer in [0, {n}), got {action!r:.80}")
    if not 0 <= value < n:
        raise ValueError(f"{_env_name(env)}: action must be an integer in [0, {n}), got {action!r:.80}")
    return int(value)
