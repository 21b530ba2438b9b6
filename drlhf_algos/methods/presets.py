"""The config tree of the paper methods: one frozen :class:`MethodConfig` per (method, preset).

``paper`` follows Appendix B (Preference-Transformer-sized reward networks; CODAC's defaults; 500 epochs of 1000
updates; 100 evaluation episodes). ``quick`` fits a 2-core CPU in minutes per run (small transformers, 300 reward
steps, 2000 for D-RLHF's distributional model, 2000 offline updates). ``micro`` is for tests: a handful of steps of
everything. Override any leaf from the command line by its dotted path, e.g. ``--override reward.steps=1000
train.n_updates=5000`` (for E-RLHF the reward steps are ``reward.member.steps``); ``drlhf methods --config D-RLHF``
prints a method's paths and values.
"""

from __future__ import annotations

import dataclasses

from drlhf_algos.config import PRESET_EPISODES, PRESETS
from drlhf_algos.offline import CODACConfig, CQLConfig, TrainConfig
from drlhf_algos.pipeline import EvaluationBudget, MethodConfig
from drlhf_algos.reward import (
    BetaPriorConfig,
    BradleyTerryConfig,
    DistributionalConfig,
    EnsembleConfig,
    TransformerConfig,
)

_SMALL = TransformerConfig(d_model=32, num_heads=2, num_layers=1, feedforward_dim=64, dropout=0.0)
_QUICK_STEPS = {"steps": 300, "batch_size": 32, "learning_rate": 1e-3}
_MICRO_STEPS = {**_QUICK_STEPS, "steps": 6}
BRADLEY_TERRY = {
    "paper": BradleyTerryConfig(network=TransformerConfig(), steps=20_000, batch_size=64),
    "quick": BradleyTerryConfig(network=_SMALL, **_QUICK_STEPS),
    "micro": BradleyTerryConfig(network=_SMALL, **_MICRO_STEPS),
}
_BETA_PRIOR = {
    "paper": BetaPriorConfig(),
    # 2000 steps: at 300 the prior's alpha + beta barely moves from its start (results/reward-mechanism/prior.md)
    "quick": BetaPriorConfig(network=_SMALL, **{**_QUICK_STEPS, "steps": 2000}),
    "micro": BetaPriorConfig(network=_SMALL, **_MICRO_STEPS),
}
# Closed-form CRPS, not the paper's energy score (loss="energy" restores it): at the quick budget its sigma follows the
# posterior's spread. 2000 steps at learning rate 3e-3 without weight decay: the convergence curve of the diagnostic
# on held-out data (results/reward-sigma/). The paper preset keeps Appendix B's steps and learning rate.
_DIST_QUICK = {**_QUICK_STEPS, "steps": 2000, "learning_rate": 3e-3, "weight_decay": 0.0, "loss": "crps"}
DISTRIBUTIONAL = {
    "paper": DistributionalConfig(beta_prior=_BETA_PRIOR["paper"], loss="crps"),
    "quick": DistributionalConfig(network=_SMALL, beta_prior=_BETA_PRIOR["quick"], **_DIST_QUICK, refine_every=25),
    "micro": DistributionalConfig(
        network=_SMALL,
        beta_prior=_BETA_PRIOR["micro"],
        **{**_DIST_QUICK, "steps": 6},
        refine_every=3,
        target_samples=2,
    ),
}
CQL = {"paper": CQLConfig(), "quick": CQLConfig(hidden=(128, 128), actor_lr=1e-4)}
CODAC = {
    "paper": CODACConfig(lagrange=True),
    # quick: CQL's critic (no LayerNorm) and CQL's entropy (alpha tuned, not backed up), with quantiles; with
    # CODAC's own settings its Oracle fails RiskySwimmer-v0 at this budget (CODACConfig.layer_norm). ``paper``
    # keeps CODAC's defaults.
    "quick": CODACConfig(
        hidden=(128, 128),
        n_quantiles=16,
        n_target_quantiles=16,
        actor_lr=1e-4,
        layer_norm=False,
        entropy_alpha=None,
        backup_entropy=False,
    ),
}
TRAIN = {
    "paper": TrainConfig(),
    "quick": TrainConfig(n_updates=2_000, batch_size=128, checkpoint_every=500),
    "micro": TrainConfig(n_updates=40, batch_size=32, checkpoint_every=20),
}
EVALUATION = {
    "paper": EvaluationBudget(episodes=PRESET_EPISODES["paper"]),
    "quick": EvaluationBudget(episodes=PRESET_EPISODES["quick"], curve_points=4, curve_episodes=10, trajectories=10),
    "micro": EvaluationBudget(episodes=PRESET_EPISODES["micro"], curve_points=2, curve_episodes=2, trajectories=2),
}


def _compose(name: str, preset: str) -> MethodConfig:
    """The composition of method ``name`` (see :mod:`drlhf_algos.methods`) at ``preset``."""
    learners = "quick" if preset == "micro" else preset  # micro shrinks steps, not networks
    bt, dist = BRADLEY_TERRY[preset], DISTRIBUTIONAL[preset]
    codac = CODAC[learners]
    parts = {
        "RLHF": (bt, CQL[learners], False),
        "CQL-HF": (bt, CQL[learners], False),
        "E-RLHF": (EnsembleConfig(member=bt, std_coefficient=1.0), CQL[learners], False),
        "CODAC-HF": (bt, dataclasses.replace(codac, objective="cvar"), False),
        "D-RLHF": (dist, dataclasses.replace(codac, objective="static_cvar"), True),
        "D-RLHF-Uniform": (
            dataclasses.replace(dist, prior="uniform"),
            dataclasses.replace(codac, objective="static_cvar"),
            True,
        ),
        "D-RLHF-Neutral": (dist, dataclasses.replace(codac, objective="expectation"), True),
        "Oracle": (None, CQL[learners], False),
        "Oracle-CODAC": (None, dataclasses.replace(codac, objective="expectation"), False),
    }
    if name not in parts:
        raise ValueError(f"unknown paper method {name!r}; valid: {list(parts)}")
    reward, offline, sample = parts[name]
    return MethodConfig(reward, offline, TRAIN[preset], EVALUATION[preset], sample_rewards=sample)


def method_config(name: str, preset: str = "quick") -> MethodConfig:
    """The config of paper method ``name`` at ``preset`` (``quick``, ``paper`` or ``micro``)."""
    if preset not in PRESETS:
        raise ValueError(f"preset must be one of {list(PRESETS)}, got {preset!r}")
    return _compose(name, preset)
