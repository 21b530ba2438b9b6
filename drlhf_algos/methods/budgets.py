"""Budgets of the paper methods per preset: reward-model config, offline learner config, updates, evaluation.

``paper`` follows Appendix B (the reward presets of :mod:`drlhf_algos.reward.methods`, CODAC's defaults, 500
epochs of 1000 updates, 100 evaluation episodes). ``quick`` fits a 2-core CPU in minutes per run. ``micro`` is
for tests: a handful of steps of everything, so the whole pipeline runs in seconds.
"""

from __future__ import annotations

import dataclasses
from dataclasses import dataclass

from drlhf_algos.offline import PRESETS as OFFLINE_PRESETS
from drlhf_algos.offline import TrainConfig
from drlhf_algos.reward import reward_config


@dataclass(frozen=True)
class Budget:
    """How much of each stage one run gets."""

    train: TrainConfig
    """Offline updates, batch size and checkpoint interval."""
    eval_episodes: int
    """Evaluation episodes after training (the paper: 100)."""
    curve_points: int
    """Evaluations during training for the learning curve (Figure 7), evenly spaced; 0 for none."""
    curve_episodes: int
    """Episodes per learning-curve evaluation."""
    trajectories: int
    """Evaluation episodes whose (x, y) path is recorded for the trajectory figures (Figures 4 and 8)."""


BUDGETS = {
    "paper": Budget(OFFLINE_PRESETS["paper"]["train"], 100, 10, 20, 10),
    "quick": Budget(TrainConfig(n_updates=2_000, batch_size=128, checkpoint_every=500), 100, 4, 10, 10),
    "micro": Budget(TrainConfig(n_updates=40, batch_size=32, checkpoint_every=20), 4, 2, 2, 2),
}


def _micro(config):
    """A config with every step count cut to a few (reward learners nest member/prior configs)."""
    changes = {}
    for field in dataclasses.fields(config):
        value = getattr(config, field.name)
        if field.name == "steps":
            changes["steps"] = 6
        elif field.name in ("refine_every",):
            changes[field.name] = 3
        elif field.name in ("target_samples",):
            changes[field.name] = 2
        elif dataclasses.is_dataclass(value) and hasattr(value, "steps"):
            changes[field.name] = _micro(value)
    return dataclasses.replace(config, **changes)


def reward_config_for(reward_method: str, preset: str, overrides: dict):
    """The reward learner's config for ``preset`` with ``reward.<field>`` overrides applied."""
    config = reward_config(reward_method, "quick" if preset == "micro" else preset)
    if preset == "micro":
        config = _micro(config)
    return _override(config, overrides, "reward.")


def offline_config_for(learner: str, objective: str | None, preset: str, overrides: dict):
    """The CQL / CODAC config for ``preset`` (micro uses quick's), with ``offline.<field>`` overrides."""
    config = OFFLINE_PRESETS["quick" if preset == "micro" else preset][learner]
    if objective is not None:
        config = dataclasses.replace(config, objective=objective)
    return _override(config, overrides, "offline.")


def budget_for(preset: str, overrides: dict) -> Budget:
    budget = BUDGETS[preset]
    budget = dataclasses.replace(budget, train=_override(budget.train, overrides, "train."))
    return _override(budget, overrides, "budget.")


def _override(config, overrides: dict, prefix: str):
    """Apply ``{prefix + field: value}`` overrides; an unknown field is an error naming the valid ones."""
    mine = {k[len(prefix) :]: v for k, v in overrides.items() if k.startswith(prefix)}
    if not mine:
        return config
    valid = {f.name for f in dataclasses.fields(config)}
    unknown = sorted(set(mine) - valid)
    if unknown:
        raise ValueError(f"unknown override {prefix}{unknown[0]}; valid: {sorted(prefix + v for v in valid)}")
    return dataclasses.replace(config, **mine)
