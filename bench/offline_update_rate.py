"""Updates per second of our CQL and CODAC against a CORL-style loop over critics, and against d3rlpy's CQL.

Identical shapes for everyone: batch 256, 3x256 MLPs (critics and actor), twin critics, 10 sampled actions per
state and source (uniform, policy at s, policy at s'), 32 quantile fractions (and 32 target fractions) for CODAC,
obs_dim 17, act_dim 6, one torch thread. The peer (``CorlStyleCQL`` / ``CorlStyleCODAC`` below, written here for
this benchmark, clearly not ours) is the straightforward PyTorch layout of CORL's ``cql.py`` and CODAC's code:
one ``nn.Module`` per critic, called once per critic and per action source. Ours run all members and all action
sources through one batched pass (the CODAC critic in two: data rows and sampled-action rows). FLOPs per update
are counted with ``torch.utils.flop_counter`` and compared with 2048x2048 matmul peaks (float32 sgemm; bfloat16
for the opt-in ``bf16_matmuls``) measured in the same process. Runs alternate (ours, peer, ours, peer, ...) so
load changes on a shared machine hit both; medians are printed. The last line is a ratio (fp32 vs fp32).

Run: ``PYTHONPATH=. python bench/offline_update_rate.py [--seconds 6] [--rounds 3] [--batch 256 --width 256
--quantiles 32]``.
d3rlpy is measured only if importable (``pip install d3rlpy`` pins gymnasium 1.0; install it into a separate
directory on PYTHONPATH if your environment must keep a newer gymnasium).
"""

from __future__ import annotations

import argparse
import copy
import math
import statistics
import time

import numpy as np
import torch
import torch.nn.functional as F
from torch import nn
from torch.utils.flop_counter import FlopCounterMode

from drlhf_algos.offline import CODACConfig, CQLConfig, OfflineDataset, make_learner
from drlhf_algos.offline.data import TransitionBatch
from drlhf_algos.offline.reward_source import FixedRewards

OBS, ACT, BATCH, HIDDEN, K, N_TAU = 17, 6, 256, (256, 256, 256), 10, 32


# ---------------------------------------------------------------------------------------------------------------
# Peer: a straightforward CORL-style implementation (one module per critic, a call per critic and per source).
# ---------------------------------------------------------------------------------------------------------------
def _mlp(in_dim, out_dim, layer_norm=False):
    layers, sizes = [], [in_dim, *HIDDEN]
    for a, b in zip(sizes[:-1], sizes[1:], strict=True):
        layers += [nn.Linear(a, b)] + ([nn.LayerNorm(b)] if layer_norm else []) + [nn.ReLU()]
    return nn.Sequential(*layers, nn.Linear(HIDDEN[-1], out_dim))


class _PeerActor(nn.Module):
    def __init__(self):
        super().__init__()
        self.net = _mlp(OBS, 2 * ACT)

    def forward(self, obs, repeat=None):
        if repeat is not None:
            obs = obs.unsqueeze(1).repeat(1, repeat, 1).view(-1, OBS)
        mean, log_std = self.net(obs).chunk(2, -1)
        normal = torch.distributions.Normal(mean, log_std.clamp(-5, 2).exp())
        raw = normal.rsample()
        action = torch.tanh(raw)
        log_prob = (normal.log_prob(raw) - torch.log(1 - action.pow(2) + 1e-6)).sum(-1)
        return (action, log_prob) if repeat is None else (action.view(-1, repeat, ACT), log_prob.view(-1, repeat))


class _PeerQ(nn.Module):
    def __init__(self):
        super().__init__()
        self.net = _mlp(OBS + ACT, 1)

    def forward(self, obs, actions):
        if actions.dim() == 3:  # (B, K, act): repeat the observations
            k = actions.shape[1]
            obs = obs.unsqueeze(1).repeat(1, k, 1).view(-1, OBS)
            return self.net(torch.cat([obs, actions.reshape(-1, ACT)], -1)).view(-1, k)
        return self.net(torch.cat([obs, actions], -1)).squeeze(-1)


class _PeerQuantile(nn.Module):
    """CODAC's QuantileMlp shape: base layer, cosine tau embedding, product, remaining layers."""

    def __init__(self):
        super().__init__()
        self.base = nn.Sequential(nn.Linear(OBS + ACT, HIDDEN[0]), nn.LayerNorm(HIDDEN[0]), nn.ReLU())
        self.tau = nn.Sequential(nn.Linear(64, HIDDEN[0]), nn.LayerNorm(HIDDEN[0]), nn.ReLU())
        layers = []
        for a, b in zip(HIDDEN[:-1], HIDDEN[1:], strict=True):
            layers += [nn.Linear(a, b), nn.LayerNorm(b), nn.ReLU()]
        self.head = nn.Sequential(*layers, nn.Linear(HIDDEN[-1], 1))
        self.register_buffer("freqs", math.pi * torch.arange(64.0))

    def forward(self, obs, actions, taus):  # (B, d), (B, a), (B, N) -> (B, N)
        h = self.base(torch.cat([obs, actions], -1))
        e = self.tau(torch.cos(taus.unsqueeze(-1) * self.freqs))
        return self.head(h.unsqueeze(1) * e).squeeze(-1)


class _PeerBase:
    def __init__(self, critic_cls):
        self.actor = _PeerActor()
        self.critics = [critic_cls(), critic_cls()]
        self.targets = [copy.deepcopy(c) for c in self.critics]
        self.log_alpha = torch.zeros((), requires_grad=True)
        self.actor_opt = torch.optim.Adam(self.actor.parameters(), 3e-5)
        self.critic_opts = [torch.optim.Adam(c.parameters(), 3e-4) for c in self.critics]
        self.alpha_opt = torch.optim.Adam([self.log_alpha], 3e-4)

    def _finish(self, alpha_loss, policy_loss, critic_loss):
        self.alpha_opt.zero_grad()
        alpha_loss.backward()
        self.alpha_opt.step()
        self.actor_opt.zero_grad()
        policy_loss.backward()
        self.actor_opt.step()
        for opt in self.critic_opts:
            opt.zero_grad()
        critic_loss.backward()
        for opt in self.critic_opts:
            opt.step()
        with torch.no_grad():
            for target, critic in zip(self.targets, self.critics, strict=True):
                for tp, p in zip(target.parameters(), critic.parameters(), strict=True):
                    tp.data.mul_(1 - 5e-3).add_(5e-3 * p.data)


class CorlStyleCQL(_PeerBase):
    def __init__(self):
        super().__init__(_PeerQ)

    def update(self, b: TransitionBatch):
        obs, act, rew, nobs, done = b.observations, b.actions, b.rewards, b.next_observations, b.terminals
        new_actions, log_pi = self.actor(obs)
        alpha_loss = -(self.log_alpha * (log_pi - ACT).detach()).mean()
        alpha = self.log_alpha.exp().detach()
        q_new = torch.min(self.critics[0](obs, new_actions), self.critics[1](obs, new_actions))
        policy_loss = (alpha * log_pi - q_new).mean()
        q_pred = [c(obs, act) for c in self.critics]
        next_actions, _ = self.actor(nobs)
        target_q = torch.min(self.targets[0](nobs, next_actions), self.targets[1](nobs, next_actions))
        td_target = (rew + 0.99 * (1 - done) * target_q).detach()
        random = torch.empty(BATCH, K, ACT).uniform_(-1, 1)
        cur, cur_lp = (t.detach() for t in self.actor(obs, repeat=K))
        nxt, nxt_lp = (t.detach() for t in self.actor(nobs, repeat=K))
        loss = 0.0
        for c, q in zip(self.critics, q_pred, strict=True):
            cat = torch.cat([c(obs, random) - math.log(0.5**ACT), c(obs, nxt) - nxt_lp, c(obs, cur) - cur_lp], 1)
            loss = loss + F.mse_loss(q, td_target) + 10.0 * (torch.logsumexp(cat, 1) - q).mean()
        self._finish(alpha_loss, policy_loss, loss)


class CorlStyleCODAC(_PeerBase):
    def __init__(self):
        super().__init__(_PeerQuantile)

    def update(self, b: TransitionBatch):
        obs, act, rew, nobs, done = b.observations, b.actions, b.rewards, b.next_observations, b.terminals
        new_actions, log_pi = self.actor(obs)
        alpha_loss = -(self.log_alpha * (log_pi - ACT).detach()).mean()
        alpha = self.log_alpha.exp().detach()
        policy_taus = torch.rand(BATCH, N_TAU)
        z_new = torch.min(*(c(obs, new_actions, policy_taus) for c in self.critics))
        policy_loss = (alpha * log_pi - z_new.mean(-1)).mean()
        with torch.no_grad():
            next_actions, next_lp = self.actor(nobs)
            target_taus = torch.rand(BATCH, N_TAU)
            target_z = torch.min(*(t(nobs, next_actions, target_taus) for t in self.targets))
            target = rew[:, None] + 0.99 * (1 - done[:, None]) * (target_z - alpha * next_lp[:, None])
        taus, xi = torch.rand(BATCH, N_TAU), torch.rand(BATCH, 1)
        random = torch.empty(BATCH, K, ACT).uniform_(-1, 1)
        cur, cur_lp = (t.detach() for t in self.actor(obs, repeat=K))
        nxt, nxt_lp = (t.detach() for t in self.actor(nobs, repeat=K))
        obs_rep, xi_rep = obs.repeat_interleave(K, 0), xi.repeat_interleave(K, 0)
        loss = 0.0
        for c in self.critics:
            z = c(obs, act, taus)
            u = target.unsqueeze(1) - z.unsqueeze(-1)
            huber = F.huber_loss(u, torch.zeros_like(u), reduction="none")
            loss = loss + (torch.abs(taus.unsqueeze(-1) - (u < 0).float()) * huber).mean(-1).sum(-1).mean()
            values = [c(obs_rep, a.reshape(-1, ACT), xi_rep).view(BATCH, K) for a in (random, nxt, cur)]
            cat = torch.cat([values[0] - math.log(0.5**ACT), values[1] - nxt_lp, values[2] - cur_lp], 1)
            loss = loss + 10.0 * (torch.logsumexp(cat, 1) - c(obs, act, xi).squeeze(-1)).mean()
        self._finish(alpha_loss, policy_loss, loss)


# ---------------------------------------------------------------------------------------------------------------
def _d3rlpy_cql(rng):
    try:
        import d3rlpy
    except ImportError:
        return None
    encoder = d3rlpy.models.VectorEncoderFactory(hidden_units=list(HIDDEN))
    config = d3rlpy.algos.CQLConfig(
        batch_size=BATCH, n_action_samples=K, n_critics=2, actor_encoder_factory=encoder, critic_encoder_factory=encoder
    )
    algo = config.create(device="cpu:0")
    n = 10_000
    dataset = d3rlpy.dataset.MDPDataset(
        rng.standard_normal((n, OBS)).astype(np.float32),
        rng.uniform(-1, 1, (n, ACT)).astype(np.float32),
        rng.standard_normal(n).astype(np.float32),
        (np.arange(n) % 100 == 99),
    )
    algo.build_with_dataset(dataset)
    batches = [dataset.sample_transition_batch(BATCH) for _ in range(8)]
    state = {"i": 0}

    def step():
        algo.update(batches[state["i"] % len(batches)])
        state["i"] += 1

    return step


def _batches(rng, n=8):
    data = OfflineDataset(
        rng.standard_normal((4096, OBS)),
        rng.uniform(-1, 1, (4096, ACT)),
        rng.standard_normal((4096, OBS)),
        rng.random(4096) < 0.01,
    )
    rewards = FixedRewards(rng.standard_normal(4096))
    return data, rewards, [data.batch(i, rewards(i, rng)) for i in (rng.integers(4096, size=BATCH) for _ in range(n))]


def _stepper(learner, batches):
    state = {"i": 0}

    def step():
        learner.update(batches[state["i"] % len(batches)])
        state["i"] += 1

    return step


def _rate(step, seconds: float) -> float:
    for _ in range(2):
        step()
    count, start = 0, time.perf_counter()
    while time.perf_counter() - start < seconds:
        step()
        count += 1
    return count / (time.perf_counter() - start)


def _flops(step) -> int:
    with FlopCounterMode(display=False) as counter:
        step()
    return counter.get_total_flops()


def matmul_peak(dtype=torch.float32, size: int = 2048, repeats: int = 10) -> float:
    """Best FLOP/s of a size x size matmul (sgemm for float32)."""
    a, b = torch.randn(size, size, dtype=dtype), torch.randn(size, size, dtype=dtype)
    a @ b
    best = math.inf
    for _ in range(repeats):
        start = time.perf_counter()
        a @ b
        best = min(best, time.perf_counter() - start)
    return 2 * size**3 / best


def main():
    global BATCH, HIDDEN, N_TAU  # the peers read the shapes from these module constants
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--seconds", type=float, default=6.0, help="timed seconds per run")
    parser.add_argument("--rounds", type=int, default=3, help="alternating rounds of all contenders")
    parser.add_argument("--batch", type=int, default=BATCH, help="transitions per update")
    parser.add_argument("--width", type=int, default=HIDDEN[0], help="hidden width (3 layers)")
    parser.add_argument("--quantiles", type=int, default=N_TAU, help="CODAC fractions (and target fractions)")
    args = parser.parse_args()
    BATCH, HIDDEN, N_TAU = args.batch, (args.width,) * 3, args.quantiles
    print(f"batch {BATCH}, hidden {HIDDEN}, {K} sampled actions per source, {N_TAU} quantiles, 1 torch thread")
    torch.set_num_threads(1)
    torch.manual_seed(0)
    rng = np.random.default_rng(0)
    data, rewards, batches = _batches(rng)
    shape = dict(hidden=HIDDEN, n_sampled_actions=K)
    codac = dict(n_quantiles=N_TAU, n_target_quantiles=N_TAU, objective="expectation")
    contenders = {
        "ours CQL": make_learner(CQLConfig(**shape), data, rewards),
        "ours CQL bf16": make_learner(CQLConfig(**shape, bf16_matmuls=True), data, rewards),
        "CORL-style CQL": CorlStyleCQL(),
        "ours CODAC": make_learner(CODACConfig(**shape, **codac), data, rewards),
        "ours CODAC bf16": make_learner(CODACConfig(**shape, **codac, bf16_matmuls=True), data, rewards),
        "CORL-style CODAC": CorlStyleCODAC(),
    }
    steps = {name: _stepper(learner, batches) for name, learner in contenders.items()}
    d3 = _d3rlpy_cql(rng)
    if d3 is not None:
        steps["d3rlpy CQL"] = d3
    else:
        print("d3rlpy: not importable, skipped")
    flops = {name: _flops(step) for name, step in steps.items() if not name.startswith("d3rlpy")}
    peaks = {"fp32": matmul_peak(), "bf16": matmul_peak(torch.bfloat16)}
    rates = {name: [] for name in steps}
    for _ in range(args.rounds):
        for name, step in steps.items():
            rates[name].append(_rate(step, args.seconds))
    after = matmul_peak()
    print(
        f"sgemm 2048^2 peak, 1 thread: {peaks['fp32'] / 1e9:.1f} GFLOP/s before the runs, {after / 1e9:.1f} after; "
        f"bf16 matmul peak {peaks['bf16'] / 1e9:.1f} GFLOP/s"
    )
    median = {name: statistics.median(r) for name, r in rates.items()}
    for name, rate in median.items():
        extra = ""
        if name in flops:
            kind = "bf16" if name.endswith("bf16") else "fp32"
            extra = f"  {flops[name] / 1e9:.2f} GFLOP/update  {rate * flops[name] / peaks[kind]:.0%} of {kind} peak"
        print(f"{name:18s} {rate:6.2f} upd/s  (rounds: {', '.join(f'{r:.2f}' for r in rates[name])}){extra}")
    for ours, peer in [
        ("ours CQL", "d3rlpy CQL"),
        ("ours CQL bf16", "d3rlpy CQL"),
        ("ours CODAC bf16", "CORL-style CODAC"),
        ("ours CQL bf16", "CORL-style CQL"),
        ("ours CODAC", "CORL-style CODAC"),
        ("ours CQL", "CORL-style CQL"),
    ]:
        if peer in median:
            print(f"{ours} / {peer}: {median[ours] / median[peer]:.2f}x")


if __name__ == "__main__":
    main()
