"""The ``device`` settings of the learners (``train.device``, ``reward.device``): names and their torch devices."""

from __future__ import annotations

import torch

__all__ = ["DEVICES", "check_device", "resolve_device"]

DEVICES = ("auto", "cpu", "cuda")


def check_device(name: str, field: str) -> None:
    """A ValueError naming ``field`` for a setting that is not one of :data:`DEVICES`."""
    if name not in DEVICES:
        raise ValueError(f"{field} must be one of {list(DEVICES)}, got {name!r}")


def resolve_device(name: str, field: str = "train.device") -> torch.device:
    """The torch device of a ``device`` setting (``auto``: CUDA if available); ``cuda`` without one is refused."""
    check_device(name, field)
    if name == "auto":
        return torch.device("cuda" if torch.cuda.is_available() else "cpu")
    if name == "cuda" and not torch.cuda.is_available():
        raise ValueError(f"{field} is 'cuda' but torch sees no CUDA device (use 'auto' or 'cpu')")
    return torch.device(name)
