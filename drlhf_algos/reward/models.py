"""Reward models: per-step mean, std and samples, with one interface for every learner.

A model maps a batch of segments ``(B, T, ·)`` to per-step ``mean`` and ``std`` ``(B, T)``. Its per-step reward
distribution is ``Normal(mean, std)``, independent across steps (``std = 0`` for point models, whose samples are the
mean). ``context_length`` is None for Markovian models and the training segment length for transformers: the
relabeller uses it to cut episodes into windows.
"""

from __future__ import annotations

import torch
from torch import nn
from torch.nn import functional as F

from drlhf_algos.reward.networks import MLPConfig, build_network

__all__ = ["GaussianRewardModel", "PointRewardModel", "RewardModel", "segment_returns"]


def segment_returns(values: torch.Tensor, mask: torch.Tensor, discount: float = 1.0) -> torch.Tensor:
    """``sum_t discount^t values[..., t]`` over real steps: (..., T) -> (...,)."""
    weights = discount ** torch.arange(values.shape[-1], dtype=values.dtype, device=values.device)
    return (values * weights * mask).sum(-1)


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
        eps = torch.randn((num_samples, *mean.shape), generator=generator, dtype=mean.dtype)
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
    """Per-step ``(mu_t, sigma_t)`` (Eq. 10); ``sigma_t = softplus(raw) + config.min_std``."""

    def __init__(self, config, obs_dim: int, act_dim: int, context_length: int | None):
        super().__init__(config, obs_dim, act_dim, context_length)
        self.network = build_network(config.network, obs_dim, act_dim, 2)

    def predict(self, observations, actions):
        out = self.network(observations, actions)
        return out[..., 0], F.softplus(out[..., 1]) + self.config.min_std
