"""A crowd of simulated annotators with different risk attitudes and noise, mixed in given proportions."""

from __future__ import annotations

from collections.abc import Sequence
from dataclasses import dataclass

import numpy as np

from risky_envs.oracles.base import Oracle, Segment


@dataclass(frozen=True)
class Annotator:
    """A named oracle. Its index in the :class:`Crowd` is the ``annotator`` id written with each label."""

    name: str
    """Human-readable name, e.g. "risk-seeking expert"."""
    oracle: Oracle
    """Who labels the queries this annotator answers."""


@dataclass(frozen=True)
class Crowd:
    """Each query goes to one annotator, drawn with probability ``weights[i] / sum(weights)``.

    A single annotator is a crowd of one (id 0). :meth:`label` draws the annotator first, then the label, both
    from ``rng``, so the same seed and query order give the same table.
    """

    annotators: tuple[Annotator, ...]
    """The annotators; index = annotator id."""
    weights: tuple[float, ...]
    """Relative share of queries each annotator answers (>= 0, not all zero)."""

    def __post_init__(self):
        if not self.annotators:
            raise ValueError("annotators must not be empty")
        if len(self.weights) != len(self.annotators):
            raise ValueError(f"weights has {len(self.weights)} entries for {len(self.annotators)} annotators")
        w = np.asarray(self.weights, dtype=np.float64)
        if not np.all(np.isfinite(w)) or np.any(w < 0) or w.sum() <= 0:
            raise ValueError(f"weights must be finite, >= 0 and not all zero, got {list(self.weights)}")

    @classmethod
    def of(cls, members: Sequence[tuple[str, Oracle, float]]) -> Crowd:
        """Build from ``(name, oracle, weight)`` triples."""
        return cls(tuple(Annotator(n, o) for n, o, _ in members), tuple(float(w) for _, _, w in members))

    @property
    def proportions(self) -> np.ndarray:
        w = np.asarray(self.weights, dtype=np.float64)
        return w / w.sum()

    def label(self, segment_1: Segment, segment_2: Segment, rng: np.random.Generator) -> tuple[float | None, int]:
        """``(label or None if skipped, annotator id)``."""
        annotator_id = int(rng.choice(len(self.annotators), p=self.proportions)) if len(self.annotators) > 1 else 0
        return self.annotators[annotator_id].oracle.label(segment_1, segment_2, rng), annotator_id

    def describe(self) -> list[dict]:
        """The ``preference_annotators`` metadata: ``{"name", "params"}`` per annotator id."""
        pairs = zip(self.annotators, self.weights, strict=True)
        return [{"name": a.name, "params": {**a.oracle.params, "weight": w}} for a, w in pairs]
