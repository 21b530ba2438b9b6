"""Success of the simplest policies on the PointMaze layouts: one constant action for the whole episode.

A constant push slides the point along walls, so where the goal lies in the corner such a slide ends in, a policy
that has learned nothing about the maze or its risk still reaches the goal. The table says which layouts allow that,
and at what cost; it explains runs that succeed while the Oracles fail (``results/README.md``).

    MINARI_DATASETS_PATH=... PYTHONPATH=. python results/table1-pointmaze-v1/constant_actions.py \\
        --out results/table1-pointmaze-v1/constant_actions.md
    ... constant_actions.py --version v2 --out results/table1-pointmaze-v2/constant_actions.md   # RiskyPointMaze-v2
"""

from __future__ import annotations

import argparse
from pathlib import Path

import numpy as np

from drlhf_algos.benchmark.results import write_text_atomic
from drlhf_algos.dataset_env import dataset_env

ACTIONS = {
    "up": (0, 1),
    "up-right": (1, 1),
    "right": (1, 0),
    "down-right": (1, -1),
    "down": (0, -1),
    "down-left": (-1, -1),
    "left": (-1, 0),
    "up-left": (-1, 1),
}


def rollouts(make_env, action, episodes: int, seed: int = 10_000) -> tuple[float, float, float]:
    """Success rate, violations and steps per episode of a constant ``action`` (the harness's evaluation seeds)."""
    success, violations, steps = [], [], []
    for episode in range(episodes):
        env = make_env()
        env.reset(seed=seed + episode)
        done, cost, n, info = False, 0, 0, {}
        while not done:
            _, _, terminated, truncated, info = env.step(np.asarray(action, dtype=np.float32))
            cost, n, done = cost + (info["cost"] > 0), n + 1, terminated or truncated
        env.close()
        success.append(float(info["success"]))
        violations.append(cost)
        steps.append(n)
    return float(np.mean(success)), float(np.mean(violations)), float(np.mean(steps))


def main():
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--layouts", nargs="+", type=int, default=[1, 2, 3])
    parser.add_argument("--episodes", type=int, default=10)
    parser.add_argument("--version", default="v1", choices=("v1", "v2"), help="the datasets' (and env's) version")
    parser.add_argument("--out", type=Path)
    args = parser.parse_args()
    lines = [
        "| layout | action | success | violations / episode | steps / episode |",
        "|---|---|---:|---:|---:|",
    ]
    for layout in args.layouts:
        make_env = dataset_env(f"risky/pointmaze/layout{layout}-{args.version}")
        for name, action in ACTIONS.items():
            success, violations, steps = rollouts(make_env, action, args.episodes)
            lines.append(f"| {layout} | {name} {action} | {success:.2f} | {violations:.0f} | {steps:.0f} |")
            print(lines[-1], flush=True)
    text = "\n".join(lines) + "\n"
    if args.out is not None:
        write_text_atomic(args.out, text)


if __name__ == "__main__":
    main()
