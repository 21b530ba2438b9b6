"""Pure loss and risk functions of the offline learners, each testable against a closed form.

Shapes: ``B`` batch, ``N`` quantile fractions of the prediction, ``M`` of the target, ``K`` sampled actions.
"""

from __future__ import annotations

import torch
import torch.nn.functional as F


def quantile_huber_loss(
    pred: torch.Tensor, target: torch.Tensor, taus: torch.Tensor, kappa: float = 1.0, keep: int = 0
) -> torch.Tensor:
    """Quantile-Huber TD loss (paper Eq. 12; Dabney et al. 2018), the mean over batch, N fractions and M targets.

    pred (..., N) predicted quantiles at fractions taus (..., N); target (..., M) target samples (no gradient).
    ``rho(u) = |tau - 1{u < 0}| * huber_kappa(u) / kappa`` with ``u = target_j - pred_i``. Eq. 12 and CODAC's code
    average over the predicted fractions (CODAC: ``rho.sum(-1).mean()`` with target weights summing to 1), so the
    loss does not grow with N and the conservative weight keeps its meaning next to it. ``keep`` leading dims
    (a population's seeds) are kept: the mean is then taken over the rest, one loss per leading index.
    """
    assert pred.shape == taus.shape, f"pred {tuple(pred.shape)} and taus {tuple(taus.shape)} differ"
    assert pred.shape[:-1] == target.shape[:-1], f"pred {tuple(pred.shape)} vs target {tuple(target.shape)}"
    u = target.detach().unsqueeze(-2) - pred.unsqueeze(-1)  # (..., N, M)
    huber = F.huber_loss(u, torch.zeros_like(u), reduction="none", delta=kappa)
    weight = torch.abs(taus.unsqueeze(-1) - (u.detach() < 0).to(u.dtype))
    loss = weight * huber / kappa
    return loss.mean() if keep == 0 else loss.flatten(keep).mean(-1)


def conservative_penalty(ood_values: torch.Tensor, data_values: torch.Tensor, temperature: float = 1.0) -> torch.Tensor:
    """CQL/CDE gap ``temp * logsumexp(Q_ood / temp) - Q_data`` (Eq. 11), mean over the batch.

    ood_values (..., B, K) values of K actions per state (importance weights already subtracted);
    data_values (..., B) values of the dataset actions. Leading dims (ensemble members) are kept.
    """
    assert ood_values.shape[:-1] == data_values.shape, f"{tuple(ood_values.shape)} vs {tuple(data_values.shape)}"
    return (temperature * torch.logsumexp(ood_values / temperature, dim=-1) - data_values).mean(-1)


def lagrange_multiplier_loss(log_multiplier: torch.Tensor, penalty: torch.Tensor, threshold: float) -> torch.Tensor:
    """Dual loss for the CQL Lagrange multiplier: minimising it raises the multiplier while penalty > threshold.

    Summed over independent multipliers (one per seed of a population), so each gets the gradient it gets alone.
    """
    return -(log_multiplier.exp() * (penalty.detach() - threshold)).sum()


def entropy_temperature_loss(log_alpha: torch.Tensor, log_prob: torch.Tensor, target_entropy: float) -> torch.Tensor:
    """SAC's automatic entropy tuning loss: log_alpha () and log_prob (B,), or one per seed, (S,) and (S, B) (the
    seeds' losses summed, so each gets the gradient it gets alone)."""
    if log_alpha.dim() == 0:
        return -(log_alpha * (log_prob.detach() + target_entropy)).mean()
    return -(log_alpha.unsqueeze(-1) * (log_prob.detach() + target_entropy)).mean(-1).sum()


def cvar_fractions(shape: tuple[int, ...], alpha: float, device=None) -> torch.Tensor:
    """Fractions ``alpha * u, u ~ U(0, 1)``: the mean of quantiles at these fractions is an unbiased CVaR_alpha.

    This is the IQN form of the CVaR distortion (Dabney et al. 2018). CODAC's code instead weights uniform fractions
    by the distortion derivative 1/alpha clipped at 5, which for alpha = 0.1 halves the CVaR term relative to the
    entropy bonus; we do not reproduce that clip, so ``cvar_alpha`` means what it says.
    """
    return alpha * torch.rand(shape, device=device)


def cvar_of_quantiles(quantiles: torch.Tensor, alpha: float) -> torch.Tensor:
    """CVaR_alpha of a uniform mixture of N Diracs (quantiles at fractions (i + 0.5)/N), over the last dim.

    Exact for the mixture: the lowest ``floor(alpha N)`` atoms count fully and the next one by the remainder.
    """
    n = quantiles.shape[-1]
    if not 0.0 < alpha <= 1.0:
        raise ValueError(f"alpha must be in (0, 1], got {alpha}")
    mass = torch.clamp(alpha * n - torch.arange(n, dtype=quantiles.dtype, device=quantiles.device), 0.0, 1.0)
    return (torch.sort(quantiles, dim=-1).values * mass).sum(-1) / (alpha * n)


def static_cvar_score(quantiles: torch.Tensor, threshold: torch.Tensor) -> torch.Tensor:
    """Lim & Malik's ``W(x, q, a) = E[-(q - Z)^+]`` (paper Eq. 13) from quantiles (..., N), threshold (...)."""
    return -torch.relu(threshold.unsqueeze(-1) - quantiles).mean(-1)


def rockafellar_uryasev(quantiles: torch.Tensor, threshold: torch.Tensor, alpha: float) -> torch.Tensor:
    """``q + W(q) / alpha``: its maximum over q is CVaR_alpha(Z), reached at the alpha-quantile of Z."""
    return threshold + static_cvar_score(quantiles, threshold) / alpha


def next_threshold(threshold: torch.Tensor, reward: torch.Tensor, gamma: float) -> torch.Tensor:
    """The moving threshold ``q <- (q - r) / gamma`` of static CVaR (paper Sec. 5.2)."""
    return (threshold - reward) / gamma
