"""The paper's Gridworld / PointMaze annotator: a risky segment beats a risk-averse one with a fixed probability."""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from risky_envs._validation import check_range
from risky_envs.oracles.base import Segment


@dataclass(frozen=True)
class PolicyPreferenceOracle:
    """Prefers the segment of the risky behaviour policy with probability ``p_risky`` (Appendix B.2: 0.6).

    Each query of a risky against a risk-averse segment draws one hard label (1.0 or 0.0), so the *expected*
    rate at which the risky segment wins is ``p_risky``, as in the paper; ``soft=True`` writes that
    probability itself as the label instead (no draw). ``p_risky < 0.5`` models a risk-averse annotator.

    Same-policy pairs (both risky or both risk-averse) carry no information under this rule: they are labelled
    0.5, a tie. (The paper does not say; a tie keeps the rule's expected preference between the two policies
    exactly ``p_risky`` and adds no preference the rule does not state.)
    """

    p_risky: float = 0.6
    """Probability that a risky-policy segment is preferred over a risk-averse one, in [0, 1]."""
    risky_policy: str = "risky"
    """Name of the risky behaviour policy variant; any other name counts as risk-averse."""
    soft: bool = False
    """Label with the probability ``p_risky`` / ``1 - p_risky`` instead of a 0/1 draw."""

    def __post_init__(self):
        check_range("p_risky", self.p_risky, 0.0, 1.0)
        if not isinstance(self.soft, bool):
            raise ValueError(f"soft must be a bool, got {self.soft!r}")

    def label(self, segment_1: Segment, segment_2: Segment, rng: np.random.Generator) -> float:
        risky_1 = segment_1.policy == self.risky_policy
        risky_2 = segment_2.policy == self.risky_policy
        if risky_1 == risky_2:
            return 0.5
        if self.soft:
            return self.p_risky if risky_1 else 1.0 - self.p_risky
        risky_wins = bool(rng.random() < self.p_risky)
        return 1.0 if risky_wins == risky_1 else 0.0

    @property
    def params(self) -> dict:
        return {
            "kind": "policy_preference",
            "p_risky": self.p_risky,
            "risky_policy": self.risky_policy,
            "soft": self.soft,
        }
