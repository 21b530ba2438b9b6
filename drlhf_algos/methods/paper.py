"""A paper method = a reward learner + an offline learner + how the learner uses the learned rewards.

Every method consumes only the generic preference interface (:func:`drlhf_algos.preferences.from_minari`) and the
evaluation env of the run context, so a third-party method gets exactly the same data, seeds and evaluation.
"""

from __future__ import annotations

import dataclasses
import functools
import json
import shutil
import time
from pathlib import Path

import numpy as np
import torch

from drlhf_algos._atomic import write_json_atomic
from drlhf_algos.benchmark.api import LearningCurve, RunContext, RunExtras, RunOutcome, RunSpec, config_hash
from drlhf_algos.benchmark.config_tree import to_plain
from drlhf_algos.methods.objective_path import objective_path, training_rewards
from drlhf_algos.methods.presets import MethodConfig, method_config
from drlhf_algos.methods.rollouts import OnlineRewardFn, PathRecorder, reward_map, task_geometry
from drlhf_algos.offline import (
    FixedRewards,
    GaussianRewards,
    MeanRewards,
    OfflineDataset,
    learned_policy,
    make_learner,
    normalise_rewards,
    train,
)
from drlhf_algos.preferences import PreferenceData, from_minari
from drlhf_algos.reward import fit_reward_model, load_model, relabel, save_model

POLICY_FILE, REWARD_MODEL_FILE = "policy.pt", "reward_model.pt"


def reward_model_key(dataset_id: str, seed: int, config) -> str:
    """Cache key of a reward model: the run keys' hash over the dataset, the seed and the resolved reward config."""
    return config_hash({"dataset_id": dataset_id, "seed": seed, "reward": to_plain(config)})


@dataclasses.dataclass(frozen=True)
class PaperMethod:
    """One of the paper's methods by name (see :mod:`drlhf_algos.methods`); its config tree is
    :func:`~drlhf_algos.methods.presets.method_config`."""

    name: str

    def config(self, preset: str) -> MethodConfig:
        return method_config(self.name, preset)

    def run(self, spec: RunSpec, context: RunContext) -> RunOutcome:
        config: MethodConfig = context.config
        stages: dict[str, float] = {}
        clock = time.perf_counter()
        data = from_minari(spec.dataset_id)
        model, source, normaliser, labels = self._rewards(data, spec, config, context)
        stages["reward_model"] = time.perf_counter() - clock

        clock = time.perf_counter()
        dataset = OfflineDataset(
            data.observations, data.actions, data.next_observations(), data.terminations, data.truncations
        )
        env = context.make_env()
        space, geometry = env.action_space, task_geometry(env)
        env.close()
        bounds = {} if data.num_actions is not None else {"action_low": space.low, "action_high": space.high}
        learner = make_learner(config.offline, dataset, source, seed=spec.seed, **bounds)
        acting = functools.partial(self._policy, learner, model, data.num_actions, config, normaliser)
        curve = _Curve(context.workdir / "curve.json", config, acting, context, spec.seed)
        schedule = dataclasses.replace(config.train, progress=context.progress)
        train(learner, dataset, source, schedule, spec.seed, run_dir=context.workdir / "offline", on_update=curve)
        stages["offline_rl"] = time.perf_counter() - clock

        clock = time.perf_counter()
        paths = PathRecorder(config.evaluation.trajectories, geometry)
        policy = acting()
        result = context.evaluate(policy, n_episodes=config.evaluation.episodes, on_step=paths)
        stages["evaluation"] = time.perf_counter() - clock
        policy.save(context.run_dir / POLICY_FILE)
        extras = RunExtras(
            curve=LearningCurve(**curve.points),
            trajectories=paths.paths,
            reward_map=None if labels is None else reward_map(data, labels.mean, labels.std),
            geometry=geometry,
            stage_seconds=stages,
            objective_path=objective_path(
                dataset, *training_rewards(config, data, labels, normaliser), config.offline, paths.paths, geometry
            ),
            other={} if normaliser is None else {"reward_normalisation": normaliser.record()},
        )
        return RunOutcome.from_evaluation(result, extras)

    def _rewards(self, data: PreferenceData, spec: RunSpec, config: MethodConfig, context: RunContext):
        """(model, reward source, normaliser, relabelled rewards): the learned reward, normalised as the config
        says; or, for the Oracle methods (no reward config), the dataset's true rewards as they are."""
        if config.reward is None:
            if data.privileged is None or data.privileged.rewards is None:
                raise ValueError(f"{self.name} needs the dataset's true rewards; {spec.dataset_id} records none")
            return None, FixedRewards(data.privileged.rewards), None, None
        model = self._reward_model(data, spec, config, context)
        labels = relabel(model, data)
        source = (GaussianRewards if config.sample_rewards else MeanRewards)(labels.mean, labels.std)
        source, normaliser = normalise_rewards(source, config.offline.reward_normalisation)
        return model, source, normaliser, labels

    def _reward_model(self, data: PreferenceData, spec: RunSpec, config: MethodConfig, context: RunContext):
        """Fit the reward model, or load it from the cache shared by the runs with the same reward config; a copy
        goes next to the run's policy."""
        cache = Path(context.cache_dir or context.workdir) / "reward_models"
        path = cache / f"{reward_model_key(spec.dataset_id, spec.seed, config.reward)}.pt"
        if not path.exists():
            save_model(fit_reward_model(data, config.reward, seed=spec.seed, progress=context.progress), path)
        context.run_dir.mkdir(parents=True, exist_ok=True)
        shutil.copyfile(path, context.run_dir / REWARD_MODEL_FILE)
        return load_model(path)  # identical predictions to a later cache hit (eval mode, same weights)

    def _policy(self, learner, model, num_actions: int | None, config: MethodConfig, normaliser):
        """The acting policy now; static CVaR moves its threshold by the (normalised) learned rewards it was
        trained on."""
        if getattr(config.offline, "objective", None) != "static_cvar" or model is None:
            return learned_policy(learner)
        return learned_policy(learner, reward_fn=OnlineRewardFn(model, num_actions, normaliser))


class _Curve:
    """Learning-curve evaluations at evenly spaced updates, kept in ``path`` so a resumed run keeps them."""

    def __init__(self, path: Path, config: MethodConfig, acting, context: RunContext, seed: int):
        self.path, self.acting, self.context, self.seed = path, acting, context, seed
        budget, n = config.evaluation, config.train.n_updates
        self.episodes = budget.curve_episodes
        self.at = {round(n * (i + 1) / budget.curve_points) for i in range(budget.curve_points)}
        empty = {"update": [], "reward_mean": [], "violations_mean": []}
        self.points = json.loads(path.read_text()) if path.exists() else empty

    def __call__(self, step: int, metrics: dict) -> None:
        if step not in self.at or step in self.points["update"]:
            return
        rng = torch.get_rng_state()  # evaluation reseeds torch per episode; training must not notice
        result = self.context.evaluate(self.acting(), n_episodes=self.episodes, seed=self.seed + 1)
        torch.set_rng_state(rng)
        self.points["update"].append(step)
        self.points["reward_mean"].append(float(np.mean(result.episode_rewards)))
        self.points["violations_mean"].append(float(np.mean(result.episode_violations)))
        write_json_atomic(self.path, self.points)


__all__ = ["POLICY_FILE", "REWARD_MODEL_FILE", "PaperMethod", "reward_model_key"]
