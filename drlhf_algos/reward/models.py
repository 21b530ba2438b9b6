"""Reward models: per-step mean, std and samples, with one interface for every learner.

A model maps a batch of segments ``(B, T, ·)`` to per-step ``mean`` and ``std`` ``(B, T)``. Its per-step reward
distribution is ``Normal(mean, std)``, independent across steps (``std = 0`` for point models, whose samples are the
mean). ``context_length`` is None for Markovian models and the training segment length for transformers: the
relabeller uses it to cut episodes into windows.
"""

from __future__ import annotations

import math

import torch
from torch import nn
from torch.nn import functional as F

from drlhf_algos.reward.networks import MLPConfig, build_network

__all__ = ["GaussianRewardModel", "PointRewardModel", "RewardModel", "model_device", "segment_returns"]


def segment_returns(values: torch.Tensor, mask: torch.Tensor, discount: float = 1.0) -> torch.Tensor:
    """``sum_t discount^t values[..., t]`` over real steps: (..., T) -> (...,)."""
    weights = discount ** torch.arange(values.shape[-1], dtype=values.dtype, device=values.device)
    return (values * weights * mask).sum(-1)


def model_device(model: nn.Module) -> torch.device:
    """The device of ``model``'s parameters."""
    return next(model.parameters()).device


class RewardModel(nn.Module):
    """Base class: subclasses implement :meth:`predict`; built from ``(config, obs_dim, act_dim, context_length)``."""

    def __init__(self, config, obs_dim: int, act_dim: int, context_length: int | None):
        super().__init__()
        self.config, self.obs_dim, self.act_dim = config, obs_dim, act_dim
        markovian = isinstance(config.network, MLPConfig)
        self.context_length = None if markovian else context_length

    def predict(self, observations: torch.Tensor, actions: torch.Tensor) -> tuple[torch.Tensor, torch.Tensor]:
        """Per-step ``(mean, std)``, each (B, T)."""
        raise NotImplementedError

    def sample(
        self, observations: torch.Tensor, actions: torch.Tensor, num_samples: int, generator=None
    ) -> torch.Tensor:
        """(num_samples, B, T) reparameterised per-step reward samples ``mean + std * eps``."""
        mean, std = self.predict(observations, actions)
        eps = torch.randn((num_samples, *mean.shape), generator=generator, dtype=mean.dtype, device=mean.device)
        return mean + std * eps


class PointRewardModel(RewardModel):
    """A deterministic per-step reward ``r_t`` (Bradley-Terry maximum likelihood, Eq. 1)."""

    def __init__(self, config, obs_dim: int, act_dim: int, context_length: int | None):
        super().__init__(config, obs_dim, act_dim, context_length)
        self.network = build_network(config.network, obs_dim, act_dim, 1)

    def predict(self, observations, actions):
        mean = self.network(observations, actions).squeeze(-1)
        return mean, torch.zeros_like(mean)


class GaussianRewardModel(RewardModel):
    """Per-step ``(mu_t, sigma_t)`` (Eq. 10).

    With the energy score (``config.loss == "energy"``) ``sigma_t = softplus(raw) + config.min_std``. With a
    closed-form loss ``sigma_t = sigma_scale * softplus(raw) / log 2 + min_std`` and the sigma output's weights start
    at zero, so every step starts at ``sigma_scale + min_std``; the learner sets the ``sigma_scale`` buffer before
    training (:class:`~drlhf_algos.reward.distributional.DistributionalConfig`, ``sigma_init``).
    """

    def __init__(self, config, obs_dim: int, act_dim: int, context_length: int | None):
        super().__init__(config, obs_dim, act_dim, context_length)
        self.network = build_network(config.network, obs_dim, act_dim, 2)
        self.scaled = getattr(config, "loss", "energy") != "energy"
        if self.scaled:
            self.register_buffer("sigma_scale", torch.ones(()))
            head = [m for m in self.network.modules() if isinstance(m, nn.Linear)][-1]
            with torch.no_grad():
                head.weight[1].zero_()
                head.bias[1].zero_()

    def predict(self, observations, actions):
        out = self.network(observations, actions)
        if self.scaled:
            return out[..., 0], self.sigma_scale * F.softplus(out[..., 1]) / math.log(2.0) + self.config.min_std
        return out[..., 0], F.softplus(out[..., 1]) + self.config.min_std
