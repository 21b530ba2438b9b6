"""The shared optimisation loop of the reward learners: seeded, step-budgeted, gradient-clipped Adam."""

from __future__ import annotations

from collections.abc import Callable, Iterable

import torch

__all__ = ["child_seeds", "run_steps"]


def child_seeds(seed: int, count: int) -> list[int]:
    """``count`` independent 32-bit seeds derived from ``seed`` (numpy's SeedSequence)."""
    import numpy as np

    return [int(s.generate_state(1)[0]) for s in np.random.SeedSequence(seed).spawn(count)]


def run_steps(
    parameters: Iterable[torch.nn.Parameter],
    loss_fn: Callable[[int], torch.Tensor],
    steps: int,
    learning_rate: float,
    weight_decay: float = 0.0,
    max_grad_norm: float | None = 10.0,
) -> list[float]:
    """Minimise ``loss_fn(step)`` for ``steps`` Adam(W) steps; returns the loss of every step."""
    parameters = list(parameters)
    optimiser = torch.optim.AdamW(parameters, lr=learning_rate, weight_decay=weight_decay)
    losses = []
    for step in range(steps):
        loss = loss_fn(step)
        optimiser.zero_grad(set_to_none=True)
        loss.backward()
        if max_grad_norm is not None:
            torch.nn.utils.clip_grad_norm_(parameters, max_grad_norm)
        optimiser.step()
        losses.append(float(loss.detach()))
    return losses
