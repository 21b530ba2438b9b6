"""The benchmark harness: run specs keyed by config hash, a resumable results store, local and Ray backends."""

from drlhf_algos.benchmark.registry import METHOD_ENTRY_POINT_GROUP, resolve_method
from drlhf_algos.benchmark.spec import RunSpec
from drlhf_algos.benchmark.sweep import run_sweep

__all__ = ["METHOD_ENTRY_POINT_GROUP", "RunSpec", "resolve_method", "run_sweep"]
