"""The reward-learning methods of the paper by name, with their quick and paper presets.

=================== ===================================================== ===========================
method              what                                                  learner / config
=================== ===================================================== ===========================
``rlhf``            Bradley-Terry MLE, causal transformer (Eq. 1)         fit_bradley_terry
``rlhf_mlp``        Bradley-Terry MLE, Markovian MLP                      fit_bradley_terry
``e_rlhf``          ensemble of 5 transformers, mean + k std              fit_ensemble
``d_rlhf``          distributional model, learned Beta prior (Alg. 1)     fit_distributional
``d_rlhf_uniform``  distributional model, alpha = beta = 1 (Newman 26)    fit_distributional
=================== ===================================================== ===========================
"""

from __future__ import annotations

import dataclasses

from drlhf_algos.preferences import PreferenceData
from drlhf_algos.reward._training import progress_bars
from drlhf_algos.reward.bradley_terry import BradleyTerryConfig, fit_bradley_terry
from drlhf_algos.reward.distributional import DistributionalConfig, fit_distributional
from drlhf_algos.reward.ensemble import EnsembleConfig, fit_ensemble

__all__ = ["REWARD_METHODS", "fit_reward_model", "reward_config"]

REWARD_METHODS = ("rlhf", "rlhf_mlp", "e_rlhf", "d_rlhf", "d_rlhf_uniform")


def reward_config(method: str, preset: str = "quick"):
    """The config of ``method`` for ``preset`` (``"quick"``: 2-core CPU, ``"paper"``: Appendix B.1)."""
    if preset not in ("quick", "paper"):
        raise ValueError(f"preset: expected 'quick' or 'paper', got {preset!r}")
    paper = preset == "paper"
    if method == "rlhf":
        return BradleyTerryConfig.PAPER if paper else BradleyTerryConfig.QUICK
    if method == "rlhf_mlp":
        return BradleyTerryConfig.PAPER_MLP if paper else BradleyTerryConfig.QUICK_MLP
    if method == "e_rlhf":
        return EnsembleConfig.PAPER if paper else EnsembleConfig.QUICK
    if method in ("d_rlhf", "d_rlhf_uniform"):
        config = DistributionalConfig.PAPER if paper else DistributionalConfig.QUICK
        return dataclasses.replace(config, prior="beta" if method == "d_rlhf" else "uniform")
    raise ValueError(f"method: expected one of {REWARD_METHODS}, got {method!r}")


def fit_reward_model(
    method: str, data: PreferenceData, config=None, seed: int = 0, preset: str = "quick", progress: bool = False
):
    """Fit ``method`` on ``data`` with ``config`` (default: the ``preset`` config of the method); ``progress``
    draws a tqdm bar per optimisation loop (steps and loss)."""
    config = config if config is not None else reward_config(method, preset)
    with progress_bars(progress):
        return _fit(data, config, seed)


def _fit(data: PreferenceData, config, seed: int):
    if isinstance(config, BradleyTerryConfig):
        return fit_bradley_terry(data, config, seed)
    if isinstance(config, EnsembleConfig):
        return fit_ensemble(data, config, seed)
    if isinstance(config, DistributionalConfig):
        return fit_distributional(data, config, seed)
    raise TypeError(f"config: unsupported config type {type(config).__name__}")
