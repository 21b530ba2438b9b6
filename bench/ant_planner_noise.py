"""How much of RiskyAnt's behaviour actions is planner noise: the share no imitator of the data can learn.

The Ant's behaviour policy (``risky_envs.policies.ant_mpc``) is predictive sampling: each step draws random
plans and executes the first action of the cheapest. Along one episode per variant this script stops every
``--every`` steps and re-plans ``--draws`` times from the same physics state and the same warm-start plan, with
fresh random draws only. The variance of those actions is noise given everything the planner knows, so
``within / total`` (total: the variance of the executed actions over the episode's steps) is a lower bound on
the share of the data's action variance that no function of the observation can predict; ``1 - within / total``
bounds the R^2 of any behaviour-cloning fit from above, whatever the dataset's size. (Given the observation alone
the share is larger still: the warm-start plan is the planner's memory and is not in the observation.)

``--mean-policy K`` then asks whether the best imitator walks: it runs one episode per variant executing, at every
step, the mean of K re-plans from the current state (and warm-starting from the mean of their plans), i.e. the
conditional mean action that behaviour cloning with unlimited data would learn, and prints where the Ant got to.

    PYTHONPATH=. python bench/ant_planner_noise.py --every 5 --draws 8 --seed 0 [--mean-policy 8]
"""

from __future__ import annotations

import argparse
import time

import gymnasium as gym
import numpy as np

import risky_envs  # noqa: F401  (registers the envs)
from risky_envs.policies import VARIANTS, make_policy


def replans(policy, draws: int, stream) -> tuple[np.ndarray, np.ndarray]:
    """(draws, action_dim) first actions and (draws, H, nu) plans of ``draws`` re-plans from the current state and
    warm-start plan, each with its own random stream; the policy's plan and stream are left as they were."""
    # The planner's state is its warm-start plan and its random stream (private: read here only to replay one
    # decision; the library never needs it).
    plan, rng = policy._plan.copy(), policy._rng
    actions, plans = [], []
    for draw in range(draws):
        policy._plan, policy._rng = plan.copy(), np.random.default_rng([*stream, draw])
        actions.append(policy.predict()[0])
        plans.append(policy._plan)
    policy._plan, policy._rng = plan, rng
    return np.stack(actions), np.stack(plans)


def measure(variant: str, every: int, draws: int, seed: int) -> dict:
    """One behaviour episode; every ``every`` steps the decision is replayed ``draws`` times."""
    env = gym.make("RiskyAnt-v0")
    policy = make_policy(env, variant, seed=seed)
    env.reset(seed=seed)
    executed, spreads, steps, success = [], [], 0, False
    try:
        while True:
            if steps % every == 0:
                spreads.append(np.var(replans(policy, draws, (seed, steps))[0], axis=0, ddof=1))
            action, _ = policy.predict()
            executed.append(action)
            _, _, terminated, truncated, info = env.step(action)
            steps += 1
            if terminated or truncated:
                success = bool(info.get("success", False))
                break
    finally:
        policy.close()
        env.close()
    within = np.mean(spreads, axis=0)  # (action_dim,) mean over the replayed states
    total = np.var(np.stack(executed), axis=0, ddof=1)
    return {"steps": steps, "success": success, "replayed": len(spreads), "share": within / total}


def mean_policy_episode(variant: str, draws: int, seed: int) -> dict:
    """One episode that executes the mean of ``draws`` re-plans at every step."""
    env = gym.make("RiskyAnt-v0")
    policy = make_policy(env, variant, seed=seed)
    env.reset(seed=seed)
    steps, info, path = 0, {}, 0.0
    start = env.unwrapped.data.qpos[:2].copy()
    try:
        while True:
            actions, plans = replans(policy, draws, (seed, steps))
            policy._plan = plans.mean(axis=0)
            before = env.unwrapped.data.qpos[:2].copy()
            _, _, terminated, truncated, info = env.step(actions.mean(axis=0).astype(np.float32))
            path += float(np.linalg.norm(env.unwrapped.data.qpos[:2] - before))
            steps += 1
            if terminated or truncated:
                break
        end = env.unwrapped.data.qpos[:2].copy()
        goal = np.asarray(env.unwrapped.goal, dtype=float)
    finally:
        policy.close()
        env.close()
    return {
        "steps": steps,
        "success": bool(info.get("success", False)),
        "start": start,
        "end": end,
        "path": path,
        "distance_to_goal": float(np.linalg.norm(end - goal)),
    }


def main():
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--every", type=int, default=5, help="replay the decision at every k-th step")
    parser.add_argument("--draws", type=int, default=8, help="re-plans per replayed decision")
    parser.add_argument("--seed", type=int, default=0)
    parser.add_argument("--mean-policy", type=int, default=0, metavar="K", help="also run the mean of K re-plans")
    args = parser.parse_args()
    if args.every < 1 or args.draws < 2 or args.mean_policy < 0:
        parser.error("--every must be >= 1, --draws >= 2 and --mean-policy >= 0")
    for variant in VARIANTS:
        clock = time.perf_counter()
        result = measure(variant, args.every, args.draws, args.seed)
        share = result["share"]
        print(
            f"{variant:11s}: {result['steps']} steps (success {result['success']}), {result['replayed']} decisions "
            f"replayed x {args.draws}: planner-noise share of action variance per joint "
            f"{np.array2string(share, precision=2)}, mean {share.mean():.2f} -> R^2 of any imitator <= "
            f"{1 - share.mean():.2f}  ({time.perf_counter() - clock:.0f} s)",
            flush=True,
        )
    for variant in VARIANTS if args.mean_policy else ():
        clock = time.perf_counter()
        result = mean_policy_episode(variant, args.mean_policy, args.seed)
        print(
            f"{variant:11s}, mean of {args.mean_policy} re-plans per step: {result['steps']} steps, success "
            f"{result['success']}, from {np.round(result['start'], 2)} to {np.round(result['end'], 2)} "
            f"({result['distance_to_goal']:.2f} from the goal), path length {result['path']:.1f} m  "
            f"({time.perf_counter() - clock:.0f} s)",
            flush=True,
        )


if __name__ == "__main__":
    main()
