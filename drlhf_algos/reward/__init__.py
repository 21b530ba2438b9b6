"""Reward learning from preferences: Bradley-Terry (MLP / causal transformer), ensembles (E-RLHF), the Beta prior,
the MAP update of Eq. 8, the distributional reward model of D-RLHF, and relabelling for offline RL.

Every learner is ``fit_*(data, config, seed) -> model`` (``fit_reward_model`` picks it by the config's type);
every reward model gives per-step mean, std and samples. Losses and model classes live in the submodules.
"""

from drlhf_algos.reward.beta_prior import BetaPriorConfig, fit_beta_prior
from drlhf_algos.reward.bradley_terry import BradleyTerryConfig, fit_bradley_terry
from drlhf_algos.reward.distributional import DistributionalConfig, fit_distributional
from drlhf_algos.reward.ensemble import EnsembleConfig, fit_ensemble
from drlhf_algos.reward.map_update import comparisons_from_labels, log_posterior, map_log_strengths
from drlhf_algos.reward.methods import fit_reward_model, fit_reward_population
from drlhf_algos.reward.models import RewardModel
from drlhf_algos.reward.networks import MLPConfig, TransformerConfig
from drlhf_algos.reward.online import OnlineRewardFn
from drlhf_algos.reward.relabel import RewardLabels, relabel
from drlhf_algos.reward.serialization import load_model, save_model

__all__ = [
    "BetaPriorConfig",
    "BradleyTerryConfig",
    "DistributionalConfig",
    "EnsembleConfig",
    "MLPConfig",
    "OnlineRewardFn",
    "RewardLabels",
    "RewardModel",
    "TransformerConfig",
    "comparisons_from_labels",
    "fit_beta_prior",
    "fit_bradley_terry",
    "fit_distributional",
    "fit_ensemble",
    "fit_reward_model",
    "fit_reward_population",
    "load_model",
    "log_posterior",
    "map_log_strengths",
    "relabel",
    "save_model",
]
