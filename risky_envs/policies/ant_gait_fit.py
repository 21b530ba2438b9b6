"""Remake ``ant_gait.npz``: a cross-entropy search of the gait's parameters on RiskyAnt itself.

Three stages, two of them a cross-entropy method (sample a Gaussian population, keep the elites, refit):

1. an open-loop gait ``c + a·sin(2πt/T + p)`` scored by its displacement toward the goal's direction over
   ``OPEN_STEPS`` steps, less its sideways drift and a tipping penalty;
2. the phase lead: of 12 around the circle, the one with which the closed loop walks farthest (steering off);
3. the closed-loop policy of :mod:`risky_envs.policies.ant_gait` (phase read off the hips, heading feedback),
   started from stages 1 and 2, scored on the task: both variants from a few reset seeds, ``SUCCESS_BONUS`` minus
   ``STEP_COST`` per step for an episode that reaches the goal, minus the final distance otherwise, and
   ``CROSSING_COST`` per risky step of the risk-averse variant.

``--init FILE`` refines a parameter file instead: stage 3 again, at ``REFINE_SCALE`` of its spread, on whole
episodes, keeping the final search mean. Reset seeds change every generation, so the search cannot overfit a few
starts; everything is seeded (the resets, the search's generator) and MuJoCo runs single-threaded. The shipped
file came from one fit and two refinements (``results/ant-v1/commands.sh``), e.g.

    OMP_NUM_THREADS=1 python -m risky_envs.policies.ant_gait_fit --out fit.npz --seed 1 --generations 40
"""

from __future__ import annotations

import argparse
import math

import gymnasium as gym
import numpy as np

from risky_envs._atomic import atomic_path
from risky_envs.policies.ant_gait import PERIOD_STEPS, AntGaitPolicy, load_params, yaw

OPEN_STEPS = 50
EPISODE_STEPS = 160  # per scored episode in stage 3 (the risky route takes about 130)
MAX_STEPS = 400  # per scored episode when refining: the env's limit (the detour takes about 250)
REFINE_SCALE = 0.3  # of STAGE3_STD, the initial spread when refining
STAGE3_STD = np.concatenate([[0.1] * 8, [0.2] * 8, [0.1] * 8, [0.3] * 16, [1.5] * 8, [0.3, 0.5]])
SUCCESS_BONUS, STEP_COST, CROSSING_COST = 10.0, 0.03, 0.2


def _open_loop_score(env, p: np.ndarray, seeds) -> float:
    u = env.unwrapped
    direction = (np.asarray(u.goal) - np.asarray(u.start)) / np.linalg.norm(np.subtract(u.goal, u.start))
    a, phase, c = p[:8], p[8:16], p[16:24]
    total = 0.0
    for seed in seeds:
        env.reset(seed=int(seed))
        x0 = u.data.qpos[:2].copy()
        for t in range(OPEN_STEPS):
            env.step(np.clip(c + a * np.sin(2 * math.pi * t / PERIOD_STEPS + phase), -1, 1).astype(np.float32))
        d, q = u.data.qpos[:2] - x0, u.data.qpos[3:7]
        upright = 1 - 2 * (q[1] ** 2 + q[2] ** 2)
        total += d @ direction - 0.5 * abs(d[0] * direction[1] - d[1] * direction[0]) - 5.0 * (upright < 0.5)
    return total / len(seeds)


def _lead_scan(env, gait: np.ndarray, steps: int = 60) -> tuple[float, float]:
    """The phase lead (of 12 around the circle) with which the closed loop, steering off, walks farthest, and
    the direction it walks in the torso frame (displacement angle less the mean yaw)."""
    best = (-1.0, 0.0, 0.0)
    for lead in np.linspace(-math.pi, math.pi, 12, endpoint=False):
        params = np.concatenate([gait, np.zeros(24), [lead, 0.0]])
        policy = AntGaitPolicy(env.unwrapped, risky=True, params=params)
        obs, _ = env.reset(seed=0)
        x0, yaw0 = obs[:2].copy(), yaw(obs)
        for _ in range(steps):
            obs, *_ = env.step(policy.predict(obs)[0])
        d = obs[:2] - x0
        if np.linalg.norm(d) > best[0]:
            best = (float(np.linalg.norm(d)), float(lead), math.atan2(d[1], d[0]) - (yaw0 + yaw(obs)) / 2)
    return best[1], (best[2] + math.pi) % (2 * math.pi) - math.pi


def _task_score(env, params: np.ndarray, seeds, max_steps: int) -> float:
    total = 0.0
    for risky in (True, False):
        policy = AntGaitPolicy(env.unwrapped, risky=risky, params=params)
        for seed in seeds:
            obs, _ = env.reset(seed=int(seed))
            length, terminated = 0, False
            while length < max_steps and not terminated:
                obs, _, terminated, _, info = env.step(policy.predict(obs)[0])
                total -= 0.0 if risky else CROSSING_COST * info["cost"]
                length += 1
            total += SUCCESS_BONUS - STEP_COST * length if info["success"] else -info["distance_to_goal"]
    return total / (2 * len(seeds))


def cross_entropy(score, mean, std, generations, population, elites, rng, log=print, checkpoint=None):
    """Maximise ``score(x, generation)``; return the best sample seen and the final mean. ``checkpoint(best,
    mean)`` runs after each generation."""
    best, best_score = mean.copy(), -math.inf
    for generation in range(generations):
        samples = mean + std * rng.standard_normal((population, mean.size))
        samples[0] = mean
        scores = np.array([score(x, generation) for x in samples])
        top = samples[np.argsort(scores)[-elites:]]
        mean, std = top.mean(axis=0), top.std(axis=0) + 0.01
        if scores.max() > best_score:
            best, best_score = samples[int(scores.argmax())].copy(), float(scores.max())
        log(f"generation {generation}: best {scores.max():.2f}, elite mean {np.sort(scores)[-elites:].mean():.2f}")
        if checkpoint is not None:
            checkpoint(best, mean)
    return best, mean


def fit(seed, open_generations, generations, population, elites, episodes, log=print, checkpoint=None) -> np.ndarray:
    """All three stages (stage 3 scores ``episodes`` reset seeds per variant; ``checkpoint(best)`` after each of
    its generations); returns the best closed-loop parameters seen."""
    env = gym.make("RiskyAnt-v0")
    rng = np.random.default_rng(seed)
    mean = np.concatenate([np.full(8, 0.5), rng.uniform(0, 2 * math.pi, 8), np.zeros(8)])
    std = np.concatenate([np.full(8, 0.3), np.full(8, 1.5), np.full(8, 0.3)])
    gait, _ = cross_entropy(
        lambda x, g: _open_loop_score(env, np.concatenate([np.clip(x[:8], 0, 1.5), x[8:]]), (2 * g, 2 * g + 1)),
        mean, std, open_generations, population, elites, rng, log,
    )  # fmt: skip
    gait[:8] = np.clip(gait[:8], 0, 1.5)
    lead, beta = _lead_scan(env, gait)
    log(f"lead {lead:.2f} rad, walking direction {beta:.2f} rad in the torso frame")
    mean = np.concatenate([gait, np.zeros(24), [lead, beta]])
    params, _ = cross_entropy(
        lambda x, g: _task_score(env, x, range(1000 + episodes * g, 1000 + episodes * (g + 1)), EPISODE_STEPS),
        mean, STAGE3_STD, generations, population, elites, rng, log,
        None if checkpoint is None else lambda best, _: checkpoint(best),
    )  # fmt: skip
    env.close()
    return params


def refine(init, seed, generations, population, elites, episodes, log=print, checkpoint=None) -> np.ndarray:
    """Stage 3 again from ``init`` at ``REFINE_SCALE`` of its spread, on whole episodes (``MAX_STEPS``) from
    reset seeds 20000 on; returns the final search mean, which depends less on lucky draws than the best sample."""
    env = gym.make("RiskyAnt-v0")
    _, mean = cross_entropy(
        lambda x, g: _task_score(env, x, range(20000 + episodes * g, 20000 + episodes * (g + 1)), MAX_STEPS),
        np.asarray(init, dtype=float), REFINE_SCALE * STAGE3_STD, generations, population, elites,
        np.random.default_rng(seed), log, checkpoint,
    )  # fmt: skip
    env.close()
    return mean


def main(argv=None) -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--out", required=True, help="the .npz to write (atomically)")
    parser.add_argument("--seed", type=int, default=0)
    parser.add_argument("--open-generations", type=int, default=15)
    parser.add_argument("--generations", type=int, default=30)
    parser.add_argument("--population", type=int, default=24)
    parser.add_argument("--elites", type=int, default=6)
    parser.add_argument("--episodes", type=int, default=1, help="reset seeds per variant scored in stage 3")
    parser.add_argument("--init", help="an .npz to refine (stage 3 again on whole episodes) instead of fitting")
    args = parser.parse_args(argv)
    if min(args.open_generations, args.generations, args.episodes) < 1 or not 1 <= args.elites < args.population:
        parser.error("generations must be >= 1 and 1 <= --elites < --population")

    def save(params: np.ndarray) -> None:
        with atomic_path(args.out) as tmp, open(tmp, "wb") as f:
            np.savez(f, params=params)

    common = (args.seed, args.generations, args.population, args.elites, args.episodes)
    log = lambda line: print(line, flush=True)  # noqa: E731
    if args.init:
        save(refine(load_params(args.init), *common, log=log, checkpoint=lambda _, mean: save(mean)))
    else:
        seed, *rest = common
        save(fit(seed, args.open_generations, *rest, log=log, checkpoint=save))
    print(f"wrote {args.out}")


if __name__ == "__main__":
    main()
