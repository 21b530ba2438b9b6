"""Finding methods: the built-in table, the ``drlhf_algos.methods`` entry-point group, or ``module:factory``.

A method factory takes no arguments and returns an object with
``run(spec: RunSpec, context: RunContext) -> RunOutcome`` (see :mod:`drlhf_algos.benchmark.execute`).
"""

from __future__ import annotations

import importlib
from importlib.metadata import entry_points

METHOD_ENTRY_POINT_GROUP = "drlhf_algos.methods"

# The paper's methods, in the order of its tables (defined in drlhf_algos.methods, imported on first use so
# the harness stays cheap to import).
PAPER_METHOD_NAMES = ("RLHF", "E-RLHF", "CQL-HF", "CODAC-HF", "D-RLHF-Uniform", "D-RLHF-Neutral", "D-RLHF")


def available_methods() -> list[str]:
    """Names of the built-in and installed (entry-point) methods."""
    installed = {ep.name for ep in entry_points(group=METHOD_ENTRY_POINT_GROUP)}
    return [*PAPER_METHOD_NAMES, *sorted(installed - set(PAPER_METHOD_NAMES))]


def _load(path: str):
    module, sep, attr = path.partition(":")
    if not sep or not module or not attr:
        raise ValueError(f"method path must look like 'package.module:factory', got {path!r}")
    try:
        return getattr(importlib.import_module(module), attr)
    except (ImportError, AttributeError) as exc:
        raise ValueError(f"cannot load method factory {path!r}: {exc}") from exc


def resolve_method(name: str):
    """Return a method instance for a registered name or a ``module:factory`` path."""
    if ":" in name:
        return _load(name)()
    if name in PAPER_METHOD_NAMES:
        from drlhf_algos.methods import PAPER_METHODS

        return PAPER_METHODS[name]
    for ep in entry_points(group=METHOD_ENTRY_POINT_GROUP):
        if ep.name == name:
            return ep.load()()
    raise ValueError(f"unknown method {name!r}; valid: {available_methods()} or a 'module:factory' path")
