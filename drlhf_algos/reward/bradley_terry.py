"""Bradley-Terry maximum likelihood (Eq. 1) with a Markovian MLP or a causal transformer reward model."""

from __future__ import annotations

import dataclasses

import torch
from torch.nn import functional as F

from drlhf_algos._device import check_device, resolve_device
from drlhf_algos.config import added_field
from drlhf_algos.preferences import PairSampler, PreferenceData, SegmentPairBatch
from drlhf_algos.reward._training import run_steps
from drlhf_algos.reward.models import PointRewardModel, RewardModel, model_device, segment_returns
from drlhf_algos.reward.networks import MLPConfig, TransformerConfig

__all__ = ["BradleyTerryConfig", "bradley_terry_loss", "fit_bradley_terry", "pair_returns"]


@dataclasses.dataclass(frozen=True)
class BradleyTerryConfig:
    """Bradley-Terry reward learning (RLHF / MLE baseline)."""

    network: MLPConfig | TransformerConfig = TransformerConfig()
    """Reward network: Markovian MLP or causal transformer."""
    steps: int = 2000
    """Optimiser steps (the budget; not epochs)."""
    batch_size: int = 64
    """Segment pairs per step."""
    learning_rate: float = 1e-4
    """Adam learning rate."""
    weight_decay: float = 1e-4
    """AdamW weight decay."""
    discount: float = 1.0
    """gamma of the segment return r(tau) = sum_t gamma^t r_t (Eq. 1); 1 = plain sum."""
    device: str = added_field("cpu")
    """Where the model is fitted: ``"cpu"``, ``"cuda"`` or ``"auto"`` (CUDA where torch sees a device); the fitted
    model is returned on the CPU. Another device rounds and draws differently, so fits are reproducible per device."""

    def __post_init__(self):
        check_device(self.device, "reward.device")


def bradley_terry_loss(returns_1: torch.Tensor, returns_2: torch.Tensor, labels: torch.Tensor) -> torch.Tensor:
    """Negative Eq. 1 with soft labels: mean of ``-[y log sig(R1 - R2) + (1 - y) log sig(R2 - R1)]``."""
    return F.binary_cross_entropy_with_logits(returns_1 - returns_2, labels)


def pair_returns(model: RewardModel, batch: SegmentPairBatch, discount: float) -> tuple[torch.Tensor, torch.Tensor]:
    """Predicted mean segment returns of both segments of every pair, in one forward pass: ((B,), (B,))."""
    device = model_device(model)
    obs = torch.cat([batch.first.observations, batch.second.observations]).to(device)
    act = torch.cat([batch.first.actions, batch.second.actions]).to(device)
    mask = torch.cat([batch.first.mask, batch.second.mask]).to(device)
    mean, _ = model.predict(obs, act)
    returns = segment_returns(mean, mask, discount)
    return returns[: len(batch.labels)], returns[len(batch.labels) :]


def fit_bradley_terry(data: PreferenceData, config: BradleyTerryConfig = BradleyTerryConfig(), seed: int = 0):
    """Fit a point reward model to the preference labels by maximum likelihood (Eq. 1)."""
    torch.manual_seed(seed)
    device = resolve_device(config.device, "reward.device")
    model = PointRewardModel(config, data.obs_dim, data.act_dim, data.segment_length).to(device)
    sampler = PairSampler(data, config.batch_size, seed)

    def loss_fn(_step):
        batch = sampler.sample()
        return bradley_terry_loss(*pair_returns(model, batch, config.discount), batch.labels.to(device))

    model.train()
    model.losses = run_steps(model.parameters(), loss_fn, config.steps, config.learning_rate, config.weight_decay)
    return model.cpu().eval()
