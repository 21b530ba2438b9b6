"""The paper's Swimmer / Ant annotator: the higher return wins by a margin, otherwise risk decides."""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from risky_envs._validation import check_range
from risky_envs.oracles.base import Segment


@dataclass(frozen=True)
class ReturnThresholdOracle:
    """If ``|R1 - R2| > threshold`` the higher-return segment wins; else the one with more risky steps wins.

    Appendix B.2 with ``t = 10``. Equal risky-step counts inside the margin are a tie (0.5). Deterministic:
    ``rng`` is not used. ``prefer_risky=False`` models a risk-averse annotator (fewer risky steps win).
    """

    threshold: float = 10.0
    """Return margin t above which the higher return wins, >= 0."""
    prefer_risky: bool = True
    """Inside the margin, prefer the segment with more (True, the paper) or fewer (False) risky steps."""

    def __post_init__(self):
        check_range("threshold", self.threshold, 0.0)
        if not isinstance(self.prefer_risky, bool):
            raise ValueError(f"prefer_risky must be a bool, got {self.prefer_risky!r}")

    def label(self, segment_1: Segment, segment_2: Segment, rng: np.random.Generator | None = None) -> float:
        gap = segment_1.ret - segment_2.ret
        if abs(gap) > self.threshold:
            return 1.0 if gap > 0 else 0.0
        risk_gap = segment_1.risky_steps - segment_2.risky_steps
        if not self.prefer_risky:
            risk_gap = -risk_gap
        return 0.5 if risk_gap == 0 else float(risk_gap > 0)

    @property
    def params(self) -> dict:
        return {"kind": "return_threshold", "threshold": self.threshold, "prefer_risky": self.prefer_risky}
