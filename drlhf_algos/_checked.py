"""Torch files that carry a checksum of their own contents (reward models, checkpoints), written atomically.

The checksum is a sha256 over the saved tree (keys, tensor dtypes, shapes and bytes, other values' ``repr``),
stored under ``"sha256"`` beside it, so flipped bytes in a tensor are found on load, and a file torch cannot
read (truncated, emptied) is reported with its path instead of a traceback from the zip reader.
"""

from __future__ import annotations

import hashlib
import os
from collections.abc import Callable
from pathlib import Path

import torch

from drlhf_algos._atomic import atomic_path

CHECKSUM_KEY = "sha256"


class CorruptFileError(ValueError):
    """A saved file that cannot be read or whose contents do not match its checksum; the message names it."""


def _update(digest, value) -> None:
    if isinstance(value, dict):
        for key in sorted(value, key=repr):
            digest.update(f"k{key!r}".encode())
            _update(digest, value[key])
    elif isinstance(value, list | tuple):
        digest.update(f"[{len(value)}".encode())
        for item in value:
            _update(digest, item)
    elif isinstance(value, torch.Tensor):
        tensor = value.detach().cpu().contiguous()
        digest.update(f"t{tensor.dtype}{tuple(tensor.shape)}".encode())
        digest.update(tensor.reshape(-1).view(torch.uint8).numpy().tobytes())
    else:
        digest.update(f"v{value!r}".encode())


def tree_sha256(payload) -> str:
    """sha256 of a saved tree (see the module docstring)."""
    digest = hashlib.sha256()
    _update(digest, payload)
    return digest.hexdigest()


def save_checked(payload: dict, path: str | os.PathLike) -> None:
    """``torch.save`` ``payload`` with its checksum, atomically."""
    with atomic_path(path) as tmp:
        torch.save({**payload, CHECKSUM_KEY: tree_sha256(payload)}, tmp)


def load_checked(path: str | os.PathLike, map_location=None, required: bool | Callable[[dict], bool] = True) -> dict:
    """Read a file of :func:`save_checked` (``weights_only=True``) and check its checksum; a file without one is
    refused when ``required`` (or ``required(payload)``), else returned as it is (files from before checksums)."""
    path = Path(path)
    try:
        payload = torch.load(path, weights_only=True, map_location=map_location)
    except Exception as err:  # torch raises RuntimeError, EOFError, pickle errors, zip errors alike
        raise CorruptFileError(f"{path} cannot be read, it is truncated or corrupted ({str(err)[:80]})") from None
    if not isinstance(payload, dict):
        raise CorruptFileError(f"{path} holds a {type(payload).__name__}, not a saved dict")
    stored = payload.pop(CHECKSUM_KEY, None)
    if stored is None:
        if required(payload) if callable(required) else required:
            raise CorruptFileError(f"{path} carries no checksum")
        return payload
    if tree_sha256(payload) != stored:
        raise CorruptFileError(f"{path} does not match its checksum: the file is corrupted")
    return payload
