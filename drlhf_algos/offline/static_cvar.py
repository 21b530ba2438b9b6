"""Static CVaR policy improvement (Lim & Malik 2022; paper Eq. 13) on a threshold-augmented state.

The critic and actor see ``(x, q)``: q is the moving threshold, ``q <- (q - r) / gamma`` after each reward, and
actions maximise ``W(x, q, a) = E[-(q - Z(x, q, a))^+]``. Choices, written down here because the paper leaves
them open:

- **Threshold of offline tuples.** Offline data carries no q, so each sampled tuple gets a fresh
  ``q ~ U(low, high)`` per batch, and its target uses ``q' = (q - r) / gamma`` with the same (possibly freshly
  sampled) reward r: the critic learns ``Z(x, q, a)`` for every threshold of the range. The default range is the
  span of the data's discounted returns-to-go under ``N_RANGE_DRAWS`` draws of the reward source's rewards (its
  samples, not only their means: with reward noise the alpha-quantile of a path's return lies below its expected
  return), widened by 10% of the span on each side.
- **Initial threshold.** The paper sets q0 to the alpha-quantile of Z(x0, a0) with a0 = argmax CVaR_alpha. With
  a q-conditioned critic we maximise the Rockafellar-Uryasev objective ``q + W(x0, q, a) / alpha`` over a grid of
  q (and over actions): its maximum is CVaR_alpha and its maximiser the alpha-quantile, the same q0 when the
  critic is exact, without needing a q-free critic.
- **Ties.** When q lies below every quantile, W = 0 for all actions (all are CVaR-optimal); we break such ties by
  the mean, ``score = W + 1e-3 * mean``, so the agent keeps making progress.
- **Thresholds beyond the range.** The network input is q scaled to [-1, 1] over the range, and clamped there.
  Along an episode q moves by ``1 / gamma`` per step, so a return that strays from the planned quantile drives q
  far out of the range (on RiskySwimmer-v0, scaled values of 10^4 after 600 steps), where a network only
  extrapolates. Beyond the range W's maximiser no longer depends on q: above it (q over every return) W = E[Z] - q,
  whose best action is the mean's, as at the upper edge; below it W = 0 for every action and the mean breaks the
  tie, as at the lower edge. So the edge's input is the right one there; the score itself uses q unclamped.
"""

from __future__ import annotations

import numpy as np
import torch

from .data import OfflineDataset
from .losses import rockafellar_uryasev, static_cvar_score

TIE_BREAK = 1e-3
RANGE_MARGIN = 0.1
N_RANGE_DRAWS = 16


def threshold_range_from_data(
    dataset: OfflineDataset, rewards, gamma: float, n_draws: int = N_RANGE_DRAWS, seed: int = 0
) -> tuple[float, float]:
    """Span of the discounted returns-to-go, widened by 10% on each side (at least 1.0 wide).

    ``rewards`` is a reward source (its returns under ``n_draws`` draws of every transition's reward, from a
    generator seeded with ``seed``; one draw suffices for sources with fixed rewards) or an array (N,) of rewards.
    """
    if callable(rewards):
        indices, rng = np.arange(len(dataset)), np.random.default_rng(seed)
        first = np.asarray(rewards(indices, rng))
        draws = [first] + [np.asarray(rewards(indices, rng)) for _ in range(n_draws - 1)]
        if all(np.array_equal(d, first) for d in draws[1:]):
            draws = [first]
        rewards = np.stack(draws)
    returns = dataset.returns_to_go(rewards, gamma)
    low, high = float(returns.min()), float(returns.max())
    margin = max(RANGE_MARGIN * (high - low), 0.5)
    return low - margin, high + margin


class ThresholdScaler(torch.nn.Module):
    """Samples thresholds in ``[low, high]`` and maps them to the network input scale [-1, 1].

    ``low`` and ``high`` are floats, or one per seed of a population (bounds (S, 2); thresholds then (S, B)).
    """

    def __init__(self, low, high):
        super().__init__()
        bounds = torch.stack([torch.as_tensor(low, dtype=torch.float32), torch.as_tensor(high, dtype=torch.float32)])
        self.register_buffer("bounds", bounds.movedim(0, -1).contiguous())

    @property
    def low(self) -> float:
        return float(self.bounds[0])

    @property
    def high(self) -> float:
        return float(self.bounds[1])

    def sample(self, n: int) -> torch.Tensor:
        return self.scale(torch.rand(n, device=self.bounds.device))

    def scale(self, uniforms: torch.Tensor) -> torch.Tensor:
        """Thresholds ``low + (high - low) * u`` from uniforms u ((B,), or (S, B) for a population)."""
        low, high = self.bounds[..., :1], self.bounds[..., 1:]
        return low + (high - low) * uniforms

    def grid(self, n: int) -> torch.Tensor:
        return torch.linspace(self.low, self.high, n, device=self.bounds.device)

    def normalised(self, threshold: torch.Tensor) -> torch.Tensor:
        """Thresholds ((B,), or (S, B)) mapped linearly so that the range is [-1, 1]; not clamped."""
        low, high = self.bounds[..., :1], self.bounds[..., 1:]
        return 2 * (threshold - low) / (high - low) - 1

    def augment(self, x: torch.Tensor, threshold: torch.Tensor) -> torch.Tensor:
        """Append the scaled threshold ((B,), or (S, B)), clamped to [-1, 1], to x ((B, d), or (S, B, d)) ->
        ([S,] B, d + 1)."""
        return torch.cat([x, self.normalised(threshold).clamp(-1.0, 1.0).unsqueeze(-1)], dim=-1)


def tie_broken_score(quantiles: torch.Tensor, threshold: torch.Tensor) -> torch.Tensor:
    """W plus a small multiple of the mean, for quantiles (..., N) and threshold (...)."""
    return static_cvar_score(quantiles, threshold) + TIE_BREAK * quantiles.mean(-1)


def discrete_static_cvar_actions(quantiles: torch.Tensor, threshold: torch.Tensor) -> torch.Tensor:
    """Greedy actions (B,) from quantiles (B, N, A) at threshold (B,)."""
    assert quantiles.dim() == 3 and threshold.shape == quantiles.shape[:1], f"{quantiles.shape}, {threshold.shape}"
    return tie_broken_score(quantiles.transpose(1, 2), threshold.unsqueeze(-1)).argmax(-1)


def best_initial_threshold(values_at: callable, grid: torch.Tensor, alpha: float) -> torch.Tensor:
    """The q of ``grid`` (G,) maximising ``q + W(q) / alpha``, for B states at once.

    ``values_at(q)`` returns the quantiles (B, G, N) (continuous, at the actor's action) or (B, G, N, A)
    (discrete, all actions) of each state at each candidate threshold; returns thresholds (B,).
    """
    quantiles = values_at(grid)
    if quantiles.dim() == 4:  # discrete: the best action at each threshold
        ru = rockafellar_uryasev(quantiles.transpose(2, 3), grid.view(1, -1, 1), alpha).amax(-1)  # (B, G)
    else:
        ru = rockafellar_uryasev(quantiles, grid.view(1, -1), alpha)  # (B, G)
    return grid[ru.argmax(-1)]
