"""Pick the learner a config and a dataset call for, and turn a trained learner into its policy."""

from __future__ import annotations

import numbers
from collections.abc import Sequence

import numpy as np

from .codac import CODAC
from .config import CODACConfig, CQLConfig
from .cql import CQL
from .data import OfflineDataset
from .discrete import DiscreteCODAC, DiscreteCQL
from .policies import ActorPolicy, DiscreteGreedyPolicy, StaticCVaRPolicy
from .reward_source import RewardSource, per_seed_sources
from .static_cvar import threshold_range_from_data


def make_learner(
    config: CQLConfig,
    dataset: OfflineDataset,
    rewards: RewardSource | Sequence[RewardSource],
    seed: int | Sequence[int] = 0,
    action_low=None,
    action_high=None,
    n_actions: int | None = None,
    device: str = "cpu",
):
    """CQL / CODAC for continuous actions (box ``[action_low, action_high]``, default [-1, 1]) or their discrete
    variants (``n_actions`` defaults to the largest action in the data + 1). For static CVaR without a
    ``threshold_range`` in the config, the range comes from the data's returns-to-go under draws of ``rewards``
    (see ``threshold_range_from_data``; its generator is seeded with ``seed`` and separate from training's).

    A sequence of seeds gives a population learner for ``train_population``; ``rewards``
    is then one source for all seeds or one per seed, and static CVaR gets each seed's range from its own."""
    is_codac = isinstance(config, CODACConfig)
    population = not isinstance(seed, numbers.Integral)
    threshold_range = None
    if is_codac and config.objective == "static_cvar" and config.threshold_range is None:
        if population:
            sources = per_seed_sources(rewards, len(seed))
            threshold_range = [
                threshold_range_from_data(dataset, r, config.gamma, seed=s) for s, r in zip(seed, sources, strict=True)
            ]
        else:
            threshold_range = threshold_range_from_data(dataset, rewards, config.gamma, seed=seed)
    if dataset.discrete:
        n_actions = n_actions or dataset.action_dim
        if is_codac:
            return DiscreteCODAC(dataset.obs_dim, n_actions, config, seed, threshold_range, device)
        return DiscreteCQL(dataset.obs_dim, n_actions, config, seed, device)
    act_dim = dataset.action_dim
    low = np.full(act_dim, -1.0) if action_low is None else np.broadcast_to(action_low, (act_dim,))
    high = np.full(act_dim, 1.0) if action_high is None else np.broadcast_to(action_high, (act_dim,))
    if not np.all(low < high):
        raise ValueError(f"action_low must be below action_high, got {low} and {high}")
    low, high = low.astype(float).tolist(), high.astype(float).tolist()
    if is_codac:
        return CODAC(dataset.obs_dim, act_dim, low, high, config, seed, threshold_range, device)
    return CQL(dataset.obs_dim, act_dim, low, high, config, seed, device)


def learned_policy(learner, reward_fn=None):
    """The acting policy of a learner (greedy / actor mean / static CVaR with its threshold)."""
    if getattr(learner, "seeds", None) is not None:
        raise ValueError("a population has one policy per seed: use learned_policy(learner.member(s))")
    config = learner.config
    objective = getattr(config, "objective", "q")
    if objective == "static_cvar":
        actor = getattr(learner, "actor", None)
        return StaticCVaRPolicy(
            learner.critic,
            (learner.scaler.low, learner.scaler.high),
            config.gamma,
            config.cvar_alpha,
            actor=actor,
            n_quantiles=config.n_quantiles,
            n_threshold_candidates=config.n_threshold_candidates,
            reward_fn=reward_fn,
        )
    if isinstance(learner, (DiscreteCQL, DiscreteCODAC)):
        n_quantiles = getattr(config, "n_quantiles", 32)
        return DiscreteGreedyPolicy(learner.critic, objective, getattr(config, "cvar_alpha", 1.0), n_quantiles)
    return ActorPolicy(learner.actor)
