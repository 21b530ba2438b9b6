"""A paper method = a reward learner + an offline learner + how the learner uses the learned rewards.

Every method consumes only the generic preference interface (:func:`drlhf_algos.preferences.from_minari`) and the
evaluation env of the run context, so a third-party method gets exactly the same data, seeds and evaluation.
"""

from __future__ import annotations

import dataclasses
import json
import shutil
from pathlib import Path

import numpy as np
import torch

from drlhf_algos._atomic import write_json_atomic
from drlhf_algos.benchmark.api import LearningCurve, RunContext, RunExtras, RunOutcome, RunSpec, config_hash
from drlhf_algos.config import to_plain
from drlhf_algos.methods.objective_path import objective_path, training_rewards
from drlhf_algos.methods.presets import method_config
from drlhf_algos.methods.rollouts import PathRecorder, reward_map, task_geometry
from drlhf_algos.pipeline import MethodConfig, run_pipeline, run_population
from drlhf_algos.preferences import from_minari

POLICY_FILE, REWARD_MODEL_FILE = "policy.pt", "reward_model.pt"


def reward_model_key(dataset_id: str, seed: int, config, dataset_digest: str = "") -> str:
    """Cache key of a reward model: the run keys' hash over the dataset (id and content digest), the seed and the
    resolved reward config."""
    payload = {"dataset_id": dataset_id, "seed": seed, "reward": to_plain(config)}
    return config_hash({**payload, "dataset_digest": dataset_digest} if dataset_digest else payload)


@dataclasses.dataclass(frozen=True)
class PaperMethod:
    """One of the paper's methods by name (see :mod:`drlhf_algos.methods`); its config tree is
    :func:`~drlhf_algos.methods.presets.method_config`."""

    name: str

    def config(self, preset: str) -> MethodConfig:
        return method_config(self.name, preset)

    def run(self, spec: RunSpec, context: RunContext) -> RunOutcome:
        return self.run_population([spec], [context])[0]

    def run_population(self, specs: list[RunSpec], contexts: list[RunContext]) -> list[RunOutcome]:
        """Several seeds of one (dataset, config) at once, their offline learners trained as one population
        (:func:`~drlhf_algos.pipeline.run_population`); one spec runs alone (:func:`run_pipeline`). Each seed's
        outcome and artefacts are those of its lone run, up to float rounding."""
        spec, context, config = specs[0], contexts[0], contexts[0].config
        data = from_minari(spec.dataset_id)
        if config.reward is None and (data.privileged is None or data.privileged.rewards is None):
            raise ValueError(f"{self.name} needs the dataset's true rewards; {spec.dataset_id} records none")
        env = context.make_env()
        space, geometry = env.action_space, task_geometry(env)
        env.close()
        pairs = list(zip(specs, contexts, strict=True))
        caches = [None if config.reward is None else self._reward_cache(s, config, c) for s, c in pairs]
        paths = [PathRecorder(config.evaluation.trajectories, geometry) for _ in specs]
        curves = [_Curve(c.workdir / "curve.json", config, c, s.seed) for s, c in pairs]
        common = dict(action_space=space, progress=context.progress)
        if len(specs) == 1:
            done = [
                run_pipeline(
                    data,
                    config,
                    spec.seed,
                    context.make_env,
                    reward_cache=caches[0],
                    run_dir=context.workdir / "offline",
                    curve=curves[0].bind,
                    on_step=paths[0],
                    **common,
                )
            ]
        else:
            done = run_population(
                data,
                config,
                [s.seed for s in specs],
                context.make_env,
                reward_caches=caches,
                run_dirs=[c.workdir / "offline" for c in contexts],
                curves=[c.bind for c in curves],
                on_steps=paths,
                **common,
            )
        parts = zip(done, caches, paths, curves, contexts, strict=True)
        return [self._outcome(data, geometry, *part) for part in parts]

    def _outcome(self, data, geometry, done, cache, paths, curve, context: RunContext) -> RunOutcome:
        config: MethodConfig = context.config
        if cache is not None:
            shutil.copyfile(cache, context.run_dir / REWARD_MODEL_FILE)
        done.policy.save(context.run_dir / POLICY_FILE)
        rewards = done.rewards
        extras = RunExtras(
            curve=LearningCurve(**curve.points),
            trajectories=paths.paths,
            failed_ends=paths.failed_ends(done.evaluation.episode_successes),
            reward_map=None if rewards.labels is None else reward_map(data, rewards.labels.mean, rewards.labels.std),
            geometry=geometry,
            stage_seconds=report_stages(done.seconds),
            objective_path=objective_path(
                done.dataset,
                *training_rewards(config, data, rewards.labels, rewards.normaliser),
                config.offline,
                paths.paths,
                geometry,
            ),
            other={} if rewards.normaliser is None else {"reward_normalisation": rewards.normaliser.record()},
        )
        return RunOutcome.from_evaluation(done.evaluation, extras)

    def _reward_cache(self, spec: RunSpec, config: MethodConfig, context: RunContext) -> Path:
        """Where the reward model of this run's reward config is cached, shared by the runs with the same one."""
        context.run_dir.mkdir(parents=True, exist_ok=True)
        cache = Path(context.cache_dir or context.workdir) / "reward_models"
        return cache / f"{reward_model_key(spec.dataset_id, spec.seed, config.reward, spec.dataset_digest)}.pt"


REPORT_STAGES = {"reward_model": ("fit_reward", "relabel", "normalise"), "offline_rl": ("dataset", "learner", "train")}
REPORT_STAGES["evaluation"] = ("evaluate",)


def report_stages(seconds: dict[str, float]) -> dict[str, float]:
    """The pipeline's stage seconds summed into the report's three columns (a column none of whose stages ran, such
    as an Oracle's reward model, is left out)."""
    groups = {name: [seconds[s] for s in stages if s in seconds] for name, stages in REPORT_STAGES.items()}
    return {name: sum(values) for name, values in groups.items() if values}


class _Curve:
    """Learning-curve evaluations at evenly spaced updates, kept in ``path`` so a resumed run keeps them."""

    def __init__(self, path: Path, config: MethodConfig, context: RunContext, seed: int):
        self.path, self.acting, self.context, self.seed = path, None, context, seed
        budget, n = config.evaluation, config.train.n_updates
        self.episodes = budget.curve_episodes
        self.at = {round(n * (i + 1) / budget.curve_points) for i in range(budget.curve_points)}
        empty = {"update": [], "reward_mean": [], "violations_mean": []}
        self.points = json.loads(path.read_text()) if path.exists() else empty

    def bind(self, acting) -> _Curve:
        """This curve evaluating the policies ``acting()`` returns: the pipeline's ``on_update`` hook."""
        self.acting = acting
        return self

    def __call__(self, step: int, metrics: dict) -> None:
        if step not in self.at or step in self.points["update"]:
            return
        rng = torch.get_rng_state()  # evaluation reseeds torch per episode; training must not notice
        result = self.context.evaluate(self.acting(), n_episodes=self.episodes, seed=self.seed + 1)
        torch.set_rng_state(rng)
        self.points["update"].append(step)
        self.points["reward_mean"].append(float(np.mean(result.episode_rewards)))
        self.points["violations_mean"].append(float(np.mean(result.episode_violations)))
        earlier = len(self.points["update"]) - 1  # optional series are kept where every earlier point has them
        successes = result.episode_successes
        if successes is not None and len(self.points.get("success_rate", [])) == earlier:
            self.points.setdefault("success_rate", []).append(float(np.mean(successes)))
        losses = self.points.setdefault("losses", {}) if earlier == 0 or "losses" in self.points else {}
        for name, value in metrics.items():
            if len(losses.get(name, [])) == earlier:
                losses.setdefault(name, []).append(float(value))
        write_json_atomic(self.path, self.points)


__all__ = ["POLICY_FILE", "REWARD_MODEL_FILE", "PaperMethod", "reward_model_key"]
