"""Wall time of fitting S seeds' reward models of one (dataset, method) as one population against one seed alone.

In one process with one torch thread: the reward model of seed 0 alone (``fit_reward_model``, the lone path), then
seeds 0..S-1 as one population (``fit_reward_population``, what ``run_population`` and the harness use); prints
both walls and their ratio. The dataset must be installed (``risky-envs datasets list``).

    python bench/reward_population_cost.py [--method D-RLHF] [--dataset risky/gridworld/layout1-v1] [--seeds 8]
        [--preset quick]
"""

from __future__ import annotations

import argparse
import os
import time


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--method", default="D-RLHF")
    parser.add_argument("--dataset", default="risky/gridworld/layout1-v1")
    parser.add_argument("--seeds", type=int, default=8)
    parser.add_argument("--preset", default="quick")
    args = parser.parse_args()
    import torch

    from drlhf_algos.methods.presets import method_config
    from drlhf_algos.preferences import from_minari
    from drlhf_algos.reward import fit_reward_model, fit_reward_population

    torch.set_num_threads(1)
    data = from_minari(args.dataset)
    config = method_config(args.method, args.preset).reward
    start = time.perf_counter()
    fit_reward_model(data, config, seed=0)
    one = time.perf_counter() - start
    start = time.perf_counter()
    fit_reward_population(data, config, list(range(args.seeds)))
    many = time.perf_counter() - start
    print(
        f"{args.method} reward model ({args.preset}) on {args.dataset}: 1 seed {one:.1f} s; {args.seeds} seeds as a "
        f"population {many:.1f} s = {many / one:.2f}x one seed (load average {os.getloadavg()[0]:.1f})"
    )


if __name__ == "__main__":
    main()
