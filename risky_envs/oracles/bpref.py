"""The B-Pref simulated teacher (Lee et al., 2021) as a wrapper that adds human-like irrationality to any oracle.

Steps, in B-Pref's order, for a query (segment 1, segment 2) with undiscounted returns R1, R2:

1. **skip**: if ``max(R1, R2) < skip_threshold`` the query is skipped (``label`` returns ``None``; the dataset
   builder drops it from the table and counts it in the metadata).
2. **equal mask**: if ``|R1 - R2| < equal_threshold`` the query will be labelled 0.5 (step 6).
3. **myopia**: step ``t`` of a length-``H`` segment is weighted ``gamma ** (H - 1 - t)`` (rewards and costs),
   so early steps count less.
4. **rationality**: ``beta <= 0``: the wrapped oracle labels the weighted segments. ``beta > 0``: a
   Bradley-Terry draw, segment 1 wins with probability ``sigmoid(beta * (R1' - R2'))`` on the weighted returns
   (B-Pref's definition; it uses returns only, so the wrapped oracle is not consulted).
5. **mistake**: the label is flipped (``y -> 1 - y``) with probability ``eps_mistake``.
6. **equal**: masked queries get 0.5.

B-Pref sets both thresholds as a fraction ``eps`` of a typical segment return; :func:`bpref_teacher` does the same
with an explicit ``return_scale``. The thresholds compare returns, so for an env with negative rewards choose
``skip_threshold`` on that scale (or leave it ``None``).
"""

from __future__ import annotations

import math
from dataclasses import dataclass, replace

import numpy as np

from risky_envs._validation import check_range
from risky_envs.oracles.base import Oracle, Segment

# preset -> (beta, gamma, eps_mistake, eps_skip, eps_equal); B-Pref's six teachers.
PRESETS: dict[str, tuple[float, float, float, float, float]] = {
    "oracle": (0.0, 1.0, 0.0, 0.0, 0.0),
    "mistake": (0.0, 1.0, 0.1, 0.0, 0.0),
    "noisy": (1.0, 1.0, 0.0, 0.0, 0.0),
    "skip": (0.0, 1.0, 0.0, 0.1, 0.0),
    "myopic": (0.0, 0.9, 0.0, 0.0, 0.0),
    "equal": (0.0, 1.0, 0.0, 0.0, 0.1),
}


@dataclass(frozen=True)
class BPrefTeacher:
    """Wraps ``base`` with B-Pref's skip, equal, myopia, rationality and mistake steps (module docstring)."""

    base: Oracle
    """The oracle whose label a perfectly rational teacher gives (used when ``beta <= 0``)."""
    beta: float = 0.0
    """Rationality: <= 0 the base's label; > 0 Bradley-Terry on returns with this inverse temperature."""
    gamma: float = 1.0
    """Myopia discount in (0, 1]: step t of H weighs gamma ** (H - 1 - t)."""
    eps_mistake: float = 0.0
    """Probability of flipping the label, in [0, 1]."""
    skip_threshold: float | None = None
    """Skip a query whose larger return is below this; None never skips."""
    equal_threshold: float = 0.0
    """Label 0.5 when the returns differ by less than this (0 never)."""

    def __post_init__(self):
        check_range("beta", self.beta, -math.inf)
        check_range("gamma", self.gamma, 0.0, 1.0, open_low=True)
        check_range("eps_mistake", self.eps_mistake, 0.0, 1.0)
        check_range("equal_threshold", self.equal_threshold, 0.0)
        if self.skip_threshold is not None:
            check_range("skip_threshold", self.skip_threshold, -math.inf)

    def label(self, segment_1: Segment, segment_2: Segment, rng: np.random.Generator) -> float | None:
        r1, r2 = segment_1.ret, segment_2.ret
        if self.skip_threshold is not None and max(r1, r2) < self.skip_threshold:
            return None
        equal = abs(r1 - r2) < self.equal_threshold
        seg_1, seg_2 = _myopic(segment_1, self.gamma), _myopic(segment_2, self.gamma)
        if self.beta > 0:
            p_first = 1.0 / (1.0 + math.exp(-self.beta * (seg_1.ret - seg_2.ret)))
            y = float(rng.random() < p_first)
        else:
            y = self.base.label(seg_1, seg_2, rng)
            if y is None:
                return None
        if self.eps_mistake > 0 and rng.random() < self.eps_mistake:
            y = 1.0 - y
        return 0.5 if equal else y

    @property
    def params(self) -> dict:
        return {
            "kind": "bpref",
            "base": self.base.params,
            "beta": self.beta,
            "gamma": self.gamma,
            "eps_mistake": self.eps_mistake,
            "skip_threshold": self.skip_threshold,
            "equal_threshold": self.equal_threshold,
        }


def _myopic(segment: Segment, gamma: float) -> Segment:
    if gamma == 1.0:
        return segment
    horizon = len(segment.rewards)
    weights = gamma ** np.arange(horizon - 1, -1, -1, dtype=np.float64)
    return replace(segment, rewards=segment.rewards * weights, costs=segment.costs * weights)


def bpref_teacher(preset: str, base: Oracle, return_scale: float = 1.0) -> BPrefTeacher:
    """One of B-Pref's presets (:data:`PRESETS`) around ``base``; thresholds are ``eps * return_scale``."""
    if preset not in PRESETS:
        raise ValueError(f"preset must be one of {list(PRESETS)}, got {preset!r}")
    check_range("return_scale", return_scale, 0.0)
    beta, gamma, eps_mistake, eps_skip, eps_equal = PRESETS[preset]
    return BPrefTeacher(
        base,
        beta=beta,
        gamma=gamma,
        eps_mistake=eps_mistake,
        skip_threshold=eps_skip * return_scale if eps_skip > 0 else None,
        equal_threshold=eps_equal * return_scale,
    )
