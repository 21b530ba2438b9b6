"""``risky-envs datasets derive``: a recipe derived from a published one by dotted ``FIELD=VALUE`` settings.

Every setting is checked where it was typed, before anything is built, and an error names it: the path must name
a field of the recipe (list items by index, ``annotators.0.oracle.params.p_risky``), an argument of the env
(``env_kwargs.*``) or of the oracle (``...oracle.params.*``); the value (JSON, or a bare string) must be of the
kind of the value it replaces (a number for a number); and the recipe it gives must validate (ranges) and make
its env.
"""

from __future__ import annotations

import copy
import json
import math
from typing import Any

from risky_envs.datasets.recipe import Recipe, RecipeError, list_recipes, load_recipe

_MISSING = object()


def parse_setting(text: str) -> tuple[list[str], Any]:
    """``"a.0.b=0.3"`` -> ``(["a", "0", "b"], 0.3)``; a value that is not JSON is taken as a string."""
    path, sep, raw = text.partition("=")
    keys = path.split(".")
    if not sep or not path or not all(keys):
        raise RecipeError(f"--set {text!r}: expected FIELD=VALUE with a dotted FIELD, e.g. num_queries=500")
    try:
        value = json.loads(raw)
    except json.JSONDecodeError:
        value = raw
    if isinstance(value, float) and not math.isfinite(value):
        raise RecipeError(f"--set {path}: expected a finite number, got {raw!r}")
    return keys, value


def _kind(value: Any) -> str:
    if isinstance(value, bool):
        return "true or false"
    if isinstance(value, int | float):
        return "a number"
    return {str: "a string", list: "a list", dict: "an object"}.get(type(value), type(value).__name__)


def _child(node: Any, key: str, where: str) -> Any:
    """``node[key]`` of a recipe tree (list items by index); a missing object field starts as ``{}``."""
    if isinstance(node, list):
        if not key.isdigit() or int(key) >= len(node):
            raise RecipeError(f"--set {where}: no item {key!r} (the list has {len(node)}, indices 0..{len(node) - 1})")
        return node[int(key)]
    if isinstance(node, dict):
        return node.setdefault(key, {})
    raise RecipeError(f"--set {where}: {_kind(node)} has no field {key!r}")


def apply_setting(data: dict, keys: list[str], value: Any) -> None:
    """Set ``keys`` in the JSON-plain recipe ``data`` to ``value`` (in place), refusing a change of kind."""
    where = ".".join(keys)
    if keys == ["dataset_id"]:
        raise RecipeError("--set dataset_id: give the new id with --id")
    node = data
    for depth, key in enumerate(keys[:-1]):
        node = _child(node, key, ".".join(keys[: depth + 1]))
    last = keys[-1]
    if isinstance(node, list):
        _child(node, last, where)
        old = node[int(last)]
    elif isinstance(node, dict):
        old = node.get(last, _MISSING)
    else:
        raise RecipeError(f"--set {where}: {'.'.join(keys[:-1])} is {_kind(node)}, it has no field {last!r}")
    if old is not _MISSING and old is not None and value is not None and _kind(old) != _kind(value):
        raise RecipeError(f"--set {where}: expected {_kind(old)} (it was {json.dumps(old)}), got {json.dumps(value)}")
    if isinstance(node, list):
        node[int(last)] = value
    else:
        node[last] = value


def _check_env(recipe: Recipe, where: str) -> None:
    """Make the recipe's env once, so a bad or unknown env argument fails here rather than in the build."""
    import gymnasium as gym

    import risky_envs  # noqa: F401  (registers the envs)

    try:
        gym.make(recipe.env_id, **recipe.env_kwargs).close()
    except (TypeError, ValueError, gym.error.Error) as err:
        raise RecipeError(f"--set {where}: {recipe.env_id} refuses its env_kwargs: {err}") from None


def derive_recipe(base_id: str, dataset_id: str, settings: list[str]) -> Recipe:
    """The published recipe ``base_id`` with ``settings`` (``FIELD=VALUE``) applied and the id ``dataset_id``.

    Unless a setting gives a ``description``, the base's gets a sentence naming where the recipe came from.
    """
    published = list_recipes()
    if base_id not in published:
        raise RecipeError(f"{base_id!r} is not a published dataset id (`risky-envs datasets list` lists them)")
    if dataset_id in published:
        raise RecipeError(f"--id {dataset_id}: that is a published dataset id; give the variant a name of its own")
    base = load_recipe(base_id)
    data = copy.deepcopy(base.to_dict())
    data["dataset_id"] = dataset_id
    try:
        recipe = Recipe.from_dict(data)
    except RecipeError as err:
        raise RecipeError(f"--id {dataset_id}: {err}") from None
    for text in settings:
        keys, value = parse_setting(text)
        apply_setting(data, keys, value)
        where = ".".join(keys)
        try:
            recipe = Recipe.from_dict(data)
        except RecipeError as err:
            raise RecipeError(f"--set {where}: {err}") from None
        if keys[0] in ("env_id", "env_kwargs"):
            _check_env(recipe, where)
    if not any(parse_setting(text)[0] == ["description"] for text in settings):
        note = f"Derived from {base_id} with {' '.join(settings) or 'no changes'}."
        data["description"] = f"{base.description} {note}".strip()
        recipe = Recipe.from_dict(data)
    return recipe


def write_recipe(recipe: Recipe, path) -> None:
    """Write ``recipe`` as the JSON ``datasets build FILE.json`` reads (atomically)."""
    from risky_envs._atomic import write_text_atomic

    write_text_atomic(path, json.dumps(recipe.to_dict(), indent=2) + "\n")


__all__ = ["apply_setting", "derive_recipe", "parse_setting", "write_recipe"]
