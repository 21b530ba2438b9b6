"""The evaluation env of a dataset, built from what its metadata records, so a policy sees what it learned from.

Minari datasets record the env they were collected in (``env_spec``: id, entry point, kwargs, time limit). We build
that env with ``gymnasium.make`` (the entry point is a string, so ``drlhf_algos`` never imports the package that
defines it) and flatten its observations in Gymnasium's ``flatten`` order, as
:func:`drlhf_algos.preferences.from_minari` flattens the dataset's (``Discrete`` one-hot, ``Dict`` concatenated).
Datasets without ``env_spec`` may record ``env_id`` and ``env_kwargs`` (JSON) instead.
"""

from __future__ import annotations

import json
from dataclasses import dataclass

import gymnasium as gym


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
