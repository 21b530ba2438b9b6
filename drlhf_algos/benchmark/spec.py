"""A run spec: everything that determines one run's result, hashed into the key of its results."""

from __future__ import annotations

import hashlib
import json
from dataclasses import asdict, dataclass, field

PRESETS = ("quick", "paper", "micro")


@dataclass(frozen=True)
class RunSpec:
    """One (env, method, seed) cell of a benchmark matrix."""

    env_id: str
    """Gymnasium id used for evaluation, e.g. ``"risky_envs:RiskyGridworld-v0"`` (the prefix imports the suite)."""
    dataset_id: str
    """Minari dataset id carrying a preference table, e.g. ``"risky/gridworld-layout1-v0"``."""
    method: str
    """A registered method name (``RLHF``, ``D-RLHF``, ...) or a ``module:factory`` path."""
    seed: int
    """Seed of reward learning, offline RL and evaluation."""
    preset: str = "quick"
    """Budget preset: ``quick`` (2-core CPU), ``paper`` (Appendix B) or ``micro`` (tests)."""
    env_kwargs: tuple[tuple[str, object], ...] = ()
    """Evaluation env kwargs as sorted ``(name, value)`` pairs (JSON-plain values)."""
    overrides: tuple[tuple[str, object], ...] = field(default=())
    """Method config overrides as sorted ``(name, value)`` pairs (JSON-plain values)."""

    def __post_init__(self):
        if self.preset not in PRESETS:
            raise ValueError(f"preset must be one of {list(PRESETS)}, got {self.preset!r}")
        if isinstance(self.seed, bool) or not isinstance(self.seed, int):
            raise ValueError(f"seed must be an integer, got {self.seed!r}")
        for name in ("env_kwargs", "overrides"):
            pairs = getattr(self, name)
            object.__setattr__(self, name, tuple(sorted((str(k), v) for k, v in dict(pairs).items())))

    def to_dict(self) -> dict:
        d = asdict(self)
        d["env_kwargs"], d["overrides"] = dict(self.env_kwargs), dict(self.overrides)
        return d

    @classmethod
    def from_dict(cls, d: dict) -> RunSpec:
        d = dict(d)
        return cls(
            **{
                **d,
                "env_kwargs": tuple(d.get("env_kwargs", {}).items()),
                "overrides": tuple(d.get("overrides", {}).items()),
            }
        )

    def key(self) -> str:
        """Hex digest of the canonical JSON of the spec: the name of its results folder."""
        canonical = json.dumps(self.to_dict(), sort_keys=True, separators=(",", ":"))
        return hashlib.sha256(canonical.encode()).hexdigest()[:16]
