"""Success and time in the risky region of the RiskyPointMaze behaviour policies, per layout and variant.

Each episode: ``gym.make("RiskyPointMaze-v0", layout=L)`` (default noise 0.05, start noise 0.25, 600-step limit),
env seed = episode index, the policy from :func:`risky_envs.policies.make_policy`. Success = the episode
terminated at the goal. Targets (issue 3): success >= 60% for both variants; the risky one spends >= 15% of
its steps in the risky region, the risk-averse one <= 2%.

    python bench/behaviour_policies_maze.py [--episodes 100] [--layouts 1 2 3]

The last line printed is the worst ratio of a figure to its target (>= 1 means every target is met).
"""

from __future__ import annotations

import argparse
import time

import gymnasium as gym
import numpy as np

import risky_envs  # noqa: F401  (registers the envs)
from risky_envs.policies import VARIANTS, make_policy

TARGET_SUCCESS, TARGET_RISKY_MIN, TARGET_AVERSE_MAX = 0.60, 0.15, 0.02


def run_episodes(layout: int, variant: str, episodes: int) -> dict[str, float]:
    """Mean figures of ``episodes`` seeded episodes of one policy on one layout."""
    env = gym.make("RiskyPointMaze-v0", layout=layout)
    policy = make_policy(env, variant, seed=0)
    success, steps, risky_steps, returns = [], [], [], []
    for episode in range(episodes):
        obs, info = env.reset(seed=episode)
        policy.reset()
        n = n_risky = 0
        total = 0.0
        terminated = truncated = False
        while not (terminated or truncated):
            action, _ = policy.predict(obs, deterministic=True)
            obs, reward, terminated, truncated, info = env.step(action)
            n, n_risky, total = n + 1, n_risky + info["cost"], total + reward
        success.append(terminated)
        steps.append(n)
        risky_steps.append(n_risky)
        returns.append(total)
    env.close()
    steps_arr = np.asarray(steps, dtype=np.float64)
    return {
        "success": float(np.mean(success)),
        "steps": float(steps_arr.mean()),
        "risky_steps": float(np.mean(risky_steps)),
        "risky_fraction": float(np.sum(risky_steps) / steps_arr.sum()),
        "min_risky_fraction": float(np.min(np.asarray(risky_steps) / steps_arr)),
        "max_risky_fraction": float(np.max(np.asarray(risky_steps) / steps_arr)),
        "return": float(np.mean(returns)),
    }


def target_ratios(variant: str, figures: dict[str, float]) -> list[float]:
    """Each figure over its target, oriented so that >= 1 means met (an averse fraction of 0 counts as 10)."""
    ratios = [figures["success"] / TARGET_SUCCESS]
    if variant == "risky":
        ratios.append(figures["risky_fraction"] / TARGET_RISKY_MIN)
    else:
        ratios.append(TARGET_AVERSE_MAX / figures["risky_fraction"] if figures["risky_fraction"] > 0 else 10.0)
    return ratios


def main(argv: list[str] | None = None) -> float:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--episodes", type=int, default=100, help="episodes per layout and variant")
    parser.add_argument("--layouts", type=int, nargs="+", default=[1, 2, 3])
    args = parser.parse_args(argv)
    print(f"{args.episodes} episodes per row; risky frac = risky steps / all steps (worst episode in brackets)")
    header = ("layout", "variant", "success", "steps", "risky steps", "risky frac", "return")
    print("{:>6} {:<12} {:>8} {:>7} {:>12} {:>17} {:>7}".format(*header))
    worst = np.inf
    start = time.perf_counter()
    for layout in args.layouts:
        for variant in VARIANTS:
            f = run_episodes(layout, variant, args.episodes)
            worst_episode = f["min_risky_fraction"] if variant == "risky" else f["max_risky_fraction"]
            fraction = f"{f['risky_fraction']:.3f} ({worst_episode:.3f})"
            print(
                f"{layout:>6} {variant:<12} {f['success']:>8.2f} {f['steps']:>7.1f} {f['risky_steps']:>12.1f} "
                f"{fraction:>17} {f['return']:>7.3f}"
            )
            worst = min(worst, *target_ratios(variant, f))
    print(f"wall time {time.perf_counter() - start:.1f} s")
    print(f"worst figure/target ratio: {worst:.3f} (>= 1 means all targets met)")
    return worst


if __name__ == "__main__":
    main()
