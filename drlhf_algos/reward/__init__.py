"""Reward learning from preferences: Bradley-Terry (MLP / causal transformer), ensembles (E-RLHF), the Beta prior,
the MAP update of Eq. 8 and its items, the distributional reward model of D-RLHF, and relabelling for offline RL.
The calibration diagnostic is :mod:`drlhf_algos.reward.diagnostics`.

Every learner is ``fit_*(data, config, seed) -> model``; every reward model gives per-step mean, std and samples.
"""

from drlhf_algos.reward.beta_prior import (
    BetaPriorConfig,
    BetaPriorModel,
    beta_elbo,
    beta_kl,
    fit_beta_prior,
    prior_concentrations,
)
from drlhf_algos.reward.bradley_terry import BradleyTerryConfig, bradley_terry_loss, fit_bradley_terry
from drlhf_algos.reward.distributional import DistributionalConfig, energy_score, fit_distributional
from drlhf_algos.reward.ensemble import EnsembleConfig, EnsembleRewardModel, fit_ensemble
from drlhf_algos.reward.items import ITEMISATIONS, map_items
from drlhf_algos.reward.map_update import (
    MapResult,
    comparisons_from_labels,
    eq8_iterations,
    log_posterior,
    map_log_strengths,
)
from drlhf_algos.reward.methods import REWARD_METHODS, fit_reward_model, reward_config
from drlhf_algos.reward.models import GaussianRewardModel, PointRewardModel, RewardModel, segment_returns
from drlhf_algos.reward.networks import MLPConfig, TransformerConfig
from drlhf_algos.reward.relabel import RewardLabels, relabel
from drlhf_algos.reward.serialization import load_model, save_model

__all__ = [
    "ITEMISATIONS",
    "REWARD_METHODS",
    "fit_reward_model",
    "reward_config",
    "BetaPriorConfig",
    "BetaPriorModel",
    "BradleyTerryConfig",
    "DistributionalConfig",
    "EnsembleConfig",
    "EnsembleRewardModel",
    "GaussianRewardModel",
    "MLPConfig",
    "MapResult",
    "PointRewardModel",
    "RewardLabels",
    "RewardModel",
    "TransformerConfig",
    "beta_elbo",
    "beta_kl",
    "bradley_terry_loss",
    "comparisons_from_labels",
    "energy_score",
    "eq8_iterations",
    "fit_beta_prior",
    "fit_bradley_terry",
    "fit_distributional",
    "fit_ensemble",
    "load_model",
    "log_posterior",
    "map_items",
    "map_log_strengths",
    "prior_concentrations",
    "relabel",
    "save_model",
    "segment_returns",
]
