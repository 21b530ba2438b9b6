"""Save and load reward models as ``torch.save({state_dict, config, ...})``, read back with ``weights_only=True``.

Configs are stored as plain nested dicts tagged with their class name, so loading never unpickles arbitrary
objects. Writes are atomic and carry a checksum of the saved tree (:mod:`drlhf_algos._checked`): a file that
does not match it, or cannot be read, is refused naming it. Format-1 files (no checksum) are still read.
"""

from __future__ import annotations

import dataclasses
import os

from drlhf_algos._checked import load_checked, save_checked
from drlhf_algos.reward.beta_prior import BetaPriorConfig, BetaPriorModel
from drlhf_algos.reward.bradley_terry import BradleyTerryConfig
from drlhf_algos.reward.distributional import DistributionalConfig
from drlhf_algos.reward.ensemble import EnsembleConfig, EnsembleRewardModel
from drlhf_algos.reward.models import GaussianRewardModel, PointRewardModel
from drlhf_algos.reward.networks import MLPConfig, TransformerConfig

__all__ = ["load_model", "save_model"]

FORMAT_VERSION = 2
_READABLE = (1, 2)  # format 1: the same payload without a checksum
_CONFIGS = {
    c.__name__: c
    for c in (BradleyTerryConfig, EnsembleConfig, BetaPriorConfig, DistributionalConfig, MLPConfig, TransformerConfig)
}
_MODELS = {m.__name__: m for m in (PointRewardModel, GaussianRewardModel, EnsembleRewardModel, BetaPriorModel)}


def _config_to_dict(config) -> dict:
    out = {"__class__": type(config).__name__}
    for field in dataclasses.fields(config):
        value = getattr(config, field.name)
        out[field.name] = _config_to_dict(value) if dataclasses.is_dataclass(value) else value
    return out


def _config_from_dict(payload: dict):
    cls = _CONFIGS[payload["__class__"]]
    kwargs = {k: _config_from_dict(v) if isinstance(v, dict) else v for k, v in payload.items() if k != "__class__"}
    return cls(**kwargs)


def save_model(model, path: str | os.PathLike) -> None:
    """Write ``model`` (any reward model or the Beta-prior model) to ``path`` atomically."""
    payload = {
        "format_version": FORMAT_VERSION,
        "model_class": type(model).__name__,
        "config": _config_to_dict(model.config),
        "obs_dim": model.obs_dim,
        "act_dim": model.act_dim,
        "context_length": model.context_length,
        "state_dict": model.state_dict(),
    }
    save_checked(payload, path)


def load_model(path: str | os.PathLike):
    """Rebuild a model written by :func:`save_model` (``torch.load(..., weights_only=True)``), in eval mode; a
    corrupted file raises :class:`drlhf_algos._checked.CorruptFileError` (a ``ValueError``) naming it."""
    payload = load_checked(path, required=lambda p: p.get("format_version") != 1)
    version = payload.get("format_version")
    if version not in _READABLE:
        raise ValueError(f"format_version: {path} has {version}, expected one of {list(_READABLE)}")
    cls = _MODELS.get(payload["model_class"])
    if cls is None:
        raise ValueError(f"model_class: unknown model {payload['model_class']!r} in {path}")
    config = _config_from_dict(payload["config"])
    model = cls(config, payload["obs_dim"], payload["act_dim"], payload["context_length"])
    model.load_state_dict(payload["state_dict"])
    return model.eval()
