"""IPL: Inverse Preference Learning (Hejna & Sadigh, 2023; reference ``jhejna/inverse-preference-learning``,
``research/algs/ipl_iql.py``), the IQL variant, offline on the labelled segments.

No reward model: the critic's *implicit* reward ``r(s, a) = Q(s, a) - gamma (1 - terminated) V(s')`` is fitted to the
preferences. Per update, in the reference's order:

- value: ``V(s)`` fits the ``expectile`` of ``min(Q1, Q2)(s, a)`` of the target critic (as IQL);
- critics: for each critic, Bradley-Terry cross-entropy of ``sum_t r_1 - sum_t r_2`` (sums over each segment's
  steps) against the label, averaged over critics and pairs, plus ``chi2_coeff * mean(r^2)`` over every step, with
  ``V(s')`` from the new value (no gradient) clamped to ``+-1 / (chi2_coeff (1 - gamma))``;
- actor: ``mean(min(exp((q - V(s)) / beta), 100) * -log pi(a | s))``, ``q`` from the target critic, ``V`` the new
  value; then the Polyak update of the target critic.

The reference can also mix unlabelled transitions into each term (``*_replay_weight``); here every term uses the
labelled segments only.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np
import torch
import torch.nn.functional as F

from drlhf_algos import from_minari
from drlhf_algos.benchmark import RunExtras, RunOutcome
from field_baselines.cpl import pair_segments
from field_baselines.iql import IQL, MAX_WEIGHT, IQLConfig, expectile_loss
from field_baselines.policy import action_space_of


@dataclass(frozen=True)
class IPLConfig:
    """IPL's hyperparameters (the reference's defaults)."""

    expectile: float = 0.7
    beta: float = 0.33
    """Temperature of the advantage weights ``exp(adv / beta)``."""
    chi2_coeff: float = 0.5
    """Weight of the chi^2 regulariser ``mean(r^2)`` on the implicit rewards; also sets the value clamp."""
    discount: float = 0.99
    target_tau: float = 0.005
    lr: float = 3e-4
    hidden: tuple[int, ...] = (256, 256)
    n_updates: int = 2_000
    batch_size: int = 16
    """Segment pairs per update."""


_PRESETS = {
    "paper": IPLConfig(n_updates=500_000),
    "quick": IPLConfig(),
    "micro": IPLConfig(hidden=(32, 32), n_updates=40, batch_size=8),
}


def implicit_rewards(q, next_v, terminated, config: IPLConfig) -> torch.Tensor:
    """``Q(s, a) - gamma (1 - terminated) clamp(V(s'), +-1 / (chi2_coeff (1 - gamma)))``, ``V(s')`` detached."""
    limit = 1.0 / (config.chi2_coeff * (1.0 - config.discount))
    return q - config.discount * (1.0 - terminated) * next_v.detach().clamp(-limit, limit)


def ipl_critic_loss(rewards, mask, label, chi2_coeff: float) -> dict:
    """``rewards`` (E, B, 2, T) of E critics, ``mask`` (B, 2, T), ``label`` (B,): segment 1 preferred."""
    sums = (rewards * mask).sum(dim=-1)  # (E, B, 2)
    logits = sums[..., 0] - sums[..., 1]
    preference = F.binary_cross_entropy_with_logits(logits, label.expand_as(logits))
    chi2 = chi2_coeff * (rewards.pow(2) * mask).sum() / (mask.sum() * rewards.shape[0])
    return {"loss": preference + chi2, "preference_loss": preference, "chi2_loss": chi2}


def ipl_update(learner: IQL, batch: dict, config: IPLConfig) -> dict[str, float]:
    """One IPL update of ``learner``'s value, critics, actor and target on a batch of :func:`pair_segments`."""
    mask = batch["mask"]
    valid = mask.bool()
    obs, actions = batch["obs"][valid], batch["actions"][valid]
    with torch.no_grad():
        q_target = torch.minimum(*(t(obs, actions) for t in learner.target))
    value_loss = learner.optimise("value", expectile_loss(q_target - learner.value(obs)[:, 0], config.expectile))
    with torch.no_grad():
        next_v = learner.value(batch["next_obs"])[..., 0]
        weights = torch.exp((q_target - learner.value(obs)[:, 0]) / config.beta).clamp(max=MAX_WEIGHT)
    flat_obs, flat_actions = batch["obs"].flatten(0, 2), batch["actions"].flatten(0, 2)
    rewards = torch.stack(
        [
            implicit_rewards(critic(flat_obs, flat_actions).view(mask.shape), next_v, batch["terminated"], config)
            for critic in learner.critics
        ]
    )
    critic = ipl_critic_loss(rewards, mask, batch["label"], config.chi2_coeff)
    learner.optimise("critic", critic["loss"])
    actor_loss = learner.optimise("actor", (weights * -learner.policy.log_prob(obs, actions)).mean())
    with torch.no_grad():
        for p, tp in zip(learner.critics.parameters(), learner.target.parameters(), strict=True):
            tp.mul_(1.0 - config.target_tau).add_(config.target_tau * p)
    return {"value_loss": value_loss, "actor_loss": actor_loss, **{k: float(v.detach()) for k, v in critic.items()}}


def train_ipl(segments: dict, config: IPLConfig, seed: int, num_actions=None, action_space=None) -> IQL:
    """IQL's networks trained by IPL on the pairs of ``segments`` (:func:`pair_segments`)."""
    torch.manual_seed(seed)
    rng = np.random.default_rng(seed)
    iql = IQLConfig(config.expectile, 1.0 / config.beta, config.discount, config.target_tau, config.lr, config.hidden)
    low, high = (None, None) if action_space is None else (action_space.low, action_space.high)
    learner = IQL(segments["obs"].shape[-1], iql, num_actions, low, high)
    n = len(segments["label"])
    learner.last_losses = {}
    for _ in range(config.n_updates):
        idx = torch.as_tensor(rng.integers(0, n, size=min(config.batch_size, n)))
        learner.last_losses = ipl_update(learner, {k: v[idx] for k, v in segments.items()}, config)
    return learner


class IPL:
    """The ``IPL`` method: fit the implicit rewards, value and policy to the preferences, evaluate."""

    def config(self, preset: str) -> IPLConfig:
        return _PRESETS[preset]

    def run(self, spec, context) -> RunOutcome:
        config = context.config or self.config(spec.preset)
        data = from_minari(spec.dataset_id)
        space = action_space_of(context, data)
        learner = train_ipl(pair_segments(data), config, spec.seed, data.num_actions, space)
        result = context.evaluate(learner.policy)
        return RunOutcome.from_evaluation(result, RunExtras(other={"final_losses": learner.last_losses}))


__all__ = ["IPL", "IPLConfig", "implicit_rewards", "ipl_critic_loss", "train_ipl"]
