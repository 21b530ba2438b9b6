"""The evaluation env of a dataset, built from what its metadata records, so a policy sees what it learned from.

Minari datasets record the env they were collected in (``env_spec``: id, entry point, kwargs, time limit). We build
that env with ``gymnasium.make`` (the entry point is a string, so ``drlhf_algos`` never imports the package that
defines it) and flatten its observations in Gymnasium's ``flatten`` order, as
:func:`drlhf_algos.preferences.from_minari` flattens the dataset's (``Discrete`` one-hot, ``Dict`` concatenated).
Datasets without ``env_spec`` may record ``env_id`` and ``env_kwargs`` (JSON) instead.

    data = from_minari("risky/gridworld/layout1-v1")  # Discrete cells come one-hot: 77 numbers per step
    ...
    evaluate(policy, dataset_env("risky/gridworld/layout1-v1"))  # the same env, observations one-hot too

:func:`observation_mismatch` is the one-line explanation that :func:`drlhf_algos.evaluate` and the learned policies
give when an observation is not the flat vector a policy was trained on.
"""

from __future__ import annotations

import json
from dataclasses import dataclass

import gymnasium as gym
import numpy as np

FLATTENING = (
    "policies take observations flattened as from_minari flattens the dataset's (gymnasium.spaces.flatten: "
    "Discrete one-hot, Dict and Tuple concatenated): evaluate on drlhf_algos.dataset_env(DATASET_ID), or wrap "
    "the env in gymnasium.wrappers.FlattenObservation"
)


@dataclass(frozen=True)
class DatasetEnv:
    """A picklable factory of the flattened evaluation env; call it for a new env."""

    env_id: str
    """Gymnasium id the dataset records."""
    env_kwargs: tuple[tuple[str, object], ...]
    """Env kwargs the dataset records, as sorted pairs."""
    env_spec_json: str | None = None
    """The dataset's ``EnvSpec`` as JSON (entry point, time limit); None: ``gym.make(env_id, **env_kwargs)``."""

    def __call__(self) -> gym.Env:
        if self.env_spec_json is None:
            env = gym.make(self.env_id, **dict(self.env_kwargs))
        else:
            env = gym.make(gym.envs.registration.EnvSpec.from_json(self.env_spec_json))
        return gym.wrappers.FlattenObservation(env)


def dataset_env(dataset_id: str) -> DatasetEnv:
    """The evaluation env factory of an installed Minari dataset; a clear error if it records no env."""
    import minari

    metadata = minari.load_dataset(dataset_id).storage.metadata
    spec_json = metadata.get("env_spec")
    if spec_json:
        spec = gym.envs.registration.EnvSpec.from_json(spec_json)
        return DatasetEnv(spec.id, tuple(sorted(spec.kwargs.items())), spec_json)
    if "env_id" in metadata:
        kwargs = json.loads(metadata.get("env_kwargs") or "{}")
        return DatasetEnv(str(metadata["env_id"]), tuple(sorted(kwargs.items())))
    raise ValueError(f"dataset {dataset_id!r} records no env (neither env_spec nor env_id in its metadata)")


def observation_mismatch(observation_or_space, obs_dim: int) -> str | None:
    """Why an observation (or every observation of a space) cannot go to a policy of ``obs_dim`` flat inputs.

    None when it can: a Box of shape ``(obs_dim,)``, or an array whose last axis is ``obs_dim`` (one observation
    or a batch). Otherwise one line naming what came, what the policy takes and which flattening gives it.
    """
    if isinstance(observation_or_space, gym.Space):
        space = observation_or_space
        if isinstance(space, gym.spaces.Box) and space.shape == (obs_dim,):
            return None
        try:
            flat = f" (flattened: {gym.spaces.flatdim(space)} numbers)"
        except (NotImplementedError, ValueError):
            flat = ""
        return f"the env gives {space} observations{flat}, the policy takes {obs_dim} flat numbers: {FLATTENING}"
    if isinstance(observation_or_space, dict):
        return f"a dict observation does not match the policy's {obs_dim} inputs: {FLATTENING}"
    shape = np.shape(observation_or_space)
    if len(shape) in (1, 2) and shape[-1] == obs_dim:
        return None
    return f"observation of shape {shape} does not match the policy's {obs_dim} inputs: {FLATTENING}"
