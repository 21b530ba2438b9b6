"""One entry point for every reward learner: the config's type picks it.

=========================== ============================================= =====================
config                      what                                          learner
=========================== ============================================= =====================
``BradleyTerryConfig``      Bradley-Terry MLE (Eq. 1), transformer or MLP fit_bradley_terry
``EnsembleConfig``          ensemble of Bradley-Terry members, mean + k std fit_ensemble
``DistributionalConfig``    distributional model + MAP refinement (Alg. 1) fit_distributional
=========================== ============================================= =====================

The presets of the paper's methods (``quick``, ``paper``, ``micro``) are in :mod:`drlhf_algos.methods.presets`:
``method_config("D-RLHF", "quick").reward`` is D-RLHF's reward config at the quick budget.
"""

from __future__ import annotations

from drlhf_algos.preferences import PreferenceData
from drlhf_algos.reward._training import progress_bars
from drlhf_algos.reward.bradley_terry import BradleyTerryConfig, fit_bradley_terry
from drlhf_algos.reward.distributional import DistributionalConfig, fit_distributional
from drlhf_algos.reward.distributional_population import fit_distributional_population
from drlhf_algos.reward.ensemble import EnsembleConfig, fit_ensemble
from drlhf_algos.reward.population import fit_bradley_terry_population, fit_ensemble_population

__all__ = ["fit_reward_model", "fit_reward_population"]


def fit_reward_model(data: PreferenceData, config, seed: int = 0, progress: bool = False):
    """Fit the reward learner of ``config`` (a Bradley-Terry, ensemble or distributional config) on ``data``;
    ``progress`` draws a tqdm bar per optimisation loop (steps and loss)."""
    with progress_bars(progress):
        return _fit(data, config, seed)


def _fit(data: PreferenceData, config, seed: int):
    if isinstance(config, BradleyTerryConfig):
        return fit_bradley_terry(data, config, seed)
    if isinstance(config, EnsembleConfig):
        return fit_ensemble(data, config, seed)
    if isinstance(config, DistributionalConfig):
        return fit_distributional(data, config, seed)
    raise TypeError(
        f"config: expected BradleyTerryConfig, EnsembleConfig or DistributionalConfig, got {type(config).__name__}"
    )


def fit_reward_population(data: PreferenceData, config, seeds: list[int]) -> list:
    """The reward models of ``config`` for every seed (:func:`fit_reward_model`), fitted as one population
    (:mod:`drlhf_algos.reward.population`); a single seed is fitted alone."""
    if len(seeds) == 1:
        return [fit_reward_model(data, config, seeds[0])]
    if isinstance(config, BradleyTerryConfig):
        return fit_bradley_terry_population(data, config, seeds)
    if isinstance(config, EnsembleConfig):
        return fit_ensemble_population(data, config, seeds)
    if isinstance(config, DistributionalConfig):
        return fit_distributional_population(data, config, seeds)
    return [fit_reward_model(data, config, seed) for seed in seeds]
