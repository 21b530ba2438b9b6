"""E-RLHF: an ensemble of Bradley-Terry reward models evaluated as one batched computation.

The members are ordinary networks whose parameters are stacked along a leading member axis
(``torch.func.stack_module_state``); all members then run as one grouped computation (batched matmuls and one fused
attention call, :mod:`drlhf_algos.reward.grouped`), instead of a Python loop per member. Each member
trains on its own mini-batch stream (independent samplers), from its own initialisation. The model's per-step
``mean`` is the E-RLHF reward ``mu + k * sigma`` (``k = std_coefficient``; k < 0 is pessimistic), and ``std`` is
``sigma``, the members' standard deviation (unbiased, over ``num_members``).
"""

from __future__ import annotations

import dataclasses

import numpy as np
import torch
from torch import nn
from torch.func import stack_module_state

from drlhf_algos._device import resolve_device
from drlhf_algos.preferences import PairSampler, PreferenceData, gather_windows
from drlhf_algos.reward._training import child_seeds, run_steps
from drlhf_algos.reward.bradley_terry import BradleyTerryConfig, bradley_terry_loss
from drlhf_algos.reward.grouped import grouped_forward
from drlhf_algos.reward.models import RewardModel, segment_returns
from drlhf_algos.reward.networks import build_network

__all__ = ["EnsembleConfig", "EnsembleRewardModel", "fit_ensemble"]


@dataclasses.dataclass(frozen=True)
class EnsembleConfig:
    """Ensemble of Bradley-Terry reward models (E-RLHF)."""

    member: BradleyTerryConfig = BradleyTerryConfig()
    """Network and optimisation of every member."""
    num_members: int = 5
    """Ensemble size."""
    std_coefficient: float = 0.0
    """k in the reward mean + k * std."""

    @property
    def network(self):
        return self.member.network


class EnsembleRewardModel(RewardModel):
    """``num_members`` point reward networks with stacked parameters."""

    def __init__(self, config: EnsembleConfig, obs_dim: int, act_dim: int, context_length: int | None):
        super().__init__(config, obs_dim, act_dim, context_length)
        members = [build_network(config.member.network, obs_dim, act_dim, 1) for _ in range(config.num_members)]
        params, _ = stack_module_state(members)  # the networks have no buffers
        self.stacked = nn.ParameterDict({k.replace(".", "__"): nn.Parameter(v) for k, v in params.items()})

    def member_rewards(self, observations: torch.Tensor, actions: torch.Tensor) -> torch.Tensor:
        """(E, B, T) per-member rewards; inputs (B, T, ·) shared by all members or (E, B, T, ·) one per member."""
        e = self.config.num_members
        if observations.dim() == 3:
            observations = observations.expand(e, *observations.shape)
            actions = actions.expand(e, *actions.shape)
        params = {k.replace("__", "."): v for k, v in self.stacked.items()}
        return grouped_forward(params, self.config.member.network, observations, actions, self.training).squeeze(-1)

    def predict(self, observations, actions):
        rewards = self.member_rewards(observations, actions)
        std = rewards.std(0) if rewards.shape[0] > 1 else torch.zeros_like(rewards[0])
        return rewards.mean(0) + self.config.std_coefficient * std, std


def fit_ensemble(data: PreferenceData, config: EnsembleConfig = EnsembleConfig(), seed: int = 0):
    """Fit all members at once; member e draws batches from its own seeded sampler."""
    torch.manual_seed(seed)
    member = config.member
    device = resolve_device(member.device, "reward.member.device")
    model = EnsembleRewardModel(config, data.obs_dim, data.act_dim, data.segment_length).to(device)
    samplers = [PairSampler(data, member.batch_size, s) for s in child_seeds(seed, config.num_members)]
    t = data.segment_length

    def loss_fn(_step):
        rows = np.stack([s.sample_rows() for s in samplers])  # (E, B)
        episodes = np.concatenate([data.pair_episodes[rows, 0], data.pair_episodes[rows, 1]], axis=1)  # (E, 2B)
        starts = np.concatenate([data.pair_starts[rows, 0], data.pair_starts[rows, 1]], axis=1)
        seg = gather_windows(data, episodes.reshape(-1), starts.reshape(-1), t)
        shape = (config.num_members, episodes.shape[1], t)
        obs, act = seg.observations.reshape(*shape, -1).to(device), seg.actions.reshape(*shape, -1).to(device)
        rewards = model.member_rewards(obs, act)
        returns = segment_returns(rewards, seg.mask.reshape(shape).to(device), member.discount)  # (E, 2B)
        labels = torch.from_numpy(data.labels[rows].astype(np.float32)).to(device)
        half = rows.shape[1]
        # Sum over members of each member's mean loss: members are independent, so each gets its own gradient.
        return bradley_terry_loss(returns[:, :half], returns[:, half:], labels) * config.num_members

    model.train()
    model.losses = run_steps(model.parameters(), loss_fn, member.steps, member.learning_rate, member.weight_decay)
    return model.cpu().eval()
