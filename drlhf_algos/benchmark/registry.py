"""Finding methods: a table of string entry points (like Gymnasium's env registry), the ``drlhf_algos.methods``
entry-point group of installed packages, or a ``module:factory`` path.

The table holds strings only, so importing the harness imports no method; a method's module is imported when the
method is resolved. A factory takes the entry's kwargs and returns an object with ``run(spec, context)`` (see
:mod:`drlhf_algos.benchmark.api`). The table's order is the row order of the results tables.
"""

from __future__ import annotations

import importlib
from dataclasses import dataclass
from importlib.metadata import entry_points

METHOD_ENTRY_POINT_GROUP = "drlhf_algos.methods"


@dataclass(frozen=True)
class MethodEntry:
    """One registered method."""

    entry_point: str
    """``"package.module:factory"``; the factory is called with ``kwargs``."""
    kwargs: tuple[tuple[str, object], ...] = ()


PAPER_METHODS = ("RLHF", "E-RLHF", "CQL-HF", "CODAC-HF", "D-RLHF-Uniform", "D-RLHF-Neutral", "D-RLHF")
"""The paper's methods, in the order of its tables (defined in :mod:`drlhf_algos.methods`)."""

REGISTRY: dict[str, MethodEntry] = {
    name: MethodEntry("drlhf_algos.methods.paper:PaperMethod", (("name", name),)) for name in PAPER_METHODS
}


def available_methods() -> list[str]:
    """Names of the registered and installed (entry-point) methods, in the results tables' order."""
    installed = {ep.name for ep in entry_points(group=METHOD_ENTRY_POINT_GROUP)}
    return [*REGISTRY, *sorted(installed - set(REGISTRY))]


def method_order(name: str) -> tuple[int, str]:
    """Sort key of a method name: the registry's order, then alphabetical."""
    names = list(REGISTRY)
    return (names.index(name), "") if name in REGISTRY else (len(names), name)


def _load(path: str):
    module, sep, attr = path.partition(":")
    if not sep or not module or not attr:
        raise ValueError(f"method path must look like 'package.module:factory', got {path!r}")
    try:
        return getattr(importlib.import_module(module), attr)
    except (ImportError, AttributeError) as exc:
        raise ValueError(f"cannot load method factory {path!r}: {exc}") from exc


def resolve_method(name: str):
    """Return a method instance for a registered name, an installed entry point or a ``module:factory`` path."""
    if name in REGISTRY:
        entry = REGISTRY[name]
        return _load(entry.entry_point)(**dict(entry.kwargs))
    if ":" in name:
        return _load(name)()
    for ep in entry_points(group=METHOD_ENTRY_POINT_GROUP):
        if ep.name == name:
            return ep.load()()
    raise ValueError(f"unknown method {name!r}; valid: {available_methods()} or a 'module:factory' path")
