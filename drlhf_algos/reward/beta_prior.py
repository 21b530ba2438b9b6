"""The informative Beta prior (Section 4.2): a transformer over a segment gives ``(alpha_tau, beta_tau) > 0``.

``phi(tau)`` is the probability that ``tau`` beats an average segment (strength 1). The variational posterior
``q(phi | tau) = Beta(alpha_tau, beta_tau)`` maximises the ELBo of Eq. 6,

    sum_tau [ sum_{(tau, tau') in D} E_q log phi(tau) + sum_{(tau', tau) in D} E_q log(1 - phi(tau))
              - KL(q(phi | tau) || Beta(alpha_0, beta_0)) ],

with soft labels weighting the two outcomes of each pair. Eq. 6 prints the losing term as ``-E_q log phi``, which is
unbounded above as phi -> 0; we read it as the Bernoulli log-likelihood ``E_q log(1 - phi)`` above, whose maximiser
over a free Beta is the conjugate posterior ``Beta(alpha_0 + wins, beta_0 + losses)``. The KL is Eq. 7 (Dirichlet
VAE form). The expectation is a Monte-Carlo average over ``Beta.rsample`` draws (or, with ``elbo_samples = 0``, its
closed form ``psi(alpha) - psi(alpha + beta)``). In a mini-batch of pairs each segment's KL is divided by the number
of table rows it appears in, so that over the table it counts once per segment, as in Eq. 6.
"""

from __future__ import annotations

import dataclasses

import numpy as np
import torch
from torch import nn
from torch.distributions import Beta

from drlhf_algos.preferences import PairSampler, PreferenceData, gather_segments
from drlhf_algos.reward._training import reseed, run_steps
from drlhf_algos.reward.networks import TransformerConfig, build_network

__all__ = ["BetaPriorConfig", "BetaPriorModel", "beta_elbo", "beta_kl", "fit_beta_prior", "prior_concentrations"]


@dataclasses.dataclass(frozen=True)
class BetaPriorConfig:
    """The Beta-prior network f^Beta and its variational training (Eq. 6)."""

    network: TransformerConfig = TransformerConfig()
    """Segment encoder (the paper uses a transformer, Appendix B.1)."""
    steps: int = 5000
    """Optimiser steps."""
    batch_size: int = 64
    """Segment pairs per step."""
    learning_rate: float = 1e-4
    """Adam learning rate."""
    weight_decay: float = 1e-4
    """AdamW weight decay."""
    alpha0: float = 1.0
    """alpha_0 of the initial belief Beta(alpha_0, beta_0)."""
    beta0: float = 1.0
    """beta_0 of the initial belief."""
    elbo_samples: int = 8
    """Beta.rsample draws per segment for E_q log phi; 0 uses the closed form."""
    min_concentration: float = 1e-3
    """Floor added to the concentrations so alpha, beta > 0."""


def beta_kl(alpha, beta, alpha0, beta0) -> torch.Tensor:
    """Eq. 7: KL(Beta(alpha, beta) || Beta(alpha0, beta0)), elementwise."""
    alpha, beta = torch.as_tensor(alpha), torch.as_tensor(beta)
    alpha0, beta0 = torch.as_tensor(alpha0, dtype=alpha.dtype), torch.as_tensor(beta0, dtype=alpha.dtype)
    total = torch.digamma(alpha + beta)
    return (
        torch.lgamma(alpha + beta)
        - torch.lgamma(alpha0 + beta0)
        + torch.lgamma(alpha0)
        + torch.lgamma(beta0)
        - torch.lgamma(alpha)
        - torch.lgamma(beta)
        + (alpha - alpha0) * (torch.digamma(alpha) - total)
        + (beta - beta0) * (torch.digamma(beta) - total)
    )


def beta_elbo(alpha, beta, wins, losses, kl_weight, alpha0, beta0, num_samples: int = 0) -> torch.Tensor:
    """Per-segment ELBo term: ``wins E_q log phi + losses E_q log(1 - phi) - kl_weight KL`` (elementwise)."""
    if num_samples > 0:
        phi = Beta(alpha, beta).rsample((num_samples,)).clamp(1e-6, 1 - 1e-6)
        log_phi, log_not_phi = torch.log(phi).mean(0), torch.log1p(-phi).mean(0)
    else:
        total = torch.digamma(alpha + beta)
        log_phi, log_not_phi = torch.digamma(alpha) - total, torch.digamma(beta) - total
    return wins * log_phi + losses * log_not_phi - kl_weight * beta_kl(alpha, beta, alpha0, beta0)


LOG_CONCENTRATION_RANGE = (-10.0, 10.0)
"""Clamp of the log-concentrations (alpha, beta in about [4.5e-5, 2.2e4])."""


class BetaPriorModel(nn.Module):
    """``f^Beta``: per-step encoder outputs averaged over a segment's real steps, then exp -> (alpha, beta).

    The outputs are log-concentrations: an item compared hundreds of times has a conjugate ``alpha + beta`` in the
    hundreds, which a softplus (linear) head reaches only after very long training.
    """

    def __init__(self, config: BetaPriorConfig, obs_dim: int, act_dim: int, context_length: int | None = None):
        super().__init__()
        self.config, self.obs_dim, self.act_dim, self.context_length = config, obs_dim, act_dim, context_length
        self.network = build_network(config.network, obs_dim, act_dim, 2)

    def concentrations(self, observations, actions, mask) -> tuple[torch.Tensor, torch.Tensor]:
        """``(alpha, beta)``, each (B,), for segments (B, T, ·) with mask (B, T)."""
        out = self.network(observations, actions)  # (B, T, 2)
        weights = mask.unsqueeze(-1).to(out.dtype)
        pooled = (out * weights).sum(1) / weights.sum(1).clamp_min(1.0)
        conc = torch.exp(pooled.clamp(*LOG_CONCENTRATION_RANGE)) + self.config.min_concentration
        return conc[:, 0], conc[:, 1]


@torch.no_grad()
def prior_concentrations(model: BetaPriorModel, data: PreferenceData, batch_size: int = 256):
    """(alpha, beta) as float64 numpy arrays (S,) for every unique segment of ``data`` (``data.segments``)."""
    model.eval()
    num_items = data.segments.episodes.shape[0]
    alphas, betas = [], []
    for begin in range(0, num_items, batch_size):
        seg = gather_segments(data, np.arange(begin, min(begin + batch_size, num_items)))
        alpha, beta = model.concentrations(seg.observations, seg.actions, seg.mask)
        alphas.append(alpha.double().numpy())
        betas.append(beta.double().numpy())
    return np.concatenate(alphas), np.concatenate(betas)


def fit_beta_prior(
    data: PreferenceData, config: BetaPriorConfig = BetaPriorConfig(), seed: int = 0, items=None, device="cpu"
):
    """Train ``f^Beta`` by maximising the ELBo of Eq. 6 over mini-batches of pairs.

    ``items`` ``(index, n)`` (:func:`~drlhf_algos.reward.items.map_items`) makes the KL count once per item rather
    than once per unique segment, so that the optimum is the conjugate posterior of each item's pooled counts.
    ``device``: where it is fitted (a torch device); the model is returned on the CPU.
    """
    torch.manual_seed(seed)
    model = BetaPriorModel(config, data.obs_dim, data.act_dim, data.segment_length).to(device)
    sampler = PairSampler(data, config.batch_size, seed)
    pair_items = data.segments.pair_items
    num_segments = data.segments.episodes.shape[0]
    index, n = (np.arange(num_segments), num_segments) if items is None else items
    appearances = np.bincount(index[pair_items.reshape(-1)], minlength=n)[index]  # table rows of each one's item
    generator_seed = seed

    def loss_fn(step):
        rows = sampler.sample_rows()
        items = pair_items[rows]  # (B, 2)
        seg = gather_segments(data, items.T.reshape(-1))  # first segments, then second segments
        alpha, beta = model.concentrations(seg.observations.to(device), seg.actions.to(device), seg.mask.to(device))
        label = torch.from_numpy(data.labels[rows].astype(np.float32)).to(device)
        wins = torch.cat([label, 1 - label])
        kl_weight = torch.from_numpy(1.0 / appearances[items.T.reshape(-1)].astype(np.float32)).to(device)
        reseed(generator_seed + step, torch.device(device))  # rsample noise: reproducible per step
        elbo = beta_elbo(alpha, beta, wins, 1 - wins, kl_weight, config.alpha0, config.beta0, config.elbo_samples)
        return -elbo.sum() / len(rows)

    model.train()
    model.losses = run_steps(model.parameters(), loss_fn, config.steps, config.learning_rate, config.weight_decay)
    return model.cpu().eval()
