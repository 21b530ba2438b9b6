"""Grouped (member-batched) forward passes of the reward networks, over parameters stacked along a member axis.

``stack_module_state`` of ``E`` ordinary :mod:`drlhf_algos.reward.networks` modules gives tensors ``(E, ...)`` under
the modules' own parameter names; the functions here compute all ``E`` networks at once with batched matmuls
(``torch.baddbmm``) and one fused ``scaled_dot_product_attention`` call over ``E * B`` sequences. This is the same
computation as :class:`~drlhf_algos.reward.networks.MLPNetwork` and
:class:`~drlhf_algos.reward.networks.CausalTransformerNetwork` (``nn.TransformerEncoderLayer`` with
``norm_first=True``, ReLU, causal mask), written out because ``torch.func.vmap`` over ``nn.TransformerEncoder`` on
CPU either falls back to a per-member loop inside attention or needs the slow unfused attention kernel, both slower
than training the members one after another (``bench/reward_training.py`` measures it).
"""

from __future__ import annotations

import torch
from torch.nn import functional as F

from drlhf_algos.reward.networks import MLPConfig, TransformerConfig

__all__ = ["grouped_forward"]


def _linear(x: torch.Tensor, params: dict, name: str) -> torch.Tensor:
    """x (E, N, in) -> (E, N, out) with weight (E, out, in), bias (E, out)."""
    return torch.baddbmm(params[name + ".bias"].unsqueeze(1), x, params[name + ".weight"].transpose(1, 2))


def _layer_norm(x: torch.Tensor, params: dict, name: str, eps: float = 1e-5) -> torch.Tensor:
    return F.layer_norm(x, x.shape[-1:], eps=eps) * params[name + ".weight"].unsqueeze(1) + params[
        name + ".bias"
    ].unsqueeze(1)


def _mlp(params: dict, x: torch.Tensor, config: MLPConfig) -> torch.Tensor:
    for layer in range(config.num_layers):
        x = torch.relu(_linear(x, params, f"net.{2 * layer}"))
    return _linear(x, params, f"net.{2 * config.num_layers}")


def _attention(params: dict, x: torch.Tensor, prefix: str, config: TransformerConfig, shape, dropout: float):
    e, b, t = shape
    heads, width = config.num_heads, config.d_model // config.num_heads
    qkv = torch.baddbmm(params[prefix + "in_proj_bias"].unsqueeze(1), x, params[prefix + "in_proj_weight"].mT)
    q, k, v = (part.reshape(e * b, t, heads, width).transpose(1, 2) for part in qkv.chunk(3, dim=-1))
    out = F.scaled_dot_product_attention(q, k, v, dropout_p=dropout, is_causal=True)  # (E*B, heads, T, width)
    return _linear(out.transpose(1, 2).reshape(e, b * t, config.d_model), params, prefix + "out_proj")


def _transformer(params: dict, x: torch.Tensor, config: TransformerConfig, shape, training: bool) -> torch.Tensor:
    e, b, t = shape
    p = config.dropout if training else 0.0
    x = _linear(x, params, "embed") + params["position.weight"][:, :t].repeat(1, b, 1)
    for layer in range(config.num_layers):
        name = f"encoder.layers.{layer}."
        x = x + F.dropout(
            _attention(params, _layer_norm(x, params, name + "norm1"), name + "self_attn.", config, shape, p),
            p,
            training,
        )
        hidden = F.dropout(
            torch.relu(_linear(_layer_norm(x, params, name + "norm2"), params, name + "linear1")), p, training
        )
        x = x + F.dropout(_linear(hidden, params, name + "linear2"), p, training)
    return _linear(_layer_norm(x, params, "norm"), params, "head")


def grouped_forward(params: dict, config, observations: torch.Tensor, actions: torch.Tensor, training: bool):
    """All members' per-step outputs (E, B, T, out) for inputs (E, B, T, ·)."""
    e, b, t = observations.shape[:3]
    x = torch.cat([observations, actions], dim=-1).reshape(e, b * t, -1)
    if isinstance(config, MLPConfig):
        out = _mlp(params, x, config)
    else:
        if t > config.max_length:
            raise ValueError(f"segment length {t} exceeds the transformer's max_length {config.max_length}")
        out = _transformer(params, x, config, (e, b, t), training)
    return out.reshape(e, b, t, -1)
