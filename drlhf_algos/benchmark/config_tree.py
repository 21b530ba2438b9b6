"""Config trees of frozen dataclasses: dotted-path overrides, checked where the user typed them, and plain data.

A method's config is one frozen dataclass whose fields may be dataclasses again (``reward.member.steps``). An
override ``path=value`` replaces one leaf; an unknown path is an error naming every valid path of that tree, and a
value of the wrong type an error naming the path. :func:`to_plain` is the JSON-plain form that is hashed into run
keys and stored in ``result.json``.
"""

from __future__ import annotations

import ast
import dataclasses
import difflib
import json
from collections.abc import Iterable, Mapping
from typing import Any

__all__ = ["apply_overrides", "leaf_paths", "parse_overrides", "to_plain"]


def parse_overrides(items: Iterable[str]) -> dict[str, Any]:
    """``path=value`` pairs. A value is parsed as JSON (``1e-3``, ``true``, ``null``, ``[1, 2]``) or else as a
    Python literal, the form ``drlhf methods --config`` prints (``False``, ``None``, ``(128, 128)``, ``'cost'``),
    so its lines can be pasted back; anything else is a plain string (``cvar``)."""
    pairs = {}
    for item in items:
        name, sep, raw = item.partition("=")
        if not sep or not name:
            raise ValueError(f"--override expects path=value, got {item!r}")
        try:
            pairs[name] = json.loads(raw)
        except json.JSONDecodeError:
            try:
                pairs[name] = ast.literal_eval(raw)
            except (ValueError, SyntaxError, TypeError, MemoryError, RecursionError):
                pairs[name] = raw
    return pairs


def leaf_paths(config, prefix: str = "") -> list[str]:
    """Every dotted path to a non-dataclass field of ``config``, in field order."""
    paths = []
    for f in dataclasses.fields(config):
        value = getattr(config, f.name)
        if dataclasses.is_dataclass(value):
            paths += leaf_paths(value, f"{prefix}{f.name}.")
        else:
            paths.append(prefix + f.name)
    return paths


def _coerce(path: str, old, new):
    """``new`` in the type of the value it replaces (JSON lists become tuples, ints may become floats)."""
    if isinstance(new, list) and (old is None or isinstance(old, tuple)):
        new = tuple(new)
    if isinstance(old, float) and isinstance(new, int) and not isinstance(new, bool):
        new = float(new)
    if old is not None and new is not None and type(new) is not type(old):
        raise ValueError(f"override {path}: expected {type(old).__name__} like {old!r}, got {new!r}")
    return new


def _replace(config, parts: list[str], value, path: str):
    names = {f.name for f in dataclasses.fields(config)}
    head = parts[0]
    if head not in names:
        raise KeyError(path)
    old = getattr(config, head)
    if len(parts) == 1:
        if dataclasses.is_dataclass(old):
            raise KeyError(path)
        return dataclasses.replace(config, **{head: _coerce(path, old, value)})
    if not dataclasses.is_dataclass(old):
        raise KeyError(path)
    return dataclasses.replace(config, **{head: _replace(old, parts[1:], value, path)})


def apply_overrides(config, overrides: Mapping[str, Any], owner: str = "the method"):
    """``config`` with each ``dotted.path: value`` replaced; errors name the path and the valid ones."""
    if overrides and config is None:
        raise ValueError(f"{owner} has no config tree, so it takes no --override (got {sorted(overrides)})")
    for path, value in sorted(overrides.items()):
        try:
            config = _replace(config, path.split("."), value, path)
        except KeyError:
            valid = leaf_paths(config)
            close = difflib.get_close_matches(path, valid, n=1)
            hint = f" (did you mean {close[0]}?)" if close else ""
            raise ValueError(f"unknown override {path!r} for {owner}{hint}; valid: {', '.join(valid)}") from None
        except (TypeError, ValueError) as err:  # the config's own checks (__post_init__) or _coerce
            raise ValueError(f"override {path}={value!r} for {owner}: {err}") from None
    return config


def to_plain(config) -> Any:
    """JSON-plain data of a config tree; nested dataclasses carry their class name under ``"class"``."""
    if dataclasses.is_dataclass(config):
        out = {"class": type(config).__name__}
        out.update({f.name: to_plain(getattr(config, f.name)) for f in dataclasses.fields(config)})
        return out
    if isinstance(config, tuple | list):
        return [to_plain(v) for v in config]
    if isinstance(config, Mapping):
        return {str(k): to_plain(v) for k, v in config.items()}
    return config
