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
from drlhf_algos.reward.bradley_terry import BradleyTerryConfig, fit_bradley_terry
from drlhf_algos.reward.distributional import DistributionalConfig, fit_distributional
from drlhf_algos.reward.ensemble import EnsembleConfig, fit_ensemble

__all__ = ["fit_reward_model"]


def fit_reward_model(data: PreferenceData, config, seed: int = 0):
    """Fit the reward learner of ``config`` (a Bradley-Terry, ensemble or distributional config) on ``data``."""
    if isinstance(config, BradleyTerryConfig):
        return fit_bradley_terry(data, config, seed)
    if isinstance(config, EnsembleConfig):
        return fit_ensemble(data, config, seed)
    if isinstance(config, DistributionalConfig):
        return fit_distributional(data, config, seed)
    raise TypeError(
        f"config: expected BradleyTerryConfig, EnsembleConfig or DistributionalConfig, got {type(config).__name__}"
    )
