"""Dataset build throughput against raw env stepping with the same behaviour policies.

Three timings per repeat, interleaved so machine load hits them alike. The figures use the best (least
disturbed) of the repeats, as ``timeit`` does, by wall clock and by this process's CPU time (steadier when
other jobs share the cores); all runs are printed too.

- raw:     ``policy.predict`` + ``env.step`` over the episodes, nothing recorded;
- collect: the builder's ``run_episode`` (records every step, stacks the arrays);
- build:   the whole ``risky_envs.datasets.builder`` (collect + segment pairs + labels + Minari HDF5 write +
           metadata + atomic install) into a temporary datasets root.

Goal: collector overhead ``collect / raw - 1`` and ``build / raw - 1`` at most 15%. The last line is the ratio
``build / raw`` of CPU times.

    python bench/dataset_build.py --env-id RiskyGridworld-v0 --kwargs '{"layout": 1}' --episodes 100
    PYTHONPATH=tests/datasets python bench/dataset_build.py --env-id toy_chain:RiskyToyChain-v0  # no real env
"""

from __future__ import annotations

import argparse
import dataclasses
import json
import os
import sys
import tempfile
import time

import gymnasium as gym

import risky_envs  # noqa: F401  (registers the envs)
from risky_envs.datasets.builder import build, derive_seed
from risky_envs.datasets.collect import run_episode
from risky_envs.datasets.recipe import AnnotatorSpec, OracleSpec, Recipe
from risky_envs.policies import make_policy


def raw_steps(recipe: Recipe) -> int:
    steps = 0
    for i, variant in enumerate(recipe.policies):
        env = gym.make(recipe.env_id, **recipe.env_kwargs)
        policy = make_policy(env, variant, derive_seed(recipe.seed, 1, i))
        for j in range(recipe.episodes_per_policy):
            policy.reset()
            obs, _ = env.reset(seed=derive_seed(recipe.seed, 0, i, j))
            done = False
            while not done:
                action, _ = policy.predict(obs, deterministic=True)
                obs, _, terminated, truncated, _ = env.step(action)
                done = terminated or truncated
                steps += 1
        env.close()
    return steps


def collect_steps(recipe: Recipe) -> int:
    steps = 0
    for i, variant in enumerate(recipe.policies):
        env = gym.make(recipe.env_id, **recipe.env_kwargs)
        policy = make_policy(env, variant, derive_seed(recipe.seed, 1, i))
        for j in range(recipe.episodes_per_policy):
            steps += len(run_episode(env, policy, derive_seed(recipe.seed, 0, i, j)))
        env.close()
    return steps


def full_build(recipe: Recipe, repeat: int) -> None:
    with tempfile.TemporaryDirectory() as root:
        os.environ["MINARI_DATASETS_PATH"] = root
        build(dataclasses.replace(recipe, dataset_id=f"bench/build{repeat}-v0"))


def timed(fn, *args) -> tuple[float, float]:
    """(wall seconds, CPU seconds of this process) of one call."""
    wall, cpu = time.perf_counter(), time.process_time()
    fn(*args)
    return time.perf_counter() - wall, time.process_time() - cpu


def main(argv=None) -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--env-id", default="RiskyGridworld-v0")
    parser.add_argument("--kwargs", default="{}", help='env kwargs as JSON, e.g. {"layout": 2}')
    parser.add_argument("--episodes", type=int, default=100, help="episodes per policy")
    parser.add_argument("--queries", type=int, default=2000)
    parser.add_argument("--segment-length", type=int, default=8)
    parser.add_argument("--repeats", type=int, default=5)
    args = parser.parse_args(argv)
    recipe = Recipe(
        dataset_id="bench/build-v0",
        env_id=args.env_id,
        env_kwargs=json.loads(args.kwargs),
        episodes_per_policy=args.episodes,
        num_queries=args.queries,
        segment_length=args.segment_length,
        annotators=(AnnotatorSpec("paper", OracleSpec("policy_preference", {"p_risky": 0.6})),),
    )
    steps = raw_steps(recipe)  # warm-up (imports, JIT-free but caches) and the step count
    runs: dict[str, list[tuple[float, float]]] = {"raw": [], "collect": [], "build": []}
    for r in range(args.repeats):
        runs["raw"].append(timed(raw_steps, recipe))
        runs["collect"].append(timed(collect_steps, recipe))
        runs["build"].append(timed(full_build, recipe, r))
    episodes = 2 * args.episodes
    print(f"env {args.env_id} {args.kwargs}: {episodes} episodes, {steps} steps, {args.queries} queries")
    for clock, k in (("wall", 0), ("CPU", 1)):
        best = {name: min(t[k] for t in ts) for name, ts in runs.items()}
        for name, seconds in best.items():
            all_runs = ", ".join(f"{t[k]:.3f}" for t in runs[name])
            print(f"{clock:<4} {name:<8} {seconds:8.3f} s  {steps / seconds:10.0f} steps/s  (runs: {all_runs})")
        print(f"{clock:<4} recording cost per step: {(best['collect'] - best['raw']) / steps * 1e6:.2f} us")
        print(f"{clock:<4} storage + labels per episode: {(best['build'] - best['collect']) / episodes * 1e3:.2f} ms")
        print(f"{clock:<4} collector overhead (collect / raw - 1): {best['collect'] / best['raw'] - 1:+.1%}")
        print(f"{clock:<4} build overhead (build / raw - 1): {best['build'] / best['raw'] - 1:+.1%}  (goal <= +15%)")
    print(f"build / raw ratio (CPU time, best of {args.repeats}): {best['build'] / best['raw']:.3f}")


if __name__ == "__main__":
    sys.exit(main())
