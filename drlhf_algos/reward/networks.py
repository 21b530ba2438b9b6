"""Per-step reward networks: a Markovian MLP and a causal transformer in the manner of Preference Transformer.

Both map ``(observations (B, T, obs_dim), actions (B, T, act_dim))`` to per-step outputs ``(B, T, out_dim)``.
The transformer embeds each step's ``[s_t, a_t]`` as one token plus a learned position embedding (position within
the segment) and runs ``torch.nn.TransformerEncoder`` under a causal mask, so the output at step t depends on steps
``0..t`` only; padding therefore only ever sits after real steps and never reaches them. Preference Transformer's
preference-attention weighting of the per-step outputs is left out: every method here sums per-step rewards
(Eq. 1), as the paper's shared reward model does.
"""

from __future__ import annotations

import dataclasses

import torch
from torch import nn

__all__ = ["CausalTransformerNetwork", "MLPConfig", "MLPNetwork", "TransformerConfig", "build_network"]


@dataclasses.dataclass(frozen=True)
class MLPConfig:
    """A Markovian MLP on ``[s_t, a_t]``."""

    hidden_dim: int = 256
    """Width of every hidden layer."""
    num_layers: int = 3
    """Number of hidden layers."""


@dataclasses.dataclass(frozen=True)
class TransformerConfig:
    """A causal transformer over the steps of a segment (Preference Transformer's reward model)."""

    d_model: int = 256
    """Token width."""
    num_heads: int = 4
    """Attention heads per layer."""
    num_layers: int = 1
    """Encoder layers."""
    feedforward_dim: int = 1024
    """Width of each layer's feed-forward block."""
    dropout: float = 0.1
    """Dropout inside the encoder (training only)."""
    max_length: int = 1024
    """Longest segment (context) the position embedding supports."""


class MLPNetwork(nn.Module):
    """Markovian MLP: ``out_t = f([s_t, a_t])``."""

    def __init__(self, obs_dim: int, act_dim: int, out_dim: int, config: MLPConfig):
        super().__init__()
        layers, width = [], obs_dim + act_dim
        for _ in range(config.num_layers):
            layers += [nn.Linear(width, config.hidden_dim), nn.ReLU()]
            width = config.hidden_dim
        layers.append(nn.Linear(width, out_dim))
        self.net = nn.Sequential(*layers)

    def forward(self, observations: torch.Tensor, actions: torch.Tensor) -> torch.Tensor:
        return self.net(torch.cat([observations, actions], dim=-1))


class CausalTransformerNetwork(nn.Module):
    """Causal transformer: ``out_t = f(s_0, a_0, ..., s_t, a_t)``."""

    def __init__(self, obs_dim: int, act_dim: int, out_dim: int, config: TransformerConfig):
        super().__init__()
        self.max_length = config.max_length
        self.embed = nn.Linear(obs_dim + act_dim, config.d_model)
        self.position = nn.Embedding(config.max_length, config.d_model)
        layer = nn.TransformerEncoderLayer(
            config.d_model,
            config.num_heads,
            config.feedforward_dim,
            config.dropout,
            batch_first=True,
            norm_first=True,
        )
        self.encoder = nn.TransformerEncoder(layer, config.num_layers, enable_nested_tensor=False)
        self.norm = nn.LayerNorm(config.d_model)
        self.head = nn.Linear(config.d_model, out_dim)

    def forward(self, observations: torch.Tensor, actions: torch.Tensor) -> torch.Tensor:
        length = observations.shape[-2]
        if length > self.max_length:
            raise ValueError(f"segment length {length} exceeds the transformer's max_length {self.max_length}")
        tokens = self.embed(torch.cat([observations, actions], dim=-1)) + self.position.weight[:length]
        causal = nn.Transformer.generate_square_subsequent_mask(length, device=tokens.device, dtype=tokens.dtype)
        return self.head(self.norm(self.encoder(tokens, mask=causal, is_causal=True)))


def build_network(config: MLPConfig | TransformerConfig, obs_dim: int, act_dim: int, out_dim: int) -> nn.Module:
    """The network named by ``config``."""
    if isinstance(config, MLPConfig):
        return MLPNetwork(obs_dim, act_dim, out_dim, config)
    if isinstance(config, TransformerConfig):
        return CausalTransformerNetwork(obs_dim, act_dim, out_dim, config)
    raise TypeError(f"network: expected MLPConfig or TransformerConfig, got {type(config).__name__}")
