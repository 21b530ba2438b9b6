"""The benchmark harness: the run contract (:mod:`.api`), run specs keyed by their resolved config, a resumable
results store, local and Ray backends, the report.

Importing it imports no method: methods are string entry points (:mod:`.registry`), loaded when resolved.
"""

from drlhf_algos.benchmark.api import (
    PRESETS,
    LearningCurve,
    Method,
    RewardMap,
    RunContext,
    RunExtras,
    RunOutcome,
    RunSpec,
)
from drlhf_algos.benchmark.registry import METHOD_ENTRY_POINT_GROUP, available_methods, resolve_method
from drlhf_algos.benchmark.sweep import run_sweep

__all__ = [
    "METHOD_ENTRY_POINT_GROUP",
    "PRESETS",
    "LearningCurve",
    "Method",
    "RewardMap",
    "RunContext",
    "RunExtras",
    "RunOutcome",
    "RunSpec",
    "available_methods",
    "resolve_method",
    "run_sweep",
]
