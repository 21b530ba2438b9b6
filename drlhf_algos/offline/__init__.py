"""Offline RL on learned or true rewards: CQL, CODAC and static-CVaR policies (paper Section 5).

Build an ``OfflineDataset`` from flat transition arrays, pick a ``RewardSource`` (true rewards, a reward
model's mean, or fresh Gaussian draws; learned ones through ``normalise_rewards``), ``make_learner`` from a
config, ``train`` it, and ``learned_policy`` gives an SB3-style policy to ``evaluate`` (``policy.save(path)``,
``load_policy(path)``). Several seeds of any learner train as one batched population
(``make_learner(..., seed=[...])``, ``train_population``). The learner classes and their
losses live in the submodules (``drlhf_algos.offline.cql``, ``.codac``, ``.discrete``, ``.losses``).
"""

from .build import learned_policy, make_learner
from .config import CODACConfig, CQLConfig, TrainConfig
from .data import OfflineDataset
from .normalise import NormalisedRewards, RewardNormaliser, fit_normaliser, normalise_rewards
from .policies import StaticCVaRPolicy, load_policy
from .reward_source import FixedRewards, GaussianRewards, MeanRewards, RewardSource
from .trainer import NonFiniteLossError, train, train_population

__all__ = [
    "CODACConfig",
    "CQLConfig",
    "FixedRewards",
    "GaussianRewards",
    "MeanRewards",
    "NonFiniteLossError",
    "NormalisedRewards",
    "OfflineDataset",
    "RewardNormaliser",
    "RewardSource",
    "StaticCVaRPolicy",
    "TrainConfig",
    "fit_normaliser",
    "learned_policy",
    "load_policy",
    "make_learner",
    "normalise_rewards",
    "train",
    "train_population",
]
