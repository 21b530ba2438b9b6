"""Behaviour cloning on a RiskyAnt dataset: does the data teach a policy that reaches the goal?

Fits ``drlhf_algos.offline.behaviour_cloning`` on the Minari episodes (no reward, no
preference table): a 256x256 MLP with a tanh output regressed on the actions by mean squared error (Adam, lr 1e-3,
batch 256, standardised observations), one fit per seed, then ``--episodes`` evaluation episodes per seed
(reset seeds 10000 + 100 * seed + j), deterministic. Prints one line per seed and writes ``--out`` (JSON).

    OMP_NUM_THREADS=1 python results/ant-v1/bc.py --dataset risky/ant-v1 --seeds 0 1 2 3 --updates 10000 \\
        --episodes 5 --out results/ant-v1/bc.json
"""

from __future__ import annotations

import argparse
import time

import minari
import numpy as np

import risky_envs  # noqa: F401  (registers the envs)
from drlhf_algos.benchmark.results import write_json_atomic
from drlhf_algos.offline.behaviour_cloning import behaviour_cloning


def evaluate(env, act, seeds) -> list[dict]:
    rows = []
    for seed in seeds:
        obs, _ = env.reset(seed=int(seed))
        total, violations, steps = 0.0, 0.0, 0
        while True:
            obs, reward, terminated, truncated, info = env.step(act(obs))
            total, violations, steps = total + reward, violations + info["cost"], steps + 1
            if terminated or truncated:
                break
        row = {"seed": int(seed), "success": bool(info["success"]), "reward": total, "violations": violations}
        rows.append({**row, "steps": steps, "distance_to_goal": info["distance_to_goal"]})
    return rows


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--dataset", required=True)
    parser.add_argument("--seeds", type=int, nargs="+", default=[0, 1, 2, 3])
    parser.add_argument("--updates", type=int, default=10000)
    parser.add_argument("--episodes", type=int, default=5)
    parser.add_argument("--out", required=True)
    args = parser.parse_args()
    dataset = minari.load_dataset(args.dataset)
    episodes = list(dataset.iterate_episodes())
    observations = np.concatenate([e.observations[:-1] for e in episodes])
    actions = np.concatenate([e.actions for e in episodes])
    env = dataset.recover_environment()
    runs = []
    for seed in args.seeds:
        clock = time.perf_counter()
        act, loss = behaviour_cloning(observations, actions, updates=args.updates, seed=seed)
        rows = evaluate(env, act, [10000 + 100 * seed + j for j in range(args.episodes)])
        runs.append({"seed": seed, "updates": args.updates, "final_loss": loss, "episodes": rows})
        print(f"seed {seed}: loss {loss:.4f}, success {np.mean([r['success'] for r in rows]):.2f}, reward "
              f"{np.mean([r['reward'] for r in rows]):.0f}, violations {np.mean([r['violations'] for r in rows]):.1f}"
              f"  ({time.perf_counter() - clock:.0f} s)", flush=True)  # fmt: skip
    every = [r for run in runs for r in run["episodes"]]
    summary = {"dataset": args.dataset, "transitions": len(actions), "updates": args.updates, "runs": runs,
               "success": float(np.mean([r["success"] for r in every])), "episodes": len(every)}  # fmt: skip
    write_json_atomic(args.out, summary)
    print(f"{args.dataset}: BC success {summary['success']:.2f} over {len(every)} episodes ({len(args.seeds)} seeds)")


if __name__ == "__main__":
    main()
