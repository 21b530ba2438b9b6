"""A paper method = a reward learner + an offline learner + how the learner uses the learned rewards.

Every method consumes only the generic preference interface (:func:`drlhf_algos.preferences.from_minari`) and
the env id for evaluation, so a third-party method gets exactly the same data, seeds and evaluation.
"""

from __future__ import annotations

import dataclasses
import functools
import hashlib
import json
import time
from dataclasses import dataclass
from pathlib import Path

import numpy as np
import torch

from drlhf_algos.benchmark.execute import RunContext, RunOutcome, write_json_atomic
from drlhf_algos.benchmark.spec import RunSpec
from drlhf_algos.evaluation import evaluate
from drlhf_algos.methods.budgets import budget_for, offline_config_for, reward_config_for
from drlhf_algos.methods.rollouts import OnlineRewardFn, ResettingPolicy, make_env, record_paths, reward_map
from drlhf_algos.methods.rollouts import task_geometry as env_geometry
from drlhf_algos.offline import GaussianRewards, MeanRewards, OfflineDataset, learned_policy, make_learner, train
from drlhf_algos.preferences import PreferenceData, from_minari
from drlhf_algos.reward import fit_reward_model, load_model, relabel, save_model


@dataclass(frozen=True)
class PaperMethod:
    """One of the paper's methods (see :data:`drlhf_algos.methods.PAPER_METHODS`)."""

    reward_method: str
    """Reward learner, a name of :data:`drlhf_algos.reward.REWARD_METHODS`."""
    learner: str
    """Offline learner: ``"cql"`` or ``"codac"``."""
    objective: str | None = None
    """CODAC actor objective: ``"expectation"``, ``"cvar"`` or ``"static_cvar"``; None for CQL."""
    sample_rewards: bool = False
    """Fresh per-step reward samples N(mean, std) in every batch (D-RLHF) instead of the mean."""
    reward_overrides: tuple[tuple[str, object], ...] = ()
    """Fixed changes to the reward config, e.g. E-RLHF's ``std_coefficient``."""

    def run(self, spec: RunSpec, context: RunContext) -> RunOutcome:
        overrides = {**{f"reward.{k}": v for k, v in self.reward_overrides}, **dict(spec.overrides)}
        budget, env_kwargs = budget_for(spec.preset, overrides), dict(spec.env_kwargs)
        stages: dict[str, float] = {}
        clock = time.perf_counter()
        data = from_minari(spec.dataset_id)
        model = self._reward_model(data, spec, overrides, context)
        labels = relabel(model, data)
        stages["reward_model"] = time.perf_counter() - clock

        clock = time.perf_counter()
        dataset = OfflineDataset(
            data.observations, data.actions, data.next_observations(), data.terminations, data.truncations
        )
        source = (GaussianRewards if self.sample_rewards else MeanRewards)(labels.mean, labels.std)
        env = make_env(spec.env_id, env_kwargs)
        space, geometry = env.action_space, env_geometry(env)
        env.close()
        bounds = {} if data.num_actions is not None else {"action_low": space.low, "action_high": space.high}
        config = offline_config_for(self.learner, self.objective, spec.preset, overrides)
        learner = make_learner(config, dataset, source, seed=spec.seed, **bounds)
        acting = functools.partial(self._policy, learner, model, data.num_actions)
        evaluator = functools.partial(evaluate, env_id_or_factory=functools.partial(make_env, spec.env_id, env_kwargs))
        curve = _Curve(context.workdir / "curve.json", budget, acting, evaluator, spec.seed)
        schedule = dataclasses.replace(budget.train, progress=context.progress)
        train(learner, dataset, source, schedule, spec.seed, run_dir=context.workdir / "offline", on_update=curve)
        stages["offline_rl"] = time.perf_counter() - clock

        clock = time.perf_counter()
        result = evaluator(acting(), n_episodes=budget.eval_episodes, seed=spec.seed)
        paths = record_paths(acting(), spec.env_id, env_kwargs, budget.trajectories, spec.seed)
        stages["evaluation"] = time.perf_counter() - clock
        extra = {"curve": curve.points, "trajectories": paths, "stage_seconds": stages, "geometry": geometry}
        extra["reward_map"] = reward_map(data, labels.mean, labels.std)
        return RunOutcome(result.episode_rewards.tolist(), result.episode_violations.tolist(), extra)

    def _reward_model(self, data: PreferenceData, spec: RunSpec, overrides: dict, context: RunContext):
        """Fit the reward model, or load it from the cache shared by methods with the same reward config."""
        config = reward_config_for(self.reward_method, spec.preset, overrides)
        key = json.dumps([self.reward_method, spec.dataset_id, spec.seed, repr(config)], sort_keys=True)
        cache = Path(context.cache_dir or context.workdir) / "reward_models"
        path = cache / f"{hashlib.sha256(key.encode()).hexdigest()[:16]}.pt"
        if path.exists():
            return load_model(path)
        model = fit_reward_model(self.reward_method, data, config, seed=spec.seed, progress=context.progress)
        cache.mkdir(parents=True, exist_ok=True)
        save_model(model, path)
        return load_model(path)  # identical predictions to a later cache hit (eval mode, same weights)

    def _policy(self, learner, model, num_actions: int | None):
        """The acting policy now; static CVaR moves its threshold by the learned rewards it was trained on."""
        if self.objective != "static_cvar":
            return learned_policy(learner)
        reward_fn = OnlineRewardFn(model, num_actions)
        return ResettingPolicy(learned_policy(learner, reward_fn=reward_fn), reward_fn)


class _Curve:
    """Learning-curve evaluations at evenly spaced updates, kept in ``path`` so a resumed run keeps them."""

    def __init__(self, path: Path, budget, acting, evaluator, seed: int):
        self.path, self.acting, self.evaluator, self.seed = path, acting, evaluator, seed
        self.episodes, n = budget.curve_episodes, budget.train.n_updates
        self.at = {round(n * (i + 1) / budget.curve_points) for i in range(budget.curve_points)}
        empty = {"update": [], "reward_mean": [], "violations_mean": []}
        self.points = json.loads(path.read_text()) if path.exists() else empty

    def __call__(self, step: int, metrics: dict) -> None:
        if step not in self.at or step in self.points["update"]:
            return
        rng = torch.get_rng_state()  # evaluation reseeds torch per episode; training must not notice
        result = self.evaluator(self.acting(), n_episodes=self.episodes, seed=self.seed + 1)
        torch.set_rng_state(rng)
        self.points["update"].append(step)
        self.points["reward_mean"].append(float(np.mean(result.episode_rewards)))
        self.points["violations_mean"].append(float(np.mean(result.episode_violations)))
        write_json_atomic(self.path, self.points)


__all__ = ["PaperMethod"]
