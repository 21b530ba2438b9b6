"""The networks both methods share: an MLP, and a policy with ``log_prob(obs, action)`` for training and SB3's
``predict`` for evaluation (categorical over discrete actions, a diagonal Gaussian with tanh-bounded mean and a
state-independent log std over continuous ones, as IQL's ``NormalTanhPolicy`` without squashing)."""

from __future__ import annotations

import numpy as np
import torch
from torch import nn

LOG_STD_RANGE = (-5.0, 2.0)


def action_space_of(context, data):
    """The evaluation env's action space for continuous ``data`` (it bounds the policy), or None for discrete."""
    if data.num_actions is not None:
        return None
    env = context.make_env()
    try:
        return env.action_space
    finally:
        env.close()


def mlp(inputs: int, outputs: int, hidden: tuple[int, ...]) -> nn.Sequential:
    layers, width = [], inputs
    for size in hidden:
        layers += [nn.Linear(width, size), nn.ReLU()]
        width = size
    return nn.Sequential(*layers, nn.Linear(width, outputs))


class Policy(nn.Module):
    """pi(a | s). ``num_actions`` set: discrete; else ``action_low`` / ``action_high`` bound the Gaussian's mean."""

    def __init__(self, obs_dim: int, hidden, num_actions=None, action_low=None, action_high=None):
        super().__init__()
        self.num_actions = num_actions
        if num_actions is not None:
            self.net = mlp(obs_dim, num_actions, hidden)
            return
        low, high = np.asarray(action_low, np.float32), np.asarray(action_high, np.float32)
        self.net = mlp(obs_dim, low.size, hidden)
        self.log_std = nn.Parameter(torch.zeros(low.size))
        self.register_buffer("centre", torch.as_tensor((high + low) / 2))
        self.register_buffer("half_width", torch.as_tensor((high - low) / 2))

    def distribution(self, obs: torch.Tensor) -> torch.distributions.Distribution:
        out = self.net(obs)
        if self.num_actions is not None:
            return torch.distributions.Categorical(logits=out)
        mean = self.centre + self.half_width * torch.tanh(out)
        std = self.log_std.clamp(*LOG_STD_RANGE).exp() * self.half_width
        return torch.distributions.Independent(torch.distributions.Normal(mean, std), 1)

    def log_prob(self, obs: torch.Tensor, actions: torch.Tensor) -> torch.Tensor:
        """log pi(a | s) per row: (...,) for obs (..., obs_dim)."""
        return self.distribution(obs).log_prob(actions)

    @torch.no_grad()
    def predict(self, observation, state=None, episode_start=None, deterministic=True):
        obs = torch.as_tensor(np.asarray(observation, np.float32))
        single = obs.ndim == 1
        dist = self.distribution(obs[None] if single else obs)
        if deterministic:
            action = dist.probs.argmax(-1) if self.num_actions is not None else dist.mean
        else:
            action = dist.sample()
        action = action.numpy()
        return (action[0] if single else action), state
