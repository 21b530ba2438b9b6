"""What an oracle sees and what it must do: the :class:`Segment` record and the :class:`Oracle` protocol."""

from __future__ import annotations

from dataclasses import dataclass
from typing import Protocol

import numpy as np


@dataclass(frozen=True)
class Segment:
    """One segment of a Minari episode, with the privileged data a simulated annotator may look at.

    Step ``k`` of the segment is transition ``start + k`` of the episode: ``rewards[k]`` is its reward and
    ``costs[k]`` the cost of the state it leads to (``infos["cost"][start + k + 1]``), so ``costs.sum()`` is the
    number of steps the segment spends in a risky region.
    """

    rewards: np.ndarray  # (L,) float
    costs: np.ndarray  # (L,) float, 1.0 where the step ends in a risky region
    policy: str  # behaviour policy variant that produced the episode, e.g. "risky" or "risk_averse"
    episode: int = -1  # Minari episode id (informational)
    start: int = 0  # first step of the segment in its episode (informational)

    @property
    def ret(self) -> float:
        """Undiscounted segment return."""
        return float(np.sum(self.rewards))

    @property
    def risky_steps(self) -> float:
        """Steps spent in a risky region."""
        return float(np.sum(self.costs))


class Oracle(Protocol):
    """A simulated annotator.

    ``label`` returns the probability that ``segment_1`` is preferred (1.0: first wins, 0.0: second wins,
    0.5: tie), or ``None`` when the annotator skips the query. Every random draw comes from ``rng``.
    ``params`` describes the annotator as JSON-plain data (recorded in the dataset metadata).
    """

    def label(self, segment_1: Segment, segment_2: Segment, rng: np.random.Generator) -> float | None: ...

    @property
    def params(self) -> dict: ...
