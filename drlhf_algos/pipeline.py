"""The pipeline of every paper method as one library call: fit reward -> relabel -> normalise -> offline dataset ->
learner -> train -> evaluate.

:func:`run_pipeline` runs the stages in that order on preference data with a :class:`MethodConfig`; each stage is
also a public function here that returns what the next needs, so a study that changes one stage (the sigma check
sets the reward std by hand) calls the others as they are. Every stage's seconds land in a :class:`Stopwatch`.
``PaperMethod`` (the harness's methods), the sigma check and the ``results/`` generators run through this module.
:func:`run_population` runs several seeds of one method with their offline learners trained as one population.
"""

from __future__ import annotations

import time
import warnings
from collections.abc import Callable
from contextlib import contextmanager
from dataclasses import dataclass, field, replace
from pathlib import Path
from typing import Any

from drlhf_algos._checked import CorruptFileError
from drlhf_algos.evaluation import EvaluationResult, StepHook, evaluate
from drlhf_algos.offline import (
    CODACConfig,
    CQLConfig,
    FixedRewards,
    GaussianRewards,
    MeanRewards,
    OfflineDataset,
    RewardNormaliser,
    RewardSource,
    TrainConfig,
    learned_policy,
    make_learner,
    normalise_rewards,
    train,
    train_population,
)
from drlhf_algos.offline.config import resolve_device
from drlhf_algos.preferences import PreferenceData
from drlhf_algos.reward import (
    BradleyTerryConfig,
    DistributionalConfig,
    EnsembleConfig,
    OnlineRewardFn,
    RewardLabels,
    fit_reward_model,
    fit_reward_population,
    load_model,
    relabel,
    save_model,
)

__all__ = [
    "EvaluationBudget",
    "MethodConfig",
    "PipelineResult",
    "RewardStage",
    "Stopwatch",
    "acting_policy",
    "build_learner",
    "evaluate_policy",
    "fit_reward",
    "fit_rewards",
    "normalise",
    "offline_dataset",
    "relabel_rewards",
    "run_pipeline",
    "run_population",
    "train_learner",
    "true_rewards",
]


@dataclass(frozen=True)
class EvaluationBudget:
    """How a paper method is evaluated."""

    episodes: int = 100
    """Evaluation episodes after training (the paper: 100)."""
    curve_points: int = 10
    """Evaluations during training for the learning curve (Figure 7), evenly spaced; 0 for none."""
    curve_episodes: int = 20
    """Episodes per learning-curve evaluation."""
    trajectories: int = 10
    """Evaluation episodes whose (x, y) path is kept for the trajectory figures: the first ones evaluated."""

    def __post_init__(self):  # checked where an override sets them, before any training
        for name, low in (("episodes", 1), ("curve_points", 0), ("curve_episodes", 1), ("trajectories", 0)):
            value = getattr(self, name)
            if isinstance(value, bool) or not isinstance(value, int) or value < low:
                raise ValueError(f"evaluation.{name} must be an integer >= {low}, got {value!r}")


@dataclass(frozen=True)
class MethodConfig:
    """Everything a paper method's run depends on besides its data and seed."""

    reward: BradleyTerryConfig | EnsembleConfig | DistributionalConfig | None
    """Reward model; its type picks the learner (:func:`drlhf_algos.reward.fit_reward_model`). None: the dataset's
    true rewards (the Oracle methods, an upper bound that reads privileged signals)."""
    offline: CQLConfig | CODACConfig
    """Offline learner: CQL, or CODAC with its actor objective (``offline.objective``)."""
    train: TrainConfig
    """Offline updates, batch size, checkpoint interval."""
    evaluation: EvaluationBudget
    """Evaluation episodes, learning curve, recorded paths."""
    sample_rewards: bool = False
    """Fresh per-step reward draws N(mean, std) in every batch (D-RLHF) instead of the model's mean."""


@dataclass
class Stopwatch:
    """Seconds per named stage, in the order the stages ran (a stage timed twice adds up)."""

    seconds: dict[str, float] = field(default_factory=dict)

    @contextmanager
    def stage(self, name: str):
        start = time.perf_counter()
        try:
            yield
        finally:
            self.seconds[name] = self.seconds.get(name, 0.0) + time.perf_counter() - start


def _timed(watch: Stopwatch | None, name: str):
    return (watch or Stopwatch()).stage(name)


def fit_reward(data: PreferenceData, config, seed: int, cache: Path | None = None, progress: bool = False, watch=None):
    """The reward model of ``config`` fitted on ``data``. With ``cache`` (a ``.pt`` path) a model stored there is
    loaded instead, and a new fit is stored there first and read back, so a fit and a later cache hit predict
    identically; a cached file that fails its checksum is refused with a warning and fitted again."""
    with _timed(watch, "fit_reward"):
        if cache is None:
            return fit_reward_model(data, config, seed=seed, progress=progress)
        model = _cached(cache)
        if model is not None:
            return model
        save_model(fit_reward_model(data, config, seed=seed, progress=progress), cache)
        return load_model(cache)


def _cached(cache: Path | None):
    if cache is None or not cache.exists():
        return None
    try:
        return load_model(cache)
    except CorruptFileError as err:
        warnings.warn(f"{err}; fitting the reward model again", stacklevel=3)
        return None


def fit_rewards(data: PreferenceData, config, seeds: list[int], caches: list[Path | None], watches: list[Stopwatch]):
    """:func:`fit_reward` for each of ``seeds`` (one cache and stopwatch per seed), the seeds not already cached
    fitted as one population (:func:`~drlhf_algos.reward.population.fit_reward_population`); its seconds are split
    evenly over them."""
    models = []
    for cache, watch in zip(caches, watches, strict=True):
        with _timed(watch, "fit_reward"):
            models.append(_cached(cache))
    todo = [s for s, model in enumerate(models) if model is None]
    start = time.perf_counter()
    fitted = fit_reward_population(data, config, [seeds[s] for s in todo]) if todo else []
    for s, model in zip(todo, fitted, strict=True):
        if caches[s] is not None:
            save_model(model, caches[s])
            model = load_model(caches[s])
        models[s] = model
    share = (time.perf_counter() - start) / max(len(todo), 1)
    for s in todo:
        watches[s].seconds["fit_reward"] = watches[s].seconds.get("fit_reward", 0.0) + share
    return models


def relabel_rewards(model, data: PreferenceData, watch: Stopwatch | None = None) -> RewardLabels:
    """Per-transition reward mean and std of ``model`` over ``data``, in flat order."""
    with _timed(watch, "relabel"):
        return relabel(model, data)


@dataclass(frozen=True)
class RewardStage:
    """What the offline learner trains on: the reward source and how the learned rewards were normalised."""

    source: RewardSource
    model: Any = None
    """The learned reward model, or None for the dataset's true rewards."""
    labels: RewardLabels | None = None
    normaliser: RewardNormaliser | None = None


def normalise(labels: RewardLabels, config: MethodConfig, model=None, watch: Stopwatch | None = None) -> RewardStage:
    """The reward source of ``config`` (mean rewards, or fresh Gaussian draws with ``sample_rewards``) normalised
    as ``config.offline.reward_normalisation`` says."""
    with _timed(watch, "normalise"):
        source = (GaussianRewards if config.sample_rewards else MeanRewards)(labels.mean, labels.std)
        source, normaliser = normalise_rewards(source, config.offline.reward_normalisation)
    return RewardStage(source, model, labels, normaliser)


def true_rewards(data: PreferenceData) -> RewardStage:
    """The dataset's true per-step rewards as they are (the Oracle methods: ``config.reward`` is None)."""
    if data.privileged is None or data.privileged.rewards is None:
        raise ValueError("a method without a reward model trains on the true rewards, which the dataset lacks")
    return RewardStage(FixedRewards(data.privileged.rewards))


def offline_dataset(data: PreferenceData, watch: Stopwatch | None = None) -> OfflineDataset:
    """The transitions of ``data`` in flat order, the order the reward stages label them in."""
    with _timed(watch, "dataset"):
        return OfflineDataset(
            data.observations, data.actions, data.next_observations(), data.terminations, data.truncations
        )


def build_learner(config, dataset: OfflineDataset, source, seed, action_space=None, watch=None, device: str = "cpu"):
    """The offline learner of ``config`` (CQL or CODAC) on ``device`` (a ``train.device`` setting);
    ``action_space`` bounds continuous actions. A list of seeds (and one source per seed) gives a population."""
    bounds = {} if action_space is None else {"action_low": action_space.low, "action_high": action_space.high}
    with _timed(watch, "learner"):
        return make_learner(config, dataset, source, seed=seed, device=resolve_device(device), **bounds)


def train_learner(learner, dataset, source, schedule: TrainConfig, seed: int, run_dir=None, on_update=None, watch=None):
    """``schedule.n_updates`` updates (resuming from ``run_dir``'s checkpoint where there is one)."""
    with _timed(watch, "train"):
        return train(learner, dataset, source, schedule, seed, run_dir=run_dir, on_update=on_update)


def acting_policy(learner, rewards: RewardStage, num_actions: int | None, offline_config):
    """The learner's acting policy now; a static-CVaR policy moves its threshold by the learned rewards, mapped as
    the rewards its critic was trained on."""
    if getattr(offline_config, "objective", None) != "static_cvar" or rewards.model is None:
        return learned_policy(learner)
    return learned_policy(learner, reward_fn=OnlineRewardFn(rewards.model, num_actions, rewards.normaliser))


def evaluate_policy(policy, env_factory, episodes: int, seed: int, on_step=None, watch=None) -> EvaluationResult:
    """:func:`drlhf_algos.evaluate` of ``policy`` over ``episodes`` seeded episodes of ``env_factory()``."""
    with _timed(watch, "evaluate"):
        return evaluate(policy, env_factory, n_episodes=episodes, seed=seed, on_step=on_step)


@dataclass
class PipelineResult:
    """What :func:`run_pipeline` returns: every stage's product and its seconds."""

    rewards: RewardStage
    dataset: OfflineDataset
    learner: Any
    policy: Any
    evaluation: EvaluationResult
    seconds: dict[str, float]


def run_pipeline(
    data: PreferenceData,
    config: MethodConfig,
    seed: int,
    env_factory: Callable[[], Any],
    *,
    reward_cache: Path | None = None,
    run_dir: Path | None = None,
    curve: Callable[[Callable[[], Any]], Callable[[int, dict], None]] | None = None,
    on_step: StepHook | None = None,
    action_space=None,
    progress: bool = False,
) -> PipelineResult:
    """Every stage on ``data`` with ``config`` and ``seed``; evaluation on ``env_factory()``.

    ``reward_cache``: where the reward model is stored and reused (:func:`fit_reward`). ``run_dir``: the offline
    checkpoints, so an interrupted run resumes. ``curve``: given the acting-policy factory, returns the
    ``on_update(step, metrics)`` hook of training (the harness's learning curve). ``on_step``: evaluation's hook.
    ``action_space``: the continuous actions' bounds (default: read from one ``env_factory()`` env).
    """
    watch = Stopwatch()
    if config.reward is None:
        rewards = true_rewards(data)
    else:
        model = fit_reward(data, config.reward, seed, reward_cache, progress, watch)
        rewards = normalise(relabel_rewards(model, data, watch), config, model, watch)
    dataset = offline_dataset(data, watch)
    action_space = _action_space(data, env_factory, action_space)
    learner = build_learner(config.offline, dataset, rewards.source, seed, action_space, watch, config.train.device)

    def acting():
        return acting_policy(learner, rewards, data.num_actions, config.offline)

    schedule = replace(config.train, progress=progress)
    on_update = None if curve is None else curve(acting)
    train_learner(learner, dataset, rewards.source, schedule, seed, run_dir, on_update, watch)
    policy = acting()
    result = evaluate_policy(policy, env_factory, config.evaluation.episodes, seed, on_step, watch)
    return PipelineResult(rewards, dataset, learner, policy, result, watch.seconds)


def _action_space(data: PreferenceData, env_factory, action_space):
    if data.num_actions is not None:
        return None
    if action_space is None:
        env = env_factory()
        action_space = env.action_space
        env.close()
    return action_space


def run_population(
    data: PreferenceData,
    config: MethodConfig,
    seeds: list[int],
    env_factory: Callable[[], Any],
    *,
    reward_caches: list[Path | None] | None = None,
    run_dirs: list[Path] | None = None,
    curves: list[Callable] | None = None,
    on_steps: list[StepHook | None] | None = None,
    action_space=None,
    progress: bool = False,
) -> list[PipelineResult]:
    """:func:`run_pipeline` for each of ``seeds`` (the per-seed arguments are lists, one entry per seed), with the
    seeds' reward models (:func:`fit_rewards`) and offline learners (``train_population``) each trained as one
    population: each seed's reward model, learner initialisation, batches, random draws, evaluation and checkpoints
    are those of its lone run, and its numbers equal the lone run's up to float rounding. The populations' seconds
    are split evenly over the seeds' stopwatches."""
    n = len(seeds)
    reward_caches = reward_caches or [None] * n
    watches = [Stopwatch() for _ in seeds]
    if config.reward is None:
        stages = [true_rewards(data) for _ in seeds]
    else:
        models = fit_rewards(data, config.reward, list(seeds), reward_caches, watches)
        stages = [
            normalise(relabel_rewards(model, data, watch), config, model, watch)
            for model, watch in zip(models, watches, strict=True)
        ]
    shared = Stopwatch()
    dataset = offline_dataset(data, shared)
    action_space = _action_space(data, env_factory, action_space)
    sources = [stage.source for stage in stages]
    population = build_learner(config.offline, dataset, sources, list(seeds), action_space, shared, config.train.device)

    def acting(s: int):
        return lambda: acting_policy(population.member(s), stages[s], data.num_actions, config.offline)

    hooks = [None if curves is None else curves[s](acting(s)) for s in range(n)]

    def on_update(step: int, metrics: dict[str, list[float]]) -> None:
        for s, hook in enumerate(hooks):
            if hook is not None:
                hook(step, {name: values[s] for name, values in metrics.items()})

    schedule = replace(config.train, progress=progress)
    with shared.stage("train"):
        train_population(population, dataset, sources, schedule, run_dirs, on_update)
    results = []
    for s, (seed, watch) in enumerate(zip(seeds, watches, strict=True)):
        for name, seconds in shared.seconds.items():
            watch.seconds[name] = watch.seconds.get(name, 0.0) + seconds / n
        policy = acting(s)()
        hook = None if on_steps is None else on_steps[s]
        result = evaluate_policy(policy, env_factory, config.evaluation.episodes, seed, hook, watch)
        results.append(PipelineResult(stages[s], dataset, population.member(s), policy, result, watch.seconds))
    return results
