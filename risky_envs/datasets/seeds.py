"""Seeds derived from a path of integers, so each stage of a build draws independently of how much the others use."""

from __future__ import annotations

import numpy as np


def derive_seed(*entropy: int) -> int:
    """A 32-bit seed from a path of integers (``SeedSequence`` spreads them)."""
    return int(np.random.SeedSequence(list(entropy)).generate_state(1)[0])
