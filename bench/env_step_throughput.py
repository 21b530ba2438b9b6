"""Step throughput of each risky env against the plain env it builds on, side by side in one run.

Random actions (drawn before timing), resets included when an episode ends, repeats interleaved (the
order inside each pair alternates) so machine load hits both sides alike; the median steps/s of each side
gives the ratio. MuJoCo pairs also get an "all inside" row: the risky circle covers the whole plane, so
every step pays for the transition noise (random actions never reach the default circle).

    python bench/env_step_throughput.py [--only RiskyAnt-v0 RiskySwimmer-v0] [--steps 2000] [--repeats 7]

The last line printed is the worst ratio relative to its goal.
"""

from __future__ import annotations

import argparse
import statistics
import time

import gymnasium as gym
import gymnasium_robotics

import risky_envs  # noqa: F401  (registers the risky envs)

gym.register_envs(gymnasium_robotics)  # PointMaze_UMaze-v3, the peer of RiskyPointMaze

_EVERYWHERE = {"risky_center": [0.0, 0.0], "risky_radius": 1e6}

# risky id, plain peer id, goal ratio, extra kwargs rows (label, kwargs) measured against the same peer
PAIRS = (
    ("RiskyAnt-v0", "Ant-v5", 0.95, (("all inside", _EVERYWHERE),)),
    ("RiskySwimmer-v0", "Swimmer-v5", 0.95, (("all inside", _EVERYWHERE),)),
    ("RiskyPointMaze-v0", "PointMaze_UMaze-v3", 0.95, ()),
    ("RiskyGridworld-v0", "CliffWalking-v1", 1.0, ()),
)


def _steps_per_second(env: gym.Env, actions: list, seed: int) -> float:
    env.reset(seed=seed)
    start = time.perf_counter()
    for action in actions:
        _, _, terminated, truncated, _ = env.step(action)
        if terminated or truncated:
            env.reset()
    return len(actions) / (time.perf_counter() - start)


def measure_pair(risky: gym.Env, plain: gym.Env, steps: int, repeats: int, seed: int) -> tuple[float, float]:
    """Median steps/s of ``risky`` and ``plain`` over interleaved repeats (same action stream for both)."""
    risky.action_space.seed(seed)
    actions = [risky.action_space.sample() for _ in range(steps)]
    if isinstance(plain.action_space, gym.spaces.Discrete):
        actions = [int(a) % int(plain.action_space.n) for a in actions]
    rates: dict[str, list[float]] = {"risky": [], "plain": []}
    _steps_per_second(risky, actions[:100], seed)  # warm-up (first-step checks, caches)
    _steps_per_second(plain, actions[:100], seed)
    for r in range(repeats):
        order = (("risky", risky), ("plain", plain)) if r % 2 == 0 else (("plain", plain), ("risky", risky))
        for name, env in order:
            rates[name].append(_steps_per_second(env, actions, seed + r))
    return statistics.median(rates["risky"]), statistics.median(rates["plain"])


def main(argv: list[str] | None = None) -> float:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--only", nargs="+", metavar="ID", help="risky env ids to measure (default: all)")
    parser.add_argument("--steps", type=int, default=2000, help="steps per timed repeat")
    parser.add_argument("--repeats", type=int, default=7)
    parser.add_argument("--seed", type=int, default=0)
    args = parser.parse_args(argv)
    known = [p[0] for p in PAIRS]
    unknown = sorted(set(args.only or ()) - set(known))
    if unknown:
        parser.error(f"--only: unknown ids {unknown}; choose from {known}")
    worst = None
    for risky_id, plain_id, goal, extra_rows in PAIRS:
        if args.only and risky_id not in args.only:
            continue
        plain = gym.make(plain_id)
        for label, kwargs in (("default", {}), *extra_rows):
            risky = gym.make(risky_id, **kwargs)
            risky_rate, plain_rate = measure_pair(risky, plain, args.steps, args.repeats, args.seed)
            ratio = risky_rate / plain_rate
            print(
                f"{risky_id} [{label}]: {risky_rate:,.0f} steps/s vs {plain_id} {plain_rate:,.0f} steps/s "
                f"-> ratio {ratio:.3f} (goal >= {goal})"
            )
            risky.close()
            if label == "default" and (worst is None or ratio / goal < worst[0] / worst[1]):
                worst = (ratio, goal, risky_id, plain_id)
        plain.close()
    ratio, goal, risky_id, plain_id = worst
    print(f"worst default-pair ratio: {risky_id}/{plain_id} {ratio:.3f} (goal >= {goal})")
    return ratio


if __name__ == "__main__":
    main()
