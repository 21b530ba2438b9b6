"""Flatten per-step space values of a whole episode at once, in ``gymnasium.spaces.flatten``'s layout."""

from __future__ import annotations

from typing import Any

import gymnasium as gym
import numpy as np


def flatten_steps(space: gym.Space, data: Any) -> np.ndarray:
    """``(T, flatdim(space))`` float array; row t equals ``gym.spaces.flatten(space, value at t)``.

    Box values are reshaped, Discrete ones one-hot encoded, Dict and Tuple parts concatenated in space order.
    """
    if isinstance(space, gym.spaces.Box):
        arr = np.asarray(data)
        return arr.reshape(len(arr), -1)
    if isinstance(space, gym.spaces.Discrete):
        idx = np.asarray(data, dtype=np.int64).reshape(-1) - int(space.start)
        out = np.zeros((len(idx), int(space.n)), dtype=space.dtype)
        out[np.arange(len(idx)), idx] = 1
        return out
    if isinstance(space, gym.spaces.Dict):
        parts = [flatten_steps(sub, data[key]) for key, sub in space.spaces.items()]
    elif isinstance(space, gym.spaces.Tuple):
        parts = [flatten_steps(sub, data[i]) for i, sub in enumerate(space.spaces)]
    else:
        raise TypeError(f"cannot flatten a {type(space).__name__} space")
    return np.concatenate([p.astype(np.result_type(*[q.dtype for q in parts])) for p in parts], axis=1)
