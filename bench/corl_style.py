"""The benchmark's peer: straightforward PyTorch updates in the layout of CORL's ``cql.py`` and CODAC's code.

Written here for ``offline_update_rate.py``, clearly not ours: one ``nn.Module`` per critic, called once per critic
and per action source, one Adam per critic, a Python loop over parameters for the target update. The same losses
as the project's learners (CQL(H) with importance-sampled logsumexp; CODAC's quantile-Huber TD loss and the
penalty at one fraction per state), at the same shapes, so that only the layout of the computation differs.
"""

from __future__ import annotations

import copy
import math
from dataclasses import dataclass

import torch
import torch.nn.functional as F
from torch import nn


@dataclass(frozen=True)
class Shapes:
    obs: int
    act: int  # continuous action dims
    n_actions: int  # discrete actions
    batch: int
    hidden: tuple[int, ...]
    k: int  # sampled actions per state and source
    n_tau: int  # quantile fractions (and target fractions)
    layer_norm: bool = True  # LayerNorm in the quantile critics (CODAC's; the quick preset has none)


def _mlp(in_dim, out_dim, hidden, layer_norm=False):
    layers, sizes = [], [in_dim, *hidden]
    for a, b in zip(sizes[:-1], sizes[1:], strict=True):
        layers += [nn.Linear(a, b)] + ([nn.LayerNorm(b)] if layer_norm else []) + [nn.ReLU()]
    return nn.Sequential(*layers, nn.Linear(hidden[-1], out_dim))


class _Actor(nn.Module):
    def __init__(self, s: Shapes):
        super().__init__()
        self.s, self.net = s, _mlp(s.obs, 2 * s.act, s.hidden)

    def forward(self, obs, repeat=None):
        if repeat is not None:
            obs = obs.unsqueeze(1).repeat(1, repeat, 1).view(-1, self.s.obs)
        mean, log_std = self.net(obs).chunk(2, -1)
        normal = torch.distributions.Normal(mean, log_std.clamp(-5, 2).exp())
        raw = normal.rsample()
        action = torch.tanh(raw)
        log_prob = (normal.log_prob(raw) - torch.log(1 - action.pow(2) + 1e-6)).sum(-1)
        if repeat is None:
            return action, log_prob
        return action.view(-1, repeat, self.s.act), log_prob.view(-1, repeat)


class _Q(nn.Module):
    def __init__(self, s: Shapes):
        super().__init__()
        self.s, self.net = s, _mlp(s.obs + s.act, 1, s.hidden)

    def forward(self, obs, actions):
        if actions.dim() == 3:  # (B, K, act): repeat the observations
            k = actions.shape[1]
            obs = obs.unsqueeze(1).repeat(1, k, 1).view(-1, self.s.obs)
            return self.net(torch.cat([obs, actions.reshape(-1, self.s.act)], -1)).view(-1, k)
        return self.net(torch.cat([obs, actions], -1)).squeeze(-1)


class _Quantile(nn.Module):
    """CODAC's QuantileMlp shape: base layer, cosine tau embedding, product, remaining layers to ``out`` values."""

    def __init__(self, in_dim: int, out: int, hidden: tuple[int, ...], layer_norm: bool = True):
        super().__init__()
        h = hidden[0]

        def norm(width):
            return [nn.LayerNorm(width)] if layer_norm else []

        self.base = nn.Sequential(nn.Linear(in_dim, h), *norm(h), nn.ReLU())
        self.tau = nn.Sequential(nn.Linear(64, h), *norm(h), nn.ReLU())
        layers = []
        for a, b in zip(hidden[:-1], hidden[1:], strict=True):
            layers += [nn.Linear(a, b), *norm(b), nn.ReLU()]
        self.head = nn.Sequential(*layers, nn.Linear(hidden[-1], out))
        self.register_buffer("freqs", math.pi * torch.arange(64.0))

    def forward(self, x, taus):  # (B, d), (B, N) -> (B, N, out)
        e = self.tau(torch.cos(taus.unsqueeze(-1) * self.freqs))
        return self.head(self.base(x).unsqueeze(1) * e)


def _quantile_huber(z, target, taus):  # (B, N), (B, M), (B, N)
    u = target.unsqueeze(1) - z.unsqueeze(-1)
    huber = F.huber_loss(u, torch.zeros_like(u), reduction="none")
    return (torch.abs(taus.unsqueeze(-1) - (u < 0).float()) * huber).mean()


class _Base:
    def __init__(self, critics: list[nn.Module], actor: nn.Module | None = None):
        self.critics, self.actor = critics, actor
        self.targets = [copy.deepcopy(c) for c in critics]
        self.critic_opts = [torch.optim.Adam(c.parameters(), 3e-4) for c in critics]
        if actor is not None:
            self.log_alpha = torch.zeros((), requires_grad=True)
            self.actor_opt = torch.optim.Adam(actor.parameters(), 3e-5)
            self.alpha_opt = torch.optim.Adam([self.log_alpha], 3e-4)

    def _finish(self, critic_loss, alpha_loss=None, policy_loss=None):
        if alpha_loss is not None:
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

    def _sampled(self, obs, nobs):
        s = self.s
        random = torch.empty(s.batch, s.k, s.act).uniform_(-1, 1)
        cur, cur_lp = (t.detach() for t in self.actor(obs, repeat=s.k))
        nxt, nxt_lp = (t.detach() for t in self.actor(nobs, repeat=s.k))
        return random, cur, cur_lp, nxt, nxt_lp


class CorlStyleCQL(_Base):
    def __init__(self, s: Shapes):
        self.s = s
        super().__init__([_Q(s), _Q(s)], _Actor(s))

    def update(self, b):
        obs, act, rew, nobs, done = b.observations, b.actions, b.rewards, b.next_observations, b.terminals
        new_actions, log_pi = self.actor(obs)
        alpha_loss = -(self.log_alpha * (log_pi - self.s.act).detach()).mean()
        alpha = self.log_alpha.exp().detach()
        q_new = torch.min(self.critics[0](obs, new_actions), self.critics[1](obs, new_actions))
        policy_loss = (alpha * log_pi - q_new).mean()
        q_pred = [c(obs, act) for c in self.critics]
        next_actions, _ = self.actor(nobs)
        target_q = torch.min(self.targets[0](nobs, next_actions), self.targets[1](nobs, next_actions))
        td_target = (rew + 0.99 * (1 - done) * target_q).detach()
        random, cur, cur_lp, nxt, nxt_lp = self._sampled(obs, nobs)
        density = math.log(0.5**self.s.act)
        loss = 0.0
        for c, q in zip(self.critics, q_pred, strict=True):
            cat = torch.cat([c(obs, random) - density, c(obs, nxt) - nxt_lp, c(obs, cur) - cur_lp], 1)
            loss = loss + F.mse_loss(q, td_target) + 10.0 * (torch.logsumexp(cat, 1) - q).mean()
        self._finish(loss, alpha_loss, policy_loss)


class CorlStyleCODAC(_Base):
    def __init__(self, s: Shapes):
        self.s = s
        super().__init__([_Quantile(s.obs + s.act, 1, s.hidden, s.layer_norm) for _ in range(2)], _Actor(s))

    def _z(self, critic, obs, actions, taus):
        return critic(torch.cat([obs, actions], -1), taus).squeeze(-1)

    def update(self, b):
        s = self.s
        obs, act, rew, nobs, done = b.observations, b.actions, b.rewards, b.next_observations, b.terminals
        new_actions, log_pi = self.actor(obs)
        alpha_loss = -(self.log_alpha * (log_pi - s.act).detach()).mean()
        alpha = self.log_alpha.exp().detach()
        policy_taus = torch.rand(s.batch, s.n_tau)
        z_new = torch.min(*(self._z(c, obs, new_actions, policy_taus) for c in self.critics))
        policy_loss = (alpha * log_pi - z_new.mean(-1)).mean()
        with torch.no_grad():
            next_actions, next_lp = self.actor(nobs)
            target_taus = torch.rand(s.batch, s.n_tau)
            target_z = torch.min(*(self._z(t, nobs, next_actions, target_taus) for t in self.targets))
            target = rew[:, None] + 0.99 * (1 - done[:, None]) * (target_z - alpha * next_lp[:, None])
        taus, xi = torch.rand(s.batch, s.n_tau), torch.rand(s.batch, 1)
        random, cur, cur_lp, nxt, nxt_lp = self._sampled(obs, nobs)
        obs_rep, xi_rep = obs.repeat_interleave(s.k, 0), xi.repeat_interleave(s.k, 0)
        density = math.log(0.5**s.act)
        loss = 0.0
        for c in self.critics:
            loss = loss + _quantile_huber(self._z(c, obs, act, taus), target, taus)
            values = [self._z(c, obs_rep, a.reshape(-1, s.act), xi_rep).view(s.batch, s.k) for a in (random, nxt, cur)]
            cat = torch.cat([values[0] - density, values[1] - nxt_lp, values[2] - cur_lp], 1)
            loss = loss + 10.0 * (torch.logsumexp(cat, 1) - self._z(c, obs, act, xi).squeeze(-1)).mean()
        self._finish(loss, alpha_loss, policy_loss)


class CorlStyleDiscreteCQL(_Base):
    def __init__(self, s: Shapes):
        self.s = s
        super().__init__([_mlp(s.obs, s.n_actions, s.hidden) for _ in range(2)])

    def update(self, b):
        obs, act, rew, nobs, done = b.observations, b.actions, b.rewards, b.next_observations, b.terminals
        with torch.no_grad():
            next_q = torch.min(*(t(nobs) for t in self.targets)).amax(-1)
            target = rew + 0.99 * (1 - done) * next_q
        loss = 0.0
        for c in self.critics:
            q = c(obs)
            q_data = q.gather(1, act.view(-1, 1)).squeeze(1)
            loss = loss + F.mse_loss(q_data, target) + 10.0 * (torch.logsumexp(q, 1) - q_data).mean()
        self._finish(loss)


class CorlStyleDiscreteCODAC(_Base):
    def __init__(self, s: Shapes):
        self.s = s
        super().__init__([_Quantile(s.obs, s.n_actions, s.hidden, s.layer_norm) for _ in range(2)])

    def update(self, b):
        s = self.s
        obs, act, rew, nobs, done = b.observations, b.actions, b.rewards, b.next_observations, b.terminals
        with torch.no_grad():
            select = torch.min(*(t(nobs, torch.rand(s.batch, s.n_tau)) for t in self.targets))
            best = select.mean(1).argmax(-1)  # (B,)
            z_next = torch.min(*(t(nobs, torch.rand(s.batch, s.n_tau)) for t in self.targets))
            z_next = z_next.gather(2, best.view(-1, 1, 1).expand(-1, s.n_tau, 1)).squeeze(-1)
            target = rew[:, None] + 0.99 * (1 - done[:, None]) * z_next
        taus, xi = torch.rand(s.batch, s.n_tau), torch.rand(s.batch, 1)
        index = act.view(-1, 1, 1)
        loss = 0.0
        for c in self.critics:
            z = c(obs, taus).gather(2, index.expand(-1, s.n_tau, 1)).squeeze(-1)
            z_xi = c(obs, xi)[:, 0]  # (B, A)
            penalty = (torch.logsumexp(z_xi, 1) - z_xi.gather(1, act.view(-1, 1)).squeeze(1)).mean()
            loss = loss + _quantile_huber(z, target, taus) + 10.0 * penalty
        self._finish(loss)
