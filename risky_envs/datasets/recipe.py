"""Dataset recipes: one JSON file per published dataset id, parsed into frozen dataclasses and validated.

A recipe fixes everything a build depends on (env, behaviour policies, sizes, seed, annotators), so the same
recipe on the same library versions gives the same episodes and labels. Schema: ``datasets/README.md``.
Any unknown field or bad value raises :class:`RecipeError` naming it, e.g. ``annotators[0].oracle: unknown
field 'p_risk'``.
"""

from __future__ import annotations

import dataclasses
import json
import math
import os
import re
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

from risky_envs.oracles import (
    PRESETS,
    Crowd,
    Oracle,
    PolicyPreferenceOracle,
    ReturnThresholdOracle,
    bpref_teacher,
)

# namespace(s) of 2+ characters (Minari's rule), a name, and a version: "risky/gridworld-layout1-v0".
DATASET_ID_PATTERN = re.compile(r"^(?:[A-Za-z0-9_][-A-Za-z0-9_]*[A-Za-z0-9_]/)+[A-Za-z0-9_][-A-Za-z0-9_.]*-v\d+$")
ORACLE_KINDS: dict[str, type] = {
    "policy_preference": PolicyPreferenceOracle,
    "return_threshold": ReturnThresholdOracle,
}
RECIPES_ENV_VAR = "RISKY_ENVS_RECIPES"


class RecipeError(ValueError):
    """A recipe field is unknown, missing or has a bad value; the message names it."""


@dataclass(frozen=True)
class TeacherSpec:
    """B-Pref teacher around an annotator's oracle (see :mod:`risky_envs.oracles.bpref`)."""

    preset: str = "oracle"
    """One of oracle, mistake, noisy, skip, myopic, equal."""
    return_scale: float = 1.0
    """Typical segment return; the skip / equal thresholds are eps * return_scale."""


@dataclass(frozen=True)
class OracleSpec:
    """Which rule an annotator follows: ``kind`` plus that oracle class's constructor arguments."""

    kind: str
    """policy_preference or return_threshold."""
    params: dict = field(default_factory=dict)
    """Arguments of the oracle, e.g. {"p_risky": 0.6}."""


@dataclass(frozen=True)
class AnnotatorSpec:
    """One member of the crowd that labels the queries."""

    name: str
    """Recorded in the metadata; index in ``annotators`` = annotator id in the table."""
    oracle: OracleSpec
    """The labelling rule."""
    teacher: TeacherSpec = TeacherSpec()
    """Irrationality added on top (default: none)."""
    weight: float = 1.0
    """Relative share of the queries this annotator answers."""


@dataclass(frozen=True)
class Recipe:
    """Everything a dataset build depends on."""

    dataset_id: str
    """Minari id, ``namespace/name-vN``."""
    env_id: str
    """Registered Gymnasium id of the env."""
    episodes_per_policy: int
    """Episodes collected with each behaviour policy (N_l of Procedure 3.1)."""
    num_queries: int
    """Segment pairs sampled and sent to the annotators (skipped ones are dropped from the table)."""
    segment_length: int
    """Nominal segment length (8 Gridworld, 100 others in the paper)."""
    annotators: tuple[AnnotatorSpec, ...]
    """Who labels the queries."""
    env_kwargs: dict = field(default_factory=dict)
    """JSON-plain constructor arguments of the env."""
    policies: tuple[str, ...] = ("risky", "risk_averse")
    """Behaviour policy variants, built with ``risky_envs.policies.make_policy``."""
    behaviour: str = ""
    """Which family of the env's behaviour policies plays the variants (``risky_envs.policies.FAMILIES``);
    empty: the env's first ones. Left out of :meth:`to_dict` when empty, so older recipes keep their bytes."""
    seed: int = 0
    """Root of every seed of the build (episodes, policies, query sampling, labels)."""
    description: str = ""
    """Free text stored in the Minari metadata."""
    reference_episodes: int = 100
    """Episodes of the uniform-random policy whose mean return is the metadata's ``ref_min_score``."""
    cost_threshold: float | None = None
    """Violations per episode allowed (the normalised cost's threshold); None: the env's default
    (``risky_envs.datasets.reference.COST_THRESHOLDS``)."""

    def __post_init__(self):
        _check_recipe(self)

    def to_dict(self) -> dict:
        """JSON-plain form; ``Recipe.from_dict(r.to_dict()) == r``."""
        data = json.loads(json.dumps(dataclasses.asdict(self)))
        if not data["behaviour"]:
            del data["behaviour"]
        return data

    @classmethod
    def from_dict(cls, data: Any) -> Recipe:
        return _build(cls, data, "recipe")

    def make_crowd(self) -> Crowd:
        """The annotators as a :class:`~risky_envs.oracles.Crowd` (validated oracle arguments)."""
        members = [(a.name, _make_oracle(a, f"annotators[{i}]"), a.weight) for i, a in enumerate(self.annotators)]
        return Crowd.of(members)


_NESTED = {"oracle": OracleSpec, "teacher": TeacherSpec}


def _build(cls, data: Any, where: str):
    if not isinstance(data, dict):
        raise RecipeError(f"{where}: expected an object, got {type(data).__name__}")
    fields = {f.name: f for f in dataclasses.fields(cls)}
    unknown = sorted(set(data) - set(fields))
    if unknown:
        raise RecipeError(f"{where}: unknown field {unknown[0]!r}; allowed: {sorted(fields)}")
    kwargs = {}
    for name, f in fields.items():
        if name not in data:
            if f.default is dataclasses.MISSING and f.default_factory is dataclasses.MISSING:
                raise RecipeError(f"{where}.{name}: missing required field")
            continue
        value = data[name]
        if name == "annotators":
            if not isinstance(value, list) or not value:
                raise RecipeError(f"{where}.annotators: expected a non-empty list")
            value = tuple(_build(AnnotatorSpec, a, f"annotators[{i}]") for i, a in enumerate(value))
        elif name in _NESTED:
            value = _build(_NESTED[name], value, f"{where}.{name}")
        elif name == "policies":
            if not isinstance(value, list):
                raise RecipeError(f"{where}.policies: expected a list of strings")
            value = tuple(value)
        kwargs[name] = value
    return cls(**kwargs)


def _check_type(where: str, value, types, what: str):
    if isinstance(value, bool) and bool not in (types if isinstance(types, tuple) else (types,)):
        raise RecipeError(f"{where}: expected {what}, got {value!r}")
    if not isinstance(value, types):
        raise RecipeError(f"{where}: expected {what}, got {value!r}")


def _check_recipe(r: Recipe) -> None:
    _check_type("dataset_id", r.dataset_id, str, "a string")
    if not DATASET_ID_PATTERN.match(r.dataset_id) or ".." in r.dataset_id.split("/"):
        raise RecipeError(f"dataset_id: expected 'namespace/name-vN' (namespace 2+ characters), got {r.dataset_id!r}")
    _check_type("env_id", r.env_id, str, "a string")
    _check_type("env_kwargs", r.env_kwargs, dict, "an object")
    for name in ("episodes_per_policy", "num_queries", "segment_length", "reference_episodes"):
        value = getattr(r, name)
        _check_type(name, value, int, "a positive integer")
        if value < 1:
            raise RecipeError(f"{name}: expected a positive integer, got {value!r}")
    _check_type("seed", r.seed, int, "an integer >= 0")
    if r.seed < 0:
        raise RecipeError(f"seed: expected an integer >= 0, got {r.seed!r}")
    policies = r.policies
    if not isinstance(policies, tuple) or not policies or not all(isinstance(p, str) for p in policies):
        raise RecipeError(f"policies: expected a non-empty tuple of variant names, got {policies!r}")
    if len(set(policies)) != len(policies):
        raise RecipeError(f"policies: expected distinct variant names, got {list(r.policies)!r}")
    _check_type("behaviour", r.behaviour, str, "a string")
    _check_type("description", r.description, str, "a string")
    if r.cost_threshold is not None:
        _check_type("cost_threshold", r.cost_threshold, (int, float), "a number >= 0 or null")
        if not math.isfinite(r.cost_threshold) or r.cost_threshold < 0:
            raise RecipeError(f"cost_threshold: expected a number >= 0 or null, got {r.cost_threshold!r}")
    if not isinstance(r.annotators, tuple) or not r.annotators:
        raise RecipeError("annotators: expected a non-empty tuple of AnnotatorSpec")
    for i, a in enumerate(r.annotators):
        where = f"annotators[{i}]"
        _check_type(where, a, AnnotatorSpec, "an AnnotatorSpec")
        _check_type(f"{where}.name", a.name, str, "a string")
        _check_type(f"{where}.weight", a.weight, (int, float), "a number >= 0")
        if not math.isfinite(a.weight) or a.weight < 0:
            raise RecipeError(f"{where}.weight: expected a number >= 0, got {a.weight!r}")
        if a.teacher.preset not in PRESETS:
            raise RecipeError(f"{where}.teacher.preset: expected one of {list(PRESETS)}, got {a.teacher.preset!r}")
        _check_type(f"{where}.teacher.return_scale", a.teacher.return_scale, (int, float), "a number >= 0")
        if not math.isfinite(a.teacher.return_scale) or a.teacher.return_scale < 0:
            raise RecipeError(f"{where}.teacher.return_scale: expected a number >= 0, got {a.teacher.return_scale!r}")
        _make_oracle(a, where)
    if sum(a.weight for a in r.annotators) <= 0:
        raise RecipeError("annotators: the weights must not all be zero")


def _make_oracle(a: AnnotatorSpec, where: str) -> Oracle:
    if a.oracle.kind not in ORACLE_KINDS:
        raise RecipeError(f"{where}.oracle.kind: expected one of {list(ORACLE_KINDS)}, got {a.oracle.kind!r}")
    cls = ORACLE_KINDS[a.oracle.kind]
    if not isinstance(a.oracle.params, dict):
        raise RecipeError(f"{where}.oracle.params: expected an object, got {a.oracle.params!r}")
    allowed = [f.name for f in dataclasses.fields(cls)]
    unknown = sorted(set(a.oracle.params) - set(allowed))
    if unknown:
        raise RecipeError(f"{where}.oracle.params: unknown field {unknown[0]!r}; allowed: {allowed}")
    try:
        oracle = cls(**a.oracle.params)
        if a.teacher.preset == "oracle":
            return oracle
        return bpref_teacher(a.teacher.preset, oracle, a.teacher.return_scale)
    except (ValueError, TypeError) as err:
        raise RecipeError(f"{where}: {err}") from None


def recipes_dir() -> Path:
    """Folder of the recipes and the pinned manifest.

    ``$RISKY_ENVS_RECIPES`` if set; else the source tree's ``datasets/`` folder (editable installs); else a copy
    shipped inside the package as ``risky_envs/_datasets`` (wheels).
    """
    env = os.environ.get(RECIPES_ENV_VAR)
    if env:
        return Path(env)
    package = Path(__file__).resolve().parents[1]
    source_tree = package.parent / "datasets"
    return source_tree if (source_tree / "recipes").is_dir() else package / "_datasets"


def recipe_path(dataset_id: str, root: Path | None = None) -> Path:
    """``<root>/recipes/<dataset_id>.json``."""
    return (root or recipes_dir()) / "recipes" / f"{dataset_id}.json"


def list_recipes(root: Path | None = None) -> list[str]:
    """Dataset ids that have a recipe, sorted."""
    base = (root or recipes_dir()) / "recipes"
    return sorted(p.relative_to(base).with_suffix("").as_posix() for p in base.rglob("*.json"))


def load_recipe(dataset_id_or_path: str | os.PathLike, root: Path | None = None) -> Recipe:
    """Read and validate the recipe of a dataset id, or a recipe file given by a path ending in ``.json``."""
    by_id = not str(dataset_id_or_path).endswith(".json")
    path = recipe_path(str(dataset_id_or_path), root) if by_id else Path(dataset_id_or_path)
    if not path.exists():
        raise FileNotFoundError(f"no recipe for {str(dataset_id_or_path)!r} (looked for {path})")
    try:
        data = json.loads(path.read_text())
    except json.JSONDecodeError as err:
        raise RecipeError(f"{path}: not valid JSON: {err}") from None
    recipe = Recipe.from_dict(data)
    if by_id and recipe.dataset_id != str(dataset_id_or_path):
        raise RecipeError(f"dataset_id: {recipe.dataset_id!r} does not match the recipe file {path}")
    return recipe


__all__ = ["AnnotatorSpec", "OracleSpec", "Recipe", "RecipeError", "TeacherSpec", "load_recipe"]
