"""The shared optimisation loop of the reward learners: seeded, step-budgeted, gradient-clipped Adam.

Progress bars (tqdm: steps done and the latest loss) are opt-in: ``run_steps(..., progress=True)``, or every loop
inside ``with progress_bars():`` (what ``fit_reward_model(..., progress=True)`` does), so the learners need no
``progress`` field of their own.
"""

from __future__ import annotations

import contextvars
from collections.abc import Callable, Iterable, Iterator
from contextlib import contextmanager

import torch

__all__ = ["child_seeds", "progress_bars", "reseed", "run_steps"]

_PROGRESS = contextvars.ContextVar("drlhf_reward_progress", default=False)
_POSTFIX_UPDATES = 50  # refresh the loss shown about this many times per loop, not every step


def reseed(seed: int, device: torch.device) -> None:
    """``torch.manual_seed(seed)`` for the generator that draws on ``device`` only: the same draws there, at a
    fraction of the cost per call (``torch.manual_seed`` also seeds every accelerator backend)."""
    if device.type == "cpu":
        torch.default_generator.manual_seed(seed)
    else:
        torch.manual_seed(seed)


def child_seeds(seed: int, count: int) -> list[int]:
    """``count`` independent 32-bit seeds derived from ``seed`` (numpy's SeedSequence)."""
    import numpy as np

    return [int(s.generate_state(1)[0]) for s in np.random.SeedSequence(seed).spawn(count)]


@contextmanager
def progress_bars(enabled: bool = True) -> Iterator[None]:
    """Within the block, :func:`run_steps` draws a progress bar unless told otherwise."""
    token = _PROGRESS.set(enabled)
    try:
        yield
    finally:
        _PROGRESS.reset(token)


def run_steps(
    parameters: Iterable[torch.nn.Parameter],
    loss_fn: Callable[[int], torch.Tensor],
    steps: int,
    learning_rate: float,
    weight_decay: float = 0.0,
    max_grad_norm: float | None = 10.0,
    progress: bool | None = None,
    desc: str = "reward model steps",
) -> list[float]:
    """Minimise ``loss_fn(step)`` for ``steps`` Adam(W) steps; returns the loss of every step.

    ``progress``: draw a tqdm bar (None: as the enclosing :func:`progress_bars` says; default off).
    """
    parameters = list(parameters)
    optimiser = torch.optim.AdamW(parameters, lr=learning_rate, weight_decay=weight_decay)
    bar = _bar(steps, desc) if (_PROGRESS.get() if progress is None else progress) else None
    every = max(1, steps // _POSTFIX_UPDATES)
    losses = []
    for step in range(steps):
        loss = loss_fn(step)
        optimiser.zero_grad(set_to_none=True)
        loss.backward()
        if max_grad_norm is not None:
            torch.nn.utils.clip_grad_norm_(parameters, max_grad_norm)
        optimiser.step()
        losses.append(float(loss.detach()))
        if bar is not None:
            if step % every == 0 or step == steps - 1:
                bar.set_postfix(loss=f"{losses[-1]:.4g}", refresh=False)
            bar.update(1)
    if bar is not None:
        bar.close()
    return losses


def _bar(steps: int, desc: str):
    from tqdm.auto import tqdm

    return tqdm(total=steps, desc=desc, leave=False)
