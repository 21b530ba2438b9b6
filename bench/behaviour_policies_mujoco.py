"""Success, time in the risky region, return and speed of the Swimmer and Ant behaviour policies.

For each env and variant: ``--episodes`` seeded episodes (env seed = policy seed = episode index + offset),
success = the episode ended within ``goal_radius`` of the goal. Targets (issue 3): both variants succeed in
>= 60% of episodes; the risky one spends >= 15% of its steps in the risky region, the risk-averse one <= 2%.

    python bench/behaviour_policies_mujoco.py --episodes 100 [--only RiskySwimmer-v0] [--variants risky]

The last line printed is the ratio of the worst variant's success rate to the 60% target.
"""

from __future__ import annotations

import argparse
import statistics
import time

import gymnasium as gym
import numpy as np

import risky_envs  # noqa: F401  (registers the risky envs)
from risky_envs.policies import VARIANTS, make_policy

ENV_IDS = ("RiskySwimmer-v0", "RiskyAnt-v0")
SUCCESS_TARGET = 0.6


def run_episode(env: gym.Env, policy, seed: int) -> dict:
    """One episode; returns its length, return, steps in the region and whether it reached the goal."""
    obs, info = env.reset(seed=seed)
    policy.reset()
    ret, in_region, steps = 0.0, 0, 0
    while True:
        action, _ = policy.predict(obs, deterministic=True)
        obs, reward, terminated, truncated, info = env.step(action)
        ret += reward
        in_region += info["in_risky_region"]
        steps += 1
        if terminated or truncated:
            break
    success = info["distance_to_goal"] < env.unwrapped.goal_radius
    return {"steps": steps, "return": ret, "in_region": in_region, "success": success}


def evaluate(env_id: str, variant: str, episodes: int, seed: int) -> dict:
    env = gym.make(env_id)
    results, start = [], time.perf_counter()
    for i in range(episodes):
        policy = make_policy(env, variant, seed=seed + i)
        results.append(run_episode(env, policy, seed + i))
    elapsed = time.perf_counter() - start
    env.close()
    fractions = [r["in_region"] / r["steps"] for r in results]
    return {
        "success": float(np.mean([r["success"] for r in results])),
        "steps_in_region": statistics.mean(r["in_region"] for r in results),
        "fraction_in_region": float(np.sum([r["in_region"] for r in results]) / np.sum([r["steps"] for r in results])),
        "worst_fraction": min(fractions) if variant == "risky" else max(fractions),
        "return": statistics.mean(r["return"] for r in results),
        "length": statistics.mean(r["steps"] for r in results),
        "max_length": max(r["steps"] for r in results),
        "episodes_per_s": episodes / elapsed,
        "steps_per_s": sum(r["steps"] for r in results) / elapsed,
    }


def main(argv: list[str] | None = None) -> float:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--episodes", type=int, default=100)
    parser.add_argument("--only", nargs="+", choices=ENV_IDS, default=list(ENV_IDS))
    parser.add_argument("--variants", nargs="+", choices=VARIANTS, default=list(VARIANTS))
    parser.add_argument("--seed", type=int, default=0, help="seed of the first episode")
    args = parser.parse_args(argv)
    worst_success = 1.0
    for env_id in args.only:
        for variant in args.variants:
            m = evaluate(env_id, variant, args.episodes, args.seed)
            target = ">= 0.15" if variant == "risky" else "<= 0.02"
            print(
                f"{env_id} {variant}: success {m['success']:.2f} (target >= {SUCCESS_TARGET}), "
                f"steps in region {m['steps_in_region']:.1f} = {m['fraction_in_region']:.4f} of steps "
                f"(target {target}; worst episode {m['worst_fraction']:.4f}), return {m['return']:.1f}, "
                f"length {m['length']:.1f} (max {m['max_length']}), "
                f"{m['episodes_per_s']:.3f} episodes/s ({m['steps_per_s']:.0f} steps/s), {args.episodes} episodes",
                flush=True,
            )
            worst_success = min(worst_success, m["success"])
    ratio = worst_success / SUCCESS_TARGET
    print(f"worst success rate / target: {ratio:.3f}")
    return ratio


if __name__ == "__main__":
    main()
