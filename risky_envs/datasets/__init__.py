"""Minari preference datasets: build from a recipe, download, read back with the preference table, export.

Importing this package is cheap; Minari, h5py and tqdm are imported by the functions that need them.
"""

from __future__ import annotations

import importlib

_API = {
    "Recipe": "risky_envs.datasets.recipe",
    "RecipeError": "risky_envs.datasets.recipe",
    "load_recipe": "risky_envs.datasets.recipe",
    "list_recipes": "risky_envs.datasets.recipe",
    "build": "risky_envs.datasets.builder",
    "download": "risky_envs.datasets.downloader",
    "load_preference_dataset": "risky_envs.datasets.reader",
    "LabelledDataset": "risky_envs.datasets.reader",
    "PreferenceTable": "risky_envs.datasets.table",
    "combine_datasets": "risky_envs.datasets.combine",
    "export_uni_rlhf": "risky_envs.datasets.export",
    "export_preference_transformer": "risky_envs.datasets.export",
    "numpy1_pickle": "risky_envs.datasets.export",
    "noise_free_paths": "risky_envs.datasets.plans",
    "write_plans": "risky_envs.datasets.plans",
}


def __getattr__(name: str):
    if name in _API:
        return getattr(importlib.import_module(_API[name]), name)
    raise AttributeError(f"module {__name__!r} has no attribute {name!r}")


__all__ = sorted(_API)
