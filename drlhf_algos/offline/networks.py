"""Networks for the offline learners: ensembles evaluated as one batched matmul, IQN quantile critics, actors.

Every ensemble (twin critics included) stores its members' weights stacked, ``(E, in, out)``, and runs all
members in one ``torch.matmul``/``baddbmm`` per layer instead of a Python loop per member: small RL networks are
bound by per-op overhead, not by FLOPs. Each class records the constructor arguments it was built with in
``spec`` so that policies can be saved as plain tensors and rebuilt (``torch.load(weights_only=True)``).
"""

from __future__ import annotations

import math

import torch
import torch.nn.functional as F
from torch import nn
from torch.distributions import Normal, TanhTransform, TransformedDistribution

N_COSINES = 64  # IQN cosine embedding size (CODAC default)
_LOG_SQRT_2PI = math.log(math.sqrt(2 * math.pi))


class EnsembleLinear(nn.Module):
    """``E`` independent affine maps; input (B, in) is shared by every member, (E, B, in) is per member."""

    def __init__(self, n_members: int, in_features: int, out_features: int):
        super().__init__()
        self.weight = nn.Parameter(torch.empty(n_members, in_features, out_features))
        self.bias = nn.Parameter(torch.empty(n_members, 1, out_features))
        bound = 1.0 / math.sqrt(in_features)  # nn.Linear's default init, per member
        nn.init.uniform_(self.weight, -bound, bound)
        nn.init.uniform_(self.bias, -bound, bound)

    def forward(self, x: torch.Tensor) -> torch.Tensor:
        if x.dim() == 2:  # (B, in), shared: one broadcast matmul gives (E, B, out)
            return torch.matmul(x, self.weight) + self.bias
        return torch.baddbmm(self.bias, x, self.weight)  # (E, B, in) -> (E, B, out)


class EnsembleLayerNorm(nn.Module):
    """LayerNorm over the last dim with a separate gain and bias per ensemble member."""

    def __init__(self, n_members: int, features: int):
        super().__init__()
        self.weight = nn.Parameter(torch.ones(n_members, 1, features))
        self.bias = nn.Parameter(torch.zeros(n_members, 1, features))

    def forward(self, x: torch.Tensor) -> torch.Tensor:  # (E, B, F)
        # One fused layer_norm kernel per member: torch has no LayerNorm with a per-member affine, and the unfused
        # form (normalise, then addcmul) costs more in its backward than these E calls (measured: CODAC update
        # 10-15% faster at E = 2).
        shape = x.shape[-1:]
        members = zip(x.unbind(0), self.weight.unbind(0), self.bias.unbind(0), strict=True)
        return torch.stack([F.layer_norm(xm, shape, w[0], b[0]) for xm, w, b in members])


def _matmul_precision(x: torch.Tensor, bf16: bool):
    """bfloat16 matmuls under autocast (CPU AMX, GPU tensor cores) when asked; callers return float32."""
    return torch.autocast(device_type=x.device.type, dtype=torch.bfloat16, enabled=bf16)


def _ensemble_stack(n_members: int, sizes: list[int], layer_norm: bool, last_activation: bool) -> nn.Sequential:
    layers: list[nn.Module] = []
    for i, (fan_in, fan_out) in enumerate(zip(sizes[:-1], sizes[1:], strict=True)):
        layers.append(EnsembleLinear(n_members, fan_in, fan_out))
        if i < len(sizes) - 2 or last_activation:
            if layer_norm:
                layers.append(EnsembleLayerNorm(n_members, fan_out))
            layers.append(nn.ReLU(inplace=True))  # safe: no backward here needs the pre-ReLU output
    return nn.Sequential(*layers)


class EnsembleMLP(nn.Module):
    """``E`` MLPs ``in_dim -> hidden... -> out_dim`` run together; output (E, B, out_dim)."""

    def __init__(
        self,
        n_members: int,
        in_dim: int,
        out_dim: int,
        hidden: tuple[int, ...],
        layer_norm: bool = False,
        bf16: bool = False,
    ):
        super().__init__()
        self.bf16 = bf16
        self.spec = dict(
            n_members=n_members, in_dim=in_dim, out_dim=out_dim, hidden=list(hidden), layer_norm=layer_norm, bf16=bf16
        )
        self.net = _ensemble_stack(n_members, [in_dim, *hidden, out_dim], layer_norm, last_activation=False)

    def forward(self, x: torch.Tensor) -> torch.Tensor:
        with _matmul_precision(x, self.bf16):
            return self.net(x).float()


class QuantileEnsemble(nn.Module):
    """IQN quantile critics: ``theta_tau(x)`` for sampled fractions ``tau``, for ``E`` members at once.

    ``x`` (B, in_dim) is the critic input (observation, plus action for continuous critics, plus the scaled
    threshold for static CVaR). The first hidden layer embeds ``x``; the fractions get the cosine embedding
    ``cos(pi * i * tau), i = 0..63`` mapped to the same width; their elementwise product goes through the remaining
    layers to ``out_dim`` values (1 for continuous critics, one per action for discrete ones).
    """

    def __init__(
        self,
        n_members: int,
        in_dim: int,
        out_dim: int,
        hidden: tuple[int, ...],
        layer_norm: bool = True,
        bf16: bool = False,
    ):
        super().__init__()
        self.bf16 = bf16
        if len(hidden) < 2:
            raise ValueError(f"hidden must have at least 2 layers for a quantile critic, got {hidden}")
        self.spec = dict(
            n_members=n_members, in_dim=in_dim, out_dim=out_dim, hidden=list(hidden), layer_norm=layer_norm, bf16=bf16
        )
        self.n_members, self.out_dim = n_members, out_dim
        self.base = _ensemble_stack(n_members, [in_dim, hidden[0]], layer_norm, last_activation=True)
        self.tau_embed = _ensemble_stack(n_members, [N_COSINES, hidden[0]], layer_norm, last_activation=True)
        self.head = _ensemble_stack(n_members, [*hidden, out_dim], layer_norm, last_activation=False)
        self.register_buffer("cosine_freqs", math.pi * torch.arange(N_COSINES, dtype=torch.float32))

    def forward(self, x: torch.Tensor, taus: torch.Tensor, repeats: int = 1) -> torch.Tensor:
        """x (B, in_dim) and taus (B, N) shared by every member, or (E, B, in_dim) and (E, B, N) one per member
        -> quantiles (E, B, N, out_dim); out_dim is squeezed when it is 1. Taus (G, B, N) with G dividing E serve
        E/G consecutive members each (a population's seeds), their cosines computed once per group. ``repeats`` r:
        each row of taus serves r consecutive rows of x (B*r of them), its cosine embedding computed once."""
        rows, n_taus = taus.shape[-2:]
        grouped = x.dim() == 3 and taus.dim() == 3 and x.shape[0] % taus.shape[0] == 0
        assert x.shape[-2] == rows * repeats and (x.dim() == taus.dim() == 2 or grouped), (
            f"x has rows {tuple(x.shape[:-1])}, taus {tuple(taus.shape[:-1])} x {repeats}"
        )
        with _matmul_precision(x, self.bf16):
            return self._forward(x, taus, rows, n_taus, repeats).float()

    def _forward(self, x: torch.Tensor, taus: torch.Tensor, rows: int, n_taus: int, repeats: int) -> torch.Tensor:
        state = self.base(x)  # (E, B, H)
        cosines = torch.cos(taus.reshape(*taus.shape[:-2], -1, 1) * self.cosine_freqs)  # ([G,] B*N, 64)
        if taus.dim() == 3 and taus.shape[0] != self.n_members:  # one group of members per row of taus
            cosines = cosines.repeat_interleave(self.n_members // taus.shape[0], dim=0)
        tau = self.tau_embed(cosines).view(self.n_members, rows, n_taus, -1)  # (E, B, N, H)
        if repeats > 1:
            tau = tau.repeat_interleave(repeats, dim=1)
        batch = rows * repeats
        merged = (state.unsqueeze(2) * tau).view(self.n_members, batch * n_taus, -1)  # (E, B*N, H)
        out = self.head(merged).view(self.n_members, batch, n_taus, self.out_dim)
        return out.squeeze(-1) if self.out_dim == 1 else out


class TanhGaussianActor(nn.Module):
    """SAC actor: a tanh-squashed Gaussian, rescaled from (-1, 1) to the action box ``[low, high]``."""

    def __init__(
        self,
        obs_dim: int,
        act_dim: int,
        hidden: tuple[int, ...],
        low: list[float],
        high: list[float],
        bf16: bool = False,
        n_members: int = 1,
    ):
        """``n_members`` > 1: that many independent actors (one per seed of a population), input (S, B, obs_dim);
        such an actor is never saved (its seeds are, as lone actors), so ``spec`` leaves the count out."""
        super().__init__()
        self.bf16, self.n_members = bf16, n_members
        self.spec = dict(
            obs_dim=obs_dim, act_dim=act_dim, hidden=list(hidden), low=list(low), high=list(high), bf16=bf16
        )
        self.trunk = _ensemble_stack(n_members, [obs_dim, *hidden], layer_norm=False, last_activation=True)
        self.mean_and_log_std = EnsembleLinear(n_members, hidden[-1], 2 * act_dim)
        low_t, high_t = torch.tensor(low, dtype=torch.float32), torch.tensor(high, dtype=torch.float32)
        self.register_buffer("scale", (high_t - low_t) / 2)
        self.register_buffer("offset", (high_t + low_t) / 2)

    def _mean_and_log_std(self, obs: torch.Tensor) -> tuple[torch.Tensor, torch.Tensor]:
        with _matmul_precision(obs, self.bf16):
            out = self.mean_and_log_std(self.trunk(obs))  # (S, B, 2 * act_dim); S = 1 for obs (B, obs_dim)
            return (out[0] if obs.dim() == 2 else out).float().chunk(2, dim=-1)  # ([S,] B, act_dim) each

    def distribution(self, obs: torch.Tensor) -> TransformedDistribution:
        mean, log_std = self._mean_and_log_std(obs)
        base = Normal(mean, log_std.clamp(-5.0, 2.0).exp())
        return TransformedDistribution(base, [TanhTransform(cache_size=1)])

    def forward(
        self, obs: torch.Tensor, noise: torch.Tensor | None = None, repeats: int = 1
    ) -> tuple[torch.Tensor, torch.Tensor]:
        """A reparameterised sample and its log-probability: ([S,] B * repeats, act_dim), ([S,] B * repeats).

        ``noise``: the standard-normal draws (default: from torch's global generator, as ``distribution(obs)
        .rsample()`` draws them). ``repeats``: samples per state, in the rows ``obs.repeat_interleave(repeats)``
        would give, with the network run once per state. The sample and log-probability are ``distribution``'s,
        op for op (so the same to the bit), without the distribution objects and their argument checks."""
        mean, log_std = self._mean_and_log_std(obs)
        if repeats > 1:
            mean, log_std = mean.repeat_interleave(repeats, dim=-2), log_std.repeat_interleave(repeats, dim=-2)
        std = log_std.clamp(-5.0, 2.0).exp()
        if noise is None:
            noise = torch.empty_like(mean).normal_()
        x = mean + noise * std
        squashed = torch.tanh(x)  # the ops in distribution's order: autograd sums gradients in creation order
        log_det = 2.0 * (math.log(2.0) - x - F.softplus(-2.0 * x))  # TanhTransform.log_abs_det_jacobian
        base = -((x - mean) ** 2) / (2 * std**2) - std.log() - _LOG_SQRT_2PI  # Normal.log_prob
        log_prob = (-log_det + base).sum(-1) - torch.log(self.scale).sum()
        return squashed * self.scale + self.offset, log_prob

    def deterministic(self, obs: torch.Tensor) -> torch.Tensor:
        mean = self._mean_and_log_std(obs)[0]
        return torch.tanh(mean) * self.scale + self.offset


NETWORKS = {cls.__name__: cls for cls in (EnsembleMLP, QuantileEnsemble, TanhGaussianActor)}


def network_record(net: nn.Module) -> dict:
    """Plain-data record of a network (class name, constructor arguments, weights) for saving."""
    return {"class": type(net).__name__, "spec": dict(net.spec), "state": net.state_dict()}


def network_from_record(record: dict) -> nn.Module:
    spec = dict(record["spec"])
    spec["hidden"] = tuple(spec["hidden"])
    net = NETWORKS[record["class"]](**spec)
    net.load_state_dict(record["state"])
    return net


def adam(params, lr: float) -> torch.optim.Adam:
    """Adam with the fused kernel (one kernel per step instead of ~a dozen foreach ops: 3x faster steps here)."""
    return torch.optim.Adam(params, lr=lr, fused=True)


def compiled(fn, enabled: bool):
    """``fn`` under ``torch.compile`` (whole graph, static shapes: a graph break is an error) when enabled."""
    return torch.compile(fn, fullgraph=True, dynamic=False) if enabled else fn


@torch.no_grad()
def soft_update_(target: nn.Module, source: nn.Module, tau: float) -> None:
    """Polyak averaging ``target <- (1 - tau) target + tau source`` in one fused op over all tensors."""
    torch._foreach_lerp_(list(target.parameters()), list(source.parameters()), tau)
