"""Build a preference dataset from its recipe (Procedure 3.1), atomically, into Minari's datasets root.

Seeds, all derived from ``recipe.seed`` with ``numpy.random.SeedSequence`` (so each is independent of how many
episodes or queries the others use):

- episode ``j`` of policy ``i`` resets with ``derive_seed(seed, 0, i, j)``;
- policy ``i`` is built with ``derive_seed(seed, 1, i)``;
- segment pairs are drawn from ``default_rng(SeedSequence([seed, 2]))``;
- labels (annotator choice and every oracle draw) from ``default_rng(SeedSequence([seed, 3]))``;
- the uniform-random policy behind ``ref_min_score`` (:mod:`risky_envs.datasets.reference`): its episode ``j``
  resets with ``derive_seed(seed, 4, j)``, its action space is seeded with ``derive_seed(seed, 5)``.

Episodes are stored policy by policy: ids ``i * N .. (i + 1) * N - 1`` belong to policy ``i``; each Minari
episode also carries a ``policy`` attribute in its episode metadata.
"""

from __future__ import annotations

import json
import warnings
from pathlib import Path

import gymnasium as gym
import numpy as np

import risky_envs
from risky_envs.datasets import install, manifest, queries, reference, table
from risky_envs.datasets.collect import Episode, run_episode
from risky_envs.datasets.recipe import Recipe, load_recipe
from risky_envs.datasets.seeds import derive_seed


def recipe_policies(recipe: Recipe):
    """``make_policy(env, variant, seed)`` for the recipe's behaviour-policy family."""
    from risky_envs.policies import make_policy

    return lambda env, variant, seed: make_policy(env, variant, seed, recipe.behaviour)


def collect(recipe: Recipe, progress: bool = False, make_policy=None) -> tuple[list[Episode], list[str], list[str]]:
    """All episodes of all behaviour policies, the policy variant of each, and each policy's class path."""
    from tqdm.auto import tqdm

    if make_policy is None:
        make_policy = recipe_policies(recipe)
    episodes, variants, classes = [], [], []
    for i, variant in enumerate(recipe.policies):
        env = gym.make(recipe.env_id, **recipe.env_kwargs)
        try:
            policy = make_policy(env, variant, derive_seed(recipe.seed, 1, i))
            classes.append(f"{type(policy).__module__}:{type(policy).__qualname__}")
            bar = tqdm(range(recipe.episodes_per_policy), desc=f"{variant} episodes", disable=not progress)
            for j in bar:
                episodes.append(run_episode(env, policy, derive_seed(recipe.seed, 0, i, j)))
                variants.append(variant)
        finally:
            env.close()
    return episodes, variants, classes


def label(recipe: Recipe, episodes: list[Episode], variants: list[str]) -> tuple[table.PreferenceTable, int]:
    """Sample the recipe's segment pairs and label them; return the table and the number of skipped queries."""
    pairs = queries.sample_queries(
        [len(e) for e in episodes],
        recipe.num_queries,
        recipe.segment_length,
        np.random.default_rng(np.random.SeedSequence([recipe.seed, 2])),
    )
    rng = np.random.default_rng(np.random.SeedSequence([recipe.seed, 3]))
    return queries.label_queries(episodes, variants, pairs, recipe.segment_length, recipe.make_crowd(), rng)


def build(recipe: Recipe | str, *, progress: bool = False, make_policy=None) -> Path:
    """Build ``recipe`` (or the recipe of a dataset id) unless already installed; return the dataset folder.

    Runs under the id's lock and installs with one rename (see :mod:`risky_envs.datasets.install`), so a build
    killed midway leaves nothing listed and concurrent builds of one id do not interfere. An installed dataset
    of that id built from a *different* recipe is an error (delete it with ``minari.delete_dataset`` first).
    ``make_policy(env, variant, seed)`` builds the behaviour policies (default:
    :func:`risky_envs.policies.make_policy`; any object with SB3's ``predict`` will do).
    """
    if isinstance(recipe, str):
        recipe = load_recipe(recipe)
    root = install.datasets_root()
    with install.id_lock(recipe.dataset_id, root):
        if install.is_installed(recipe.dataset_id, root):
            return _check_same_recipe(install.dataset_dir(recipe.dataset_id, root), recipe)
        with install.staging_dir(recipe.dataset_id, root) as stage:
            episodes, variants, classes = collect(recipe, progress, make_policy)
            prefs, skipped = label(recipe, episodes, variants)
            references = reference.reference_metadata(recipe, episodes, variants)
            _write(stage, recipe, episodes, variants, classes, prefs, skipped, references)
            return install.install_staged(stage / recipe.dataset_id, recipe.dataset_id, root)


def _check_same_recipe(folder: Path, recipe: Recipe) -> Path:
    metadata = json.loads((folder / "data" / "metadata.json").read_text())
    if metadata.get("recipe") != json.dumps(recipe.to_dict(), sort_keys=True):
        raise ValueError(
            f"{recipe.dataset_id} is installed at {folder} but was built from a different recipe; "
            "delete it (minari.delete_dataset) to rebuild, or give the new recipe a new version"
        )
    return folder


def _write(stage: Path, recipe: Recipe, episodes, variants, classes, prefs, skipped: int, references: dict) -> None:
    import minari

    env = gym.make(recipe.env_id, **recipe.env_kwargs)
    with install.minari_root(stage), warnings.catch_warnings():
        warnings.simplefilter("ignore", UserWarning)  # Minari warns about every optional field left out
        dataset = minari.create_dataset_from_buffers(
            dataset_id=recipe.dataset_id,
            buffer=[ep.to_buffer(k) for k, ep in enumerate(episodes)],
            env=env,
            algorithm_name=f"risky_envs behaviour policies {', '.join(recipe.policies)}",
            author="risky-rlhf",
            description=recipe.description or None,
        )
    env.close()
    storage = dataset.storage
    storage.update_episode_metadata([{"policy": v} for v in variants])
    sha = table.write_csv(storage.data_path / table.FILE_NAME, prefs)
    storage.update_metadata({**_metadata(recipe, classes, sha, skipped), **references})


def _metadata(recipe: Recipe, classes: list[str], preference_sha256: str, skipped: int) -> dict:
    n = recipe.episodes_per_policy
    policies = [
        {"variant": v, "class": c, "seed": derive_seed(recipe.seed, 1, i), "episodes": [i * n, (i + 1) * n]}
        for i, (v, c) in enumerate(zip(recipe.policies, classes, strict=True))
    ]
    seeds = {
        "recipe_seed": recipe.seed,
        "episode_reset_seed": "derive_seed(recipe_seed, 0, policy_index, episode_index)",
        "policy_seed": "derive_seed(recipe_seed, 1, policy_index)",
        "query_rng": "default_rng(SeedSequence([recipe_seed, 2]))",
        "label_rng": "default_rng(SeedSequence([recipe_seed, 3]))",
        "random_policy_reset_seed": "derive_seed(recipe_seed, 4, episode_index)",
        "random_policy_action_seed": "derive_seed(recipe_seed, 5)",
    }
    return {
        "preference_schema_version": table.SCHEMA_VERSION,
        "preference_file": table.FILE_NAME,
        "preference_sha256": preference_sha256,
        "preference_annotators": json.dumps(recipe.make_crowd().describe()),
        "preference_skipped": int(skipped),
        "env_id": recipe.env_id,
        "env_kwargs": json.dumps(recipe.env_kwargs, sort_keys=True),
        "behaviour_policies": json.dumps(policies),
        "seeds": json.dumps(seeds),
        "recipe": json.dumps(recipe.to_dict(), sort_keys=True),
        "library_versions": json.dumps(manifest.library_versions(), sort_keys=True),
        "risky_rlhf_version": risky_envs.__version__,
    }
