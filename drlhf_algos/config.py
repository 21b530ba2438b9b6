"""Config trees of frozen dataclasses: the presets, dotted-path overrides checked where the user typed them, and
the JSON-plain form both ways.

A method's config is one frozen dataclass whose fields may be dataclasses again (``reward.member.steps``). An
override ``path=value`` replaces one leaf; an unknown path is an error naming every valid path of that tree, and a
value of the wrong type an error naming the path. :func:`to_plain` is the JSON-plain form that is hashed into run
keys and stored in ``result.json``; :func:`from_plain` turns it back into the tree, so a config is resolved once
and its stored form is the run's config.
"""

from __future__ import annotations

import ast
import dataclasses
import difflib
import json
import types
import typing
from collections.abc import Iterable, Mapping
from typing import Any

__all__ = [
    "PRESETS",
    "PRESET_EPISODES",
    "added_field",
    "apply_overrides",
    "from_plain",
    "leaf_paths",
    "parse_overrides",
    "to_plain",
]

PRESETS = ("quick", "paper", "micro")
"""Budget presets: ``quick`` (a 2-core CPU, minutes per run), ``paper`` (Appendix B), ``micro`` (tests). Every
preset table (:mod:`drlhf_algos.methods.presets`) and the CLI's ``--preset`` choices read this tuple."""

PRESET_EPISODES = {"quick": 100, "paper": 100, "micro": 4}
"""Evaluation episodes after training, per preset: the paper methods' ``EvaluationBudget.episodes`` and the
default of a plug-in's ``RunContext.evaluate`` (``RunContext.eval_episodes``)."""


_ADDED = "added_after_runs_were_keyed"


def added_field(default):
    """A config field added after runs were keyed: :func:`to_plain` leaves it out while it holds ``default``, so a
    run that does not set it keeps its run key (and :func:`from_plain` restores the default)."""
    return dataclasses.field(default=default, metadata={_ADDED: True})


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
    """JSON-plain data of a config tree; nested dataclasses carry their class name under ``"class"``, and fields
    made with :func:`added_field` appear only where they differ from their default."""
    if dataclasses.is_dataclass(config):
        out = {"class": type(config).__name__}
        for f in dataclasses.fields(config):
            value = getattr(config, f.name)
            if not (f.metadata.get(_ADDED) and value == f.default):
                out[f.name] = to_plain(value)
        return out
    if isinstance(config, tuple | list):
        return [to_plain(v) for v in config]
    if isinstance(config, Mapping):
        return {str(k): to_plain(v) for k, v in config.items()}
    return config


def _classes(hint) -> dict[str, type]:
    """The dataclasses a type hint admits (``A | B | None``, ``A``), by class name."""
    if dataclasses.is_dataclass(hint) and isinstance(hint, type):
        return {hint.__name__: hint}
    found = {}
    if typing.get_origin(hint) in (typing.Union, types.UnionType):
        for arg in typing.get_args(hint):
            found.update(_classes(arg))
    return found


def _admits_tuple(hint) -> bool:
    if hint is tuple or typing.get_origin(hint) is tuple:
        return True
    return typing.get_origin(hint) in (typing.Union, types.UnionType) and any(
        _admits_tuple(a) for a in typing.get_args(hint)
    )


def _from_value(hint, value, path: str):
    if isinstance(value, Mapping) and "class" in value:
        classes = _classes(hint)
        if value["class"] not in classes:
            raise ValueError(f"config {path}: class {value['class']!r} is not one of {sorted(classes)}")
        return from_plain(classes[value["class"]], value, path)
    if isinstance(value, list) and _admits_tuple(hint):
        return tuple(value)
    return value


def from_plain(cls: type, data: Mapping, path: str = "config"):
    """The config tree of class ``cls`` whose :func:`to_plain` form is ``data``: the inverse of :func:`to_plain`
    (classes by name from the fields' type hints, lists back to tuples where the field holds a tuple). Fields
    ``data`` leaves out keep their defaults; a name the class lacks is an error naming the path."""
    if data.get("class", cls.__name__) != cls.__name__:
        raise ValueError(f"{path}: stored as a {data['class']}, read as a {cls.__name__}")
    fields = {f.name for f in dataclasses.fields(cls)}
    unknown = sorted(set(data) - fields - {"class"})
    if unknown:
        raise ValueError(f"{path}: {cls.__name__} has no field(s) {unknown}")
    hints = typing.get_type_hints(cls)
    values = {name: _from_value(hints[name], v, f"{path}.{name}") for name, v in data.items() if name != "class"}
    return cls(**values)
