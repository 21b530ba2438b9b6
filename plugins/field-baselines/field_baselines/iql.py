"""IQL-MR and IQL-PT: Implicit Q-Learning on the per-step rewards of a Bradley-Terry reward model.

IQL (Kostrikov, Nair & Levine, 2022; reference ``ikostrikov/implicit_q_learning``) never queries actions outside
the data. Per update, in the reference's order:

- value: ``V(s)`` fits the ``expectile`` of ``min(Q1, Q2)(s, a)`` of the *target* critic,
  ``mean(|tau - 1[q - v < 0]| (q - v)^2)``;
- actor: advantage-weighted regression, ``-mean(w log pi(a | s))`` with ``w = min(exp(beta (q - V(s))), 100)``
  from the target critic and the new value, no gradient through ``w``;
- critics: ``mean((Q1 - y)^2 + (Q2 - y)^2)`` with ``y = r + gamma (1 - terminated) V(s')`` (the new value);
- target critic: Polyak average with rate ``target_tau``.

The reward model is the library's Bradley-Terry model, trained as the paper's RLHF method trains its reward model at
that preset, and normalised as the paper's methods normalise (``"cost"``): with an MLP network for IQL-MR
(Uni-RLHF's "MR"), and with RLHF's own causal transformer for IQL-PT (Preference Transformer's reward network,
without its preference-attention weighting: the library sums per-step rewards, see
:mod:`drlhf_algos.reward.networks`), so IQL-PT and RLHF differ in the offline learner only.
"""

from __future__ import annotations

import copy
import dataclasses
from dataclasses import dataclass

import numpy as np
import torch
from torch import nn

from drlhf_algos import fit_reward_model, from_minari, relabel
from drlhf_algos.benchmark import RunExtras, RunOutcome
from drlhf_algos.methods import method_config
from drlhf_algos.offline import MeanRewards, normalise_rewards
from drlhf_algos.reward import BradleyTerryConfig, MLPConfig
from field_baselines.policy import Policy, action_space_of, mlp

MAX_WEIGHT = 100.0
"""Clip of the exponentiated advantages (the reference's ``jnp.minimum(exp_a, 100.0)``)."""


@dataclass(frozen=True)
class IQLConfig:
    """IQL's hyperparameters (the reference's MuJoCo values)."""

    expectile: float = 0.7
    """tau of the value's expectile regression (0.5: the mean, SARSA)."""
    temperature: float = 3.0
    """beta, the inverse temperature of the advantage weights."""
    discount: float = 0.99
    target_tau: float = 0.005
    """Polyak rate of the target critic."""
    lr: float = 3e-4
    """Adam learning rate of the value, the critics and the actor."""
    hidden: tuple[int, ...] = (256, 256)
    n_updates: int = 2_000
    batch_size: int = 256


@dataclass(frozen=True)
class IQLMRConfig:
    """IQL-MR's and IQL-PT's whole config: the reward model, how its rewards are normalised, and IQL."""

    reward: BradleyTerryConfig
    reward_normalisation: str = "cost"
    """``drlhf_algos.offline.normalise_rewards`` mode (the paper's methods use ``cost``)."""
    iql: IQLConfig = IQLConfig()


_PRESET_IQL = {
    "paper": IQLConfig(n_updates=1_000_000),
    "quick": IQLConfig(),
    "micro": IQLConfig(hidden=(32, 32), n_updates=40, batch_size=32),
}


def expectile_loss(diff: torch.Tensor, expectile: float) -> torch.Tensor:
    """``mean(|tau - 1[diff < 0]| diff^2)``: the weight is ``tau`` where ``q > v``."""
    weight = torch.where(diff > 0, expectile, 1.0 - expectile)
    return (weight * diff.pow(2)).mean()


def critic_loss(q1: torch.Tensor, q2: torch.Tensor, target: torch.Tensor) -> torch.Tensor:
    """``mean((q1 - y)^2 + (q2 - y)^2)``: the two critics' squared errors summed, averaged over the batch."""
    return ((q1 - target).pow(2) + (q2 - target).pow(2)).mean()


def advantage_weights(q: torch.Tensor, v: torch.Tensor, temperature: float) -> torch.Tensor:
    """``min(exp(beta (q - v)), 100)``, detached: the actor's regression weights."""
    return torch.exp((q - v).detach() * temperature).clamp(max=MAX_WEIGHT)


def actor_loss(log_probs: torch.Tensor, weights: torch.Tensor) -> torch.Tensor:
    """``-mean(w log pi(a | s))``."""
    return -(weights * log_probs).mean()


class Critic(nn.Module):
    """Q(s, a): one head per discrete action, or the action as an input."""

    def __init__(self, obs_dim: int, act_dim: int, hidden, discrete: bool):
        super().__init__()
        self.discrete = discrete
        self.net = mlp(obs_dim if discrete else obs_dim + act_dim, act_dim if discrete else 1, hidden)

    def forward(self, obs, actions):
        if self.discrete:
            return self.net(obs).gather(1, actions.long()[:, None])[:, 0]
        return self.net(torch.cat([obs, actions], dim=1))[:, 0]


class IQL:
    """Networks and optimisers in, ``update(batch) -> dict`` out."""

    def __init__(self, obs_dim: int, config: IQLConfig, num_actions=None, action_low=None, action_high=None):
        self.config = config
        discrete = num_actions is not None
        act_dim = num_actions if discrete else int(np.asarray(action_low).size)
        self.critics = nn.ModuleList([Critic(obs_dim, act_dim, config.hidden, discrete) for _ in range(2)])
        self.target = copy.deepcopy(self.critics).requires_grad_(False)
        self.value = mlp(obs_dim, 1, config.hidden)
        self.policy = Policy(obs_dim, config.hidden, num_actions, action_low, action_high)
        self.optims = {
            name: torch.optim.Adam(module.parameters(), lr=config.lr)
            for name, module in (("value", self.value), ("critic", self.critics), ("actor", self.policy))
        }

    def optimise(self, name: str, loss: torch.Tensor) -> float:
        """One step of optimiser ``name`` (value, critic or actor) on ``loss``; its value."""
        self.optims[name].zero_grad()
        loss.backward()
        self.optims[name].step()
        return float(loss.detach())

    def update(self, obs, actions, rewards, next_obs, terminated) -> dict[str, float]:
        c = self.config
        with torch.no_grad():
            q = torch.minimum(*(t(obs, actions) for t in self.target))
        v = self.value(obs)[:, 0]
        value_loss = self.optimise("value", expectile_loss(q - v, c.expectile))
        with torch.no_grad():
            weights = advantage_weights(q, self.value(obs)[:, 0], c.temperature)
            target = rewards + c.discount * (1.0 - terminated) * self.value(next_obs)[:, 0]
        act_loss = self.optimise("actor", actor_loss(self.policy.log_prob(obs, actions), weights))
        q1, q2 = (critic(obs, actions) for critic in self.critics)
        crit_loss = self.optimise("critic", critic_loss(q1, q2, target))
        with torch.no_grad():
            for p, tp in zip(self.critics.parameters(), self.target.parameters(), strict=True):
                tp.mul_(1.0 - c.target_tau).add_(c.target_tau * p)
        return {"value_loss": value_loss, "actor_loss": act_loss, "critic_loss": crit_loss}


def train_iql(transitions: dict, config: IQLConfig, seed: int, num_actions=None, action_space=None) -> IQL:
    """IQL trained on ``transitions`` (numpy arrays ``obs``, ``actions``, ``rewards``, ``next_obs``,
    ``terminated``, flat order) for ``config.n_updates`` uniformly sampled batches."""
    torch.manual_seed(seed)
    rng = np.random.default_rng(seed)
    tensors = {k: torch.as_tensor(np.asarray(v, np.float32)) for k, v in transitions.items()}
    if num_actions is not None:
        tensors["actions"] = tensors["actions"].long()
    low, high = (None, None) if action_space is None else (action_space.low, action_space.high)
    learner = IQL(tensors["obs"].shape[1], config, num_actions, low, high)
    n = len(tensors["obs"])
    for _ in range(config.n_updates):
        idx = torch.as_tensor(rng.integers(0, n, size=min(config.batch_size, n)))
        losses = learner.update(*(tensors[k][idx] for k in ("obs", "actions", "rewards", "next_obs", "terminated")))
    learner.last_losses = losses if config.n_updates else {}
    return learner


def transitions_of(data, rewards: np.ndarray) -> dict:
    """The flat transitions of ``PreferenceData`` with per-step ``rewards``."""
    return {
        "obs": data.observations,
        "actions": data.actions,
        "rewards": rewards,
        "next_obs": data.next_observations(),
        "terminated": data.terminations.astype(np.float32),
    }


class IQLMR:
    """The ``IQL-MR`` method (``transformer``: ``IQL-PT``): fit the reward model, relabel, normalise, train IQL,
    evaluate."""

    def __init__(self, transformer: bool = False):
        self.transformer = transformer

    def config(self, preset: str) -> IQLMRConfig:
        reward = method_config("RLHF", preset).reward
        if not self.transformer:
            reward = dataclasses.replace(reward, network=MLPConfig())
        return IQLMRConfig(reward=reward, iql=_PRESET_IQL[preset])

    def run(self, spec, context) -> RunOutcome:
        config = context.config or self.config(spec.preset)
        data = from_minari(spec.dataset_id)
        model = fit_reward_model(data, config.reward, seed=spec.seed, progress=context.progress)
        labels = relabel(model, data)
        source, normaliser = normalise_rewards(MeanRewards(labels.mean), config.reward_normalisation)
        space = action_space_of(context, data)
        learner = train_iql(transitions_of(data, source.expected), config.iql, spec.seed, data.num_actions, space)
        result = context.evaluate(learner.policy)
        other = {"reward_normalisation": normaliser.record(), "final_losses": learner.last_losses}
        return RunOutcome.from_evaluation(result, RunExtras(other=other))


__all__ = ["IQL", "IQLConfig", "IQLMR", "IQLMRConfig", "train_iql"]
