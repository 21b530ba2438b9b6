"""Argument checks shared by the env constructors: each error names the argument and its allowed range."""

from __future__ import annotations

import math
from collections.abc import Sequence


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
