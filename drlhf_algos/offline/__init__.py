"""Offline RL on learned or true rewards: CQL, CODAC and static-CVaR policies (paper Section 5).

Build an ``OfflineDataset`` from flat transition arrays, pick a ``RewardSource`` (true rewards, a reward
model's mean, mean + k std, or fresh Gaussian draws; learned ones through ``normalise_rewards``), ``make_learner``
from a config preset, ``train`` it, and ``learned_policy`` gives an SB3-style policy to ``evaluate``.
"""

from .build import learned_policy, make_learner
from .codac import CODAC
from .config import (
    CODAC_PAPER,
    CODAC_QUICK,
    CQL_PAPER,
    CQL_QUICK,
    PRESETS,
    TRAIN_PAPER,
    TRAIN_QUICK,
    CODACConfig,
    CQLConfig,
    TrainConfig,
)
from .cql import CQL
from .data import OfflineDataset, TransitionBatch
from .discrete import DiscreteCODAC, DiscreteCQL
from .normalise import NormalisedRewards, RewardNormaliser, fit_normaliser, normalise_rewards
from .policies import ActorPolicy, DiscreteGreedyPolicy, StaticCVaRPolicy, load_policy
from .reward_source import FixedRewards, GaussianRewards, MeanRewards, OptimisticRewards, RewardSource
from .static_cvar import threshold_range_from_data
from .trainer import NonFiniteLossError, train

__all__ = [
    "ActorPolicy",
    "CODAC",
    "CODACConfig",
    "CODAC_PAPER",
    "CODAC_QUICK",
    "CQL",
    "CQLConfig",
    "CQL_PAPER",
    "CQL_QUICK",
    "DiscreteCODAC",
    "DiscreteCQL",
    "DiscreteGreedyPolicy",
    "FixedRewards",
    "GaussianRewards",
    "MeanRewards",
    "NonFiniteLossError",
    "NormalisedRewards",
    "OfflineDataset",
    "OptimisticRewards",
    "PRESETS",
    "RewardNormaliser",
    "RewardSource",
    "StaticCVaRPolicy",
    "TRAIN_PAPER",
    "TRAIN_QUICK",
    "TrainConfig",
    "TransitionBatch",
    "fit_normaliser",
    "learned_policy",
    "load_policy",
    "make_learner",
    "normalise_rewards",
    "threshold_range_from_data",
    "train",
]
