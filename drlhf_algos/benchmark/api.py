"""The run contract: what the harness hands a method, what a method returns, and what the report reads.

A method is any object with ``run(spec: RunSpec, context: RunContext) -> RunOutcome``. It may also have
``config(preset: str)`` returning a frozen dataclass (its whole config for that preset); then ``--override
a.b.c=value`` paths index that tree, the resolved tree is hashed into the run key and stored in ``result.json``,
and ``context.config`` is the resolved tree. This module imports nothing of the harness, so a method reads one
file to learn the contract, and the harness and the methods both import it.
"""

from __future__ import annotations

import hashlib
import json
from collections.abc import Callable, Mapping
from dataclasses import asdict, dataclass, field, replace
from pathlib import Path
from typing import Any, Protocol

from drlhf_algos.config import PRESET_EPISODES, PRESETS, from_plain, to_plain
from drlhf_algos.evaluation import EvaluationResult, StepHook, evaluate

RESULT_FILE = "result.json"
"""A finished run's record inside its folder ``<results>/<run key>/`` (see :mod:`drlhf_algos.benchmark.execute`)."""


def config_hash(payload) -> str:
    """16 hex digits of the sha256 of the canonical JSON of ``payload``: run keys and cache keys."""
    canonical = json.dumps(payload, sort_keys=True, separators=(",", ":"))
    return hashlib.sha256(canonical.encode()).hexdigest()[:16]


def _pairs(value) -> tuple[tuple[str, Any], ...]:
    return tuple(sorted((str(k), v) for k, v in dict(value).items()))


@dataclass(frozen=True)
class RunSpec:
    """One (dataset, method, seed) cell of a benchmark matrix, and the resolved config it runs with."""

    env_id: str
    """Gymnasium id of the env the dataset was recorded in (from its metadata; names the results table)."""
    dataset_id: str
    """Minari dataset id carrying a preference table, e.g. ``"risky/gridworld-layout1-v0"``."""
    method: str
    """A registered method name (``RLHF``, ``D-RLHF``, ...) or a ``module:factory`` path."""
    seed: int
    """Seed of reward learning, offline RL and evaluation."""
    preset: str = "quick"
    """One of :data:`PRESETS`."""
    env_kwargs: tuple[tuple[str, object], ...] = ()
    """Env kwargs the dataset was recorded with, as sorted ``(name, value)`` pairs (JSON-plain values)."""
    overrides: tuple[tuple[str, object], ...] = ()
    """Config overrides as sorted ``(dotted.path, value)`` pairs, as the user typed them."""
    config: Mapping[str, Any] = field(default_factory=dict)
    """The method's resolved config (preset + overrides) as JSON-plain data (:meth:`with_config`); empty until
    resolved. The harness resolves a spec once and afterwards reads the tree back with :meth:`config_tree`."""
    dataset_digest: str = ""
    """Digest of the dataset's content (its files' checksums, :func:`drlhf_algos.preferences.dataset_digest`);
    filled in by the harness, so a dataset rebuilt or relabelled under the same id is a new run. Empty for a
    dataset that is not installed, and in records written before digests were kept."""

    def __post_init__(self):
        if self.preset not in PRESETS:
            raise ValueError(f"preset must be one of {list(PRESETS)}, got {self.preset!r}")
        if isinstance(self.seed, bool) or not isinstance(self.seed, int) or not 0 <= self.seed < 2**32:
            raise ValueError(f"seed must be an integer in [0, 2**32), got {self.seed!r:.40}")
        object.__setattr__(self, "env_kwargs", _pairs(self.env_kwargs))
        object.__setattr__(self, "overrides", _pairs(self.overrides))
        object.__setattr__(self, "config", json.loads(json.dumps(dict(self.config))))

    def to_dict(self) -> dict:
        d = asdict(self)
        d["env_kwargs"], d["overrides"] = dict(self.env_kwargs), dict(self.overrides)
        return d

    @classmethod
    def from_dict(cls, d: Mapping) -> RunSpec:
        d = dict(d)
        d["env_kwargs"] = tuple(d.get("env_kwargs", {}).items())
        d["overrides"] = tuple(d.get("overrides", {}).items())
        return cls(**d)

    def with_config(self, tree) -> RunSpec:
        """This spec carrying the resolved config ``tree`` (a frozen dataclass, or None for a method without one)."""
        return replace(self, config=to_plain(tree) if tree is not None else {})

    def config_tree(self, config_type: type):
        """The resolved config as a tree of ``config_type``: the inverse of :meth:`with_config`."""
        return from_plain(config_type, self.config, path=f"{self.method} config")

    def key(self) -> str:
        """The name of the run's results folder: a hash of everything that decides the result, including the
        resolved config (not the preset's name alone, and not the overrides, which the config already holds) and
        the dataset's content digest (left out when empty, so keys of records without one are what they were)."""
        d = self.to_dict()
        del d["overrides"]
        if not d["dataset_digest"]:
            del d["dataset_digest"]
        return config_hash(d)


@dataclass(frozen=True)
class RunContext:
    """What the harness hands a method besides its spec."""

    workdir: Path
    """A folder private to this run (checkpoints, caches); it survives an interruption, so a method may resume."""
    run_dir: Path
    """The run's results folder (``result.json`` goes here); a method may leave artefacts, e.g. ``policy.pt``."""
    seed: int = 0
    """The spec's seed: the default seed of :meth:`evaluate`."""
    progress: bool = False
    """Whether the method may draw progress bars."""
    cache_dir: Path | None = None
    """A folder shared by the runs of one results folder, for artefacts several runs reuse (reward models)."""
    config: Any = None
    """The method's resolved config (a frozen dataclass), or None for a method without ``config(preset)``."""
    env_factory: Callable[[], Any] | None = None
    """Builds the evaluation env exactly as the dataset was recorded: the env id and kwargs of its metadata,
    observations flattened as :func:`drlhf_algos.preferences.from_minari` flattens them (``Discrete`` one-hot)."""
    eval_episodes: int = PRESET_EPISODES["quick"]
    """Evaluation episodes of the run's preset (:data:`~drlhf_algos.config.PRESET_EPISODES`: 100, micro 4), the
    default of :meth:`evaluate`, so a method evaluates on the budget its preset gives the paper's methods."""

    def make_env(self):
        """A new evaluation env (the caller closes it)."""
        if self.env_factory is None:
            raise RuntimeError("this run has no evaluation env: its dataset records no env")
        return self.env_factory()

    def evaluate(
        self, policy, n_episodes: int | None = None, seed: int | None = None, on_step: StepHook | None = None
    ) -> EvaluationResult:
        """:func:`drlhf_algos.evaluate` on this run's evaluation env (episodes: :attr:`eval_episodes`, seed: the
        spec's, by default)."""
        if self.env_factory is None:
            raise RuntimeError("this run has no evaluation env: its dataset records no env")
        n_episodes = self.eval_episodes if n_episodes is None else n_episodes
        seed = self.seed if seed is None else seed
        return evaluate(policy, self.env_factory, n_episodes=n_episodes, seed=seed, on_step=on_step)


@dataclass(frozen=True)
class LearningCurve:
    """Evaluations during training (Figure 7): one entry per evaluation point."""

    update: list[int]
    """Offline update after which the policy was evaluated."""
    reward_mean: list[float]
    """Mean episodic reward there."""
    violations_mean: list[float]
    """Mean episodic violations there."""
    success_rate: list[float] | None = None
    """Fraction of the episodes reaching the goal there, where the env reports ``info["success"]``."""
    losses: dict[str, list[float]] | None = None
    """The offline update's loss terms and multipliers there (``critic_td_loss``, ``actor_loss``, ...)."""


@dataclass(frozen=True)
class RewardMap:
    """Learned per-step reward per discrete state (Figures 2 and 6)."""

    state: list[int]
    """State index (the position of the one in the one-hot observation)."""
    mean: list[float]
    """Mean of the per-step reward means over the transitions from the state."""
    std: list[float]
    """The model's own spread there, ``sqrt(mean(std^2))``."""
    count: list[int]
    """Transitions from the state in the dataset."""


@dataclass(frozen=True)
class RunExtras:
    """What the report and its figures read from a run besides the per-episode metrics; every part optional."""

    curve: LearningCurve | None = None
    """Learning curve (``curves_*.png``)."""
    trajectories: list[list[list[float]]] | None = None
    """``[x, y]`` points of evaluated episodes, one list per episode (``trajectories_*.png``)."""
    failed_ends: list[list[float]] | None = None
    """``[x, y]`` where each evaluated episode that did not reach the goal ended (where the env reports success)."""
    reward_map: RewardMap | None = None
    """Learned reward per discrete state (``reward_map_*.png``)."""
    geometry: dict | None = None
    """Walls, risky regions, start and goal, as ``task_geometry()`` of the risky envs returns them."""
    stage_seconds: dict[str, float] = field(default_factory=dict)
    """Seconds per stage (e.g. ``reward_model``, ``offline_rl``, ``evaluation``), shown below each table."""
    objective_path: dict | None = None
    """On grids: the path the run's objective prescribes (exact reference) and whether each recorded path followed
    it (:mod:`drlhf_algos.methods.objective_path`); ``drlhf report`` shows "Followed its objective"."""
    other: dict = field(default_factory=dict)
    """Any other JSON-plain values, stored as they are."""

    def to_json(self) -> dict:
        """JSON-plain form, as ``result.json``'s ``extra`` holds it (parts that are None are left out)."""
        out = {k: v for k, v in asdict(self).items() if v is not None and k != "other"}
        return {**self.other, **out}


@dataclass
class RunOutcome:
    """What a method returns: per-episode evaluation metrics plus the extras the report reads."""

    episode_rewards: list[float]
    episode_violations: list[float]
    extras: RunExtras = field(default_factory=RunExtras)
    episode_successes: list[bool] | None = None
    """Per-episode ``info["success"]`` where the env reports it; the report then shows a success rate."""

    @classmethod
    def from_evaluation(cls, result: EvaluationResult, extras: RunExtras | None = None) -> RunOutcome:
        successes = None if result.episode_successes is None else result.episode_successes.tolist()
        return cls(
            result.episode_rewards.tolist(), result.episode_violations.tolist(), extras or RunExtras(), successes
        )


class Method(Protocol):
    """The one thing a method must do (``config(preset)`` is optional, see the module docstring)."""

    def run(self, spec: RunSpec, context: RunContext) -> RunOutcome: ...
