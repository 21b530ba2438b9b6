"""The paper preset's cost on this machine, estimated from measured per-step costs on the real datasets.

For each env of the suite (the datasets must be installed: ``drlhf bench`` or ``risky-envs datasets build`` does it)
this measures, with one torch thread and the ``paper`` configs:

- reward learning: seconds per optimiser step of the Bradley-Terry transformer, the 5-member ensemble, the Beta
  prior and the distributional model (the slope between a short and a longer fit, so set-up cancels), plus one
  MAP refinement round of the distributional model (amortised over ``refine_every`` steps) and relabelling;
- offline RL: seconds per update of CQL, CODAC with a CVaR actor and CODAC with static CVaR, after warm-up;
- evaluation: seconds per env step with each kind of acting policy (static CVaR runs the reward model every step),
  times the paper's episodes (100 final + 10 curve points x 20) of the dataset's mean episode length.

It prints hours per run for each of the seven methods, counting each reward model once per (env, seed) as the
harness's cache does, and the paper matrix's total on this machine with ``--workers`` parallel runs.

    python bench/paper_preset_cost.py [--envs RiskyGridworld-v0 ...] [--workers 2] [--seeds 4]
"""

from __future__ import annotations

import argparse
import dataclasses
import time

import numpy as np
import torch

from drlhf_algos.benchmark.registry import PAPER_METHODS
from drlhf_algos.benchmark.suite import suite_entry
from drlhf_algos.dataset_env import dataset_env
from drlhf_algos.methods import OnlineRewardFn, method_config
from drlhf_algos.offline import MeanRewards, learned_policy, make_learner
from drlhf_algos.pipeline import offline_dataset
from drlhf_algos.preferences import from_minari
from drlhf_algos.reward import fit_beta_prior, fit_reward_model, relabel
from drlhf_algos.reward.beta_prior import prior_concentrations
from drlhf_algos.reward.distributional import fit_distributional, refined_returns, sampled_returns

SHORT, LONG = 4, 16  # optimiser steps of the two fits whose difference gives the per-step cost


def _seconds(fn) -> float:
    start = time.perf_counter()
    fn()
    return time.perf_counter() - start


def _per_step(fit, config) -> float:
    """Seconds per optimiser step: (t(LONG steps) - t(SHORT steps)) / (LONG - SHORT), after a warm-up fit (the
    first fit of a process pays one-off costs that would otherwise land on the short fit)."""
    fit(dataclasses.replace(config, steps=SHORT))
    short = _seconds(lambda: fit(dataclasses.replace(config, steps=SHORT)))
    long = _seconds(lambda: fit(dataclasses.replace(config, steps=LONG)))
    return max(long - short, 0.0) / (LONG - SHORT)


def reward_kind(name: str) -> str:
    """Which reward model a paper method fits (methods with the same one share it through the cache)."""
    config = method_config(name, "paper").reward
    return getattr(config, "prior", type(config).__name__)


def reward_costs(data):
    """Seconds of each reward model's paper fit plus relabelling, keyed by :func:`reward_kind`, and a (barely
    trained) distributional model for the acting-cost measurement."""
    costs = {}
    config = method_config("RLHF", "paper").reward
    costs[reward_kind("RLHF")] = _per_step(lambda c: fit_reward_model(data, c), config) * config.steps
    config = method_config("E-RLHF", "paper").reward
    member = _per_step(lambda c: fit_reward_model(data, dataclasses.replace(config, member=c)), config.member)
    costs[reward_kind("E-RLHF")] = member * config.member.steps
    config = method_config("D-RLHF", "paper").reward
    prior_step = _per_step(lambda c: fit_beta_prior(data, c), config.beta_prior)
    prior = fit_beta_prior(data, dataclasses.replace(config.beta_prior, steps=SHORT))
    no_refine = dataclasses.replace(config, refine_every=10**9)  # refinement only at step 0 in both fits: cancels
    model_step = _per_step(lambda c: fit_distributional(data, c, prior_model=prior), no_refine)
    model = fit_distributional(data, dataclasses.replace(config, steps=SHORT), prior_model=prior)
    alpha, beta = prior_concentrations(prior, data)
    rng = np.random.default_rng(0)
    refine = _seconds(lambda: refined_returns(data, alpha, beta, sampled_returns(model, data), config, rng))
    distributional = (model_step + refine / config.refine_every) * config.steps
    costs[reward_kind("D-RLHF")] = prior_step * config.beta_prior.steps + distributional
    costs[reward_kind("D-RLHF-Uniform")] = distributional
    relabelling = _seconds(lambda: relabel(model, data))
    return {name: seconds + relabelling for name, seconds in costs.items()}, model


def offline_key(name: str) -> tuple[str, str | None]:
    """(learner, objective) of a paper method's offline config."""
    config = method_config(name, "paper").offline
    return type(config).__name__, getattr(config, "objective", None)


def offline_costs(data, bounds):
    """Seconds per update of each (learner, objective) the paper methods use, and the learners."""
    dataset = offline_dataset(data)
    rewards = MeanRewards(np.zeros(len(dataset), np.float32))
    batch_size = method_config("RLHF", "paper").train.batch_size
    rng = np.random.default_rng(0)
    costs, learners = {}, {}
    for key in sorted({offline_key(name) for name in PAPER_METHODS}, key=str):
        name = next(n for n in PAPER_METHODS if offline_key(n) == key)
        learner = make_learner(method_config(name, "paper").offline, dataset, rewards, **bounds)
        batches = []
        for _ in range(25):
            indices = dataset.sample_indices(batch_size, rng)
            batches.append(dataset.batch(indices, rewards(indices, rng)))
        for batch in batches[:5]:  # warm-up
            learner.update(batch)
        costs[key] = _seconds(lambda b=batches[5:], x=learner: [x.update(batch) for batch in b]) / 20
        learners[key] = learner
    return costs, learners


def acting_cost(policy, env, steps: int = 300) -> float:
    """Seconds per env step with ``policy`` acting (episodes restarted as they end), as evaluation drives it."""
    done, start = True, time.perf_counter()
    for _ in range(steps):
        if done:
            if hasattr(policy, "reset"):
                policy.reset()
            obs, _ = env.reset(seed=0)
        action, _ = policy.predict(obs, deterministic=True)
        obs, reward, terminated, truncated, _ = env.step(action)
        if hasattr(policy, "observe_reward"):
            policy.observe_reward(reward)
        done = terminated or truncated
    return (time.perf_counter() - start) / steps


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument(
        "--envs", nargs="+", default=["RiskyGridworld-v0", "RiskyPointMaze-v0", "RiskySwimmer-v0", "RiskyAnt-v0"]
    )
    parser.add_argument("--workers", type=int, default=2, help="parallel runs for the matrix total")
    parser.add_argument("--seeds", type=int, default=4)
    args = parser.parse_args()
    torch.set_num_threads(1)
    budget = method_config("RLHF", "paper")
    episodes = budget.evaluation.episodes + budget.evaluation.curve_points * budget.evaluation.curve_episodes
    matrix = 0.0
    for name in args.envs:
        entry = suite_entry(name)
        data = from_minari(entry.dataset_id)
        env = dataset_env(entry.dataset_id)()
        space = env.action_space
        bounds = {} if data.num_actions is not None else {"action_low": space.low, "action_high": space.high}
        rewards, model = reward_costs(data)
        offline, learners = offline_costs(data, bounds)
        eval_steps = episodes * float(np.mean(data.episode_lengths))
        print(
            f"\n{name}: {data.num_pairs} pairs, {len(data.observations)} transitions, "
            f"{eval_steps:.0f} evaluation steps per run"
        )
        print("  reward fit (s): " + ", ".join(f"{k} {v:.0f}" for k, v in rewards.items()))
        per_env = 0.0
        for method_name in PAPER_METHODS:
            key = offline_key(method_name)
            if key[1] == "static_cvar":
                policy = learned_policy(learners[key], reward_fn=OnlineRewardFn(model, data.num_actions))
            else:
                policy = learned_policy(learners[key])
            step = acting_cost(policy, env)
            updates = offline[key] * budget.train.n_updates
            run = updates + step * eval_steps
            print(
                f"  {method_name:<15} offline {offline[key] * 1e3:6.1f} ms/update = {updates / 3600:6.2f} h, "
                f"evaluation {step * 1e3:5.2f} ms/step = {step * eval_steps / 3600:5.2f} h, run {run / 3600:6.2f} h"
            )
            per_env += run
        per_env += sum(rewards.values())  # each reward model once per (env, seed), shared through the cache
        print(f"  all seven methods, one seed: {per_env / 3600:.1f} h")
        matrix += per_env * args.seeds
        env.close()
    print(
        f"\npaper matrix ({', '.join(args.envs)}; 7 methods x {args.seeds} seeds): {matrix / 3600:.0f} CPU-hours, "
        f"{matrix / 3600 / args.workers:.0f} h with {args.workers} workers"
    )


if __name__ == "__main__":
    main()
