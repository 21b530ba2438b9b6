"""Proper scoring rules that fit a Gaussian segment return to refined returns (Eq. 9's ``dist``), in closed form.

With independent Gaussian step rewards ``N(mu_t, sigma_t^2)`` the discounted segment return is Gaussian,
``N(m, s^2)`` with ``m = sum_t g^t mu_t`` and ``s^2 = sum_t g^(2t) sigma_t^2`` (:func:`return_moments`). Against
draws ``y`` of the item's posterior (perturb-and-MAP refined returns) the closed-form scores are

- CRPS (:func:`gaussian_crps`): ``s [z (2 Phi(z) - 1) + 2 phi(z) - 1 / sqrt(pi)]`` with ``z = (y - m) / s``
  (Gneiting & Raftery 2007, Eq. 21); the energy score's expectation, without its sampling noise;
- NLL (:func:`gaussian_nll`): ``log s + (y - m)^2 / (2 s^2)`` (constant dropped).

Both are proper: their expectation over ``y`` is smallest when ``N(m, s^2)`` is the law of ``y``, so ``s`` fits the
posterior's spread. Both are averaged over draws and segments (a mean, so the loss does not grow with batch size or
the number of draws).

:func:`precondition_spread` leaves ``s`` unchanged and divides the gradient of ``log s`` by ``s`` (detached): a score in
return units has ``d/dm = O(1)`` but ``d/dlog s = O(s)``, so at spreads well below 1 the spread learns much slower
than the mean through the network they share; after it both gradients are dimensionless.
"""

from __future__ import annotations

import math

import torch

__all__ = ["gaussian_crps", "gaussian_nll", "precondition_spread", "return_moments"]

_INV_SQRT_PI = 1.0 / math.sqrt(math.pi)
_INV_SQRT_2PI = 1.0 / math.sqrt(2.0 * math.pi)


def return_moments(
    mean: torch.Tensor, std: torch.Tensor, mask: torch.Tensor, discount: float = 1.0
) -> tuple[torch.Tensor, torch.Tensor]:
    """``(m, s)`` of the discounted segment return: per-step (B, T) mean, std and mask -> (B,), (B,)."""
    weights = discount ** torch.arange(mean.shape[-1], dtype=mean.dtype, device=mean.device) * mask
    return (mean * weights).sum(-1), torch.sqrt((std**2 * weights**2).sum(-1))


def precondition_spread(std: torch.Tensor) -> torch.Tensor:
    """``std`` itself, with the gradient of ``log std`` divided by ``std`` (per element, detached)."""
    fixed = std.detach()
    log_std = torch.log(std)
    return fixed * torch.exp((log_std - log_std.detach()) / fixed)


def gaussian_crps(mean: torch.Tensor, std: torch.Tensor, targets: torch.Tensor) -> torch.Tensor:
    """Mean CRPS of ``N(mean, std^2)`` (B,) against ``targets`` (S, B) draws: a scalar."""
    z = (targets - mean) / std
    pdf = torch.exp(-0.5 * z**2) * _INV_SQRT_2PI
    cdf = 0.5 * (1.0 + torch.erf(z / math.sqrt(2.0)))
    return (std * (z * (2.0 * cdf - 1.0) + 2.0 * pdf - _INV_SQRT_PI)).mean()


def gaussian_nll(mean: torch.Tensor, std: torch.Tensor, targets: torch.Tensor) -> torch.Tensor:
    """Mean negative log-likelihood (without ``log sqrt(2 pi)``) of ``targets`` (S, B) under ``N(mean, std^2)``."""
    return (torch.log(std) + 0.5 * ((targets - mean) / std) ** 2).mean()
