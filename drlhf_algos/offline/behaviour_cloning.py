"""Behaviour cloning: the actions regressed on the observations, the check that a dataset's actions are learnable.

Not a benchmark method (it ignores rewards and preferences); it answers whether a behaviour policy's actions are a
function of what the observation shows, which every offline learner here relies on (`results/ant-v1/`).
"""

from __future__ import annotations

from collections.abc import Callable

import numpy as np
import torch

__all__ = ["behaviour_cloning"]


def behaviour_cloning(
    observations: np.ndarray,
    actions: np.ndarray,
    *,
    updates: int,
    seed: int,
    hidden: int = 256,
    learning_rate: float = 1e-3,
    batch_size: int = 256,
) -> tuple[Callable[[np.ndarray], np.ndarray], float]:
    """Fit a two-layer ReLU MLP with a tanh output to ``actions`` (in [-1, 1]) by mean squared error, on
    standardised observations (Adam, uniform minibatches); return ``obs -> action`` and the last batch's loss."""
    torch.manual_seed(seed)
    mean, std = observations.mean(0), observations.std(0) + 1e-3
    x = torch.as_tensor((observations - mean) / std, dtype=torch.float32)
    y = torch.as_tensor(actions, dtype=torch.float32)
    net = torch.nn.Sequential(
        torch.nn.Linear(x.shape[1], hidden), torch.nn.ReLU(), torch.nn.Linear(hidden, hidden), torch.nn.ReLU(),
        torch.nn.Linear(hidden, y.shape[1]), torch.nn.Tanh(),
    )  # fmt: skip
    optimiser = torch.optim.Adam(net.parameters(), lr=learning_rate)
    generator = torch.Generator().manual_seed(seed)
    loss = torch.zeros(())
    for _ in range(updates):
        batch = torch.randint(len(x), (batch_size,), generator=generator)
        loss = torch.mean((net(x[batch]) - y[batch]) ** 2)
        optimiser.zero_grad()
        loss.backward()
        optimiser.step()

    def act(obs: np.ndarray) -> np.ndarray:
        with torch.no_grad():
            return net(torch.as_tensor((obs - mean) / std, dtype=torch.float32)[None])[0].numpy()

    return act, float(loss.item())
