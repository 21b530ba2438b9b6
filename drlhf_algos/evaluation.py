"""Evaluate a policy the way the paper reports it: mean and CVaR_0.1 of episodic reward and of violations.

Episodic reward is the undiscounted sum of env rewards; episodic violations the sum of ``info["cost"]`` over the
steps (the number of steps spent in a risky region). CVaR_0.1 is the mean of the worst 10% of episodes: the
lowest rewards, and the highest violations (ceil(0.1 n) episodes; the worst 10 of 100).

Episode i is reset with seed ``SeedSequence(seed).generate_state(n_episodes)[i]`` and, for stochastic actions,
torch's generator is seeded with the same number, so every episode is the same whichever worker runs it:
``n_workers > 1`` gives exactly the serial results. Policies follow SB3's ``predict`` (with ``episode_start``),
get ``reset()`` at each episode start if they have it, and ``observe_reward(r)`` after each step if they have it
(the static-CVaR policy's threshold update).
"""

from __future__ import annotations

import math
import multiprocessing
from collections.abc import Callable
from dataclasses import dataclass

import gymnasium as gym
import numpy as np


@dataclass(frozen=True)
class EvaluationResult:
    """Per-episode figures and the paper's summary."""

    episode_rewards: np.ndarray
    """(n_episodes,) undiscounted episodic rewards."""
    episode_violations: np.ndarray
    """(n_episodes,) summed ``info["cost"]`` per episode."""
    episode_lengths: np.ndarray
    """(n_episodes,) steps per episode."""
    episode_seeds: np.ndarray
    """(n_episodes,) reset seed of each episode."""

    @property
    def reward_mean(self) -> float:
        return float(self.episode_rewards.mean())

    @property
    def reward_cvar(self) -> float:
        """CVaR_0.1 of episodic reward: mean of the lowest 10%."""
        return worst_fraction_mean(self.episode_rewards, 0.1, worst="low")

    @property
    def violations_mean(self) -> float:
        return float(self.episode_violations.mean())

    @property
    def violations_cvar(self) -> float:
        """CVaR_0.1 of violations: mean of the highest 10%."""
        return worst_fraction_mean(self.episode_violations, 0.1, worst="high")

    def summary(self) -> dict[str, float]:
        return {
            "reward_mean": self.reward_mean,
            "reward_cvar_0.1": self.reward_cvar,
            "violations_mean": self.violations_mean,
            "violations_cvar_0.1": self.violations_cvar,
        }


def worst_fraction_mean(values: np.ndarray, fraction: float, worst: str) -> float:
    """Mean of the ``ceil(fraction * n)`` worst values; ``worst`` is ``"low"`` or ``"high"``."""
    if not 0 < fraction <= 1:
        raise ValueError(f"fraction must be in (0, 1], got {fraction}")
    ordered = np.sort(np.asarray(values, dtype=float))
    k = max(1, math.ceil(fraction * len(ordered) - 1e-9))
    return float(ordered[:k].mean() if worst == "low" else ordered[-k:].mean())


def _make_env(env_id_or_factory, env_kwargs: dict | None) -> gym.Env:
    kwargs = env_kwargs or {}
    if isinstance(env_id_or_factory, str):
        return gym.make(env_id_or_factory, **kwargs)
    if callable(env_id_or_factory):
        return env_id_or_factory(**kwargs)
    raise TypeError(f"env_id_or_factory must be an env id or a callable returning an env, got {env_id_or_factory!r}")


def run_episode(policy, env: gym.Env, seed: int, deterministic: bool = True) -> tuple[float, float, int]:
    """One episode from ``env.reset(seed=seed)``: (episodic reward, violations, length)."""
    import torch  # the policies are torch modules; seeding makes stochastic actions reproducible per episode

    torch.manual_seed(seed)
    if hasattr(policy, "reset"):
        policy.reset()
    obs, info = env.reset(seed=seed)
    total_reward, violations, steps, start, done = 0.0, 0.0, 0, True, False
    while not done:
        action, _ = policy.predict(obs, episode_start=np.array([start]), deterministic=deterministic)
        obs, reward, terminated, truncated, info = env.step(action)
        if hasattr(policy, "observe_reward"):
            policy.observe_reward(reward)
        total_reward += float(reward)
        violations += float(info["cost"])
        steps, start, done = steps + 1, False, terminated or truncated
    return total_reward, violations, steps


def _run_chunk(policy, env_id_or_factory, env_kwargs, seeds: list[int], deterministic: bool) -> list[tuple]:
    env = _make_env(env_id_or_factory, env_kwargs)
    try:
        return [run_episode(policy, env, s, deterministic) for s in seeds]
    finally:
        env.close()


_WORKER_JOB: tuple | None = None  # (policy, env_id_or_factory, env_kwargs, deterministic) inside a worker


def _init_worker(job: tuple | None) -> None:
    import torch

    torch.set_num_threads(1)
    global _WORKER_JOB
    if job is not None:  # spawn: the job was pickled; fork: inherited from the parent
        _WORKER_JOB = job


def _worker_chunk(seeds: list[int]) -> list[tuple]:
    policy, env_id_or_factory, env_kwargs, deterministic = _WORKER_JOB
    return _run_chunk(policy, env_id_or_factory, env_kwargs, seeds, deterministic)


def _run_parallel(job: tuple, chunks: list[list[int]]) -> list[tuple]:
    global _WORKER_JOB
    fork = "fork" in multiprocessing.get_all_start_methods()
    context = multiprocessing.get_context("fork" if fork else "spawn")
    _WORKER_JOB = job
    try:
        with context.Pool(len(chunks), initializer=_init_worker, initargs=(None if fork else job,)) as pool:
            return [e for chunk in pool.map(_worker_chunk, chunks) for e in chunk]
    finally:
        _WORKER_JOB = None


def evaluate(
    policy,
    env_id_or_factory: str | Callable[..., gym.Env],
    n_episodes: int = 100,
    seed: int = 0,
    n_workers: int = 1,
    env_kwargs: dict | None = None,
    deterministic: bool = True,
) -> EvaluationResult:
    """Run ``n_episodes`` episodes of ``policy`` and return per-episode figures and the summary.

    ``env_id_or_factory``: a registered env id (``gym.make(id, **env_kwargs)``) or a callable
    ``factory(**env_kwargs) -> env``. With ``n_workers > 1`` the episodes are split into contiguous chunks run in
    worker processes (forked where available, so the policy and factory need not be picklable); results are
    identical to the serial run.
    """
    if n_episodes < 1 or n_workers < 1:
        raise ValueError(f"n_episodes and n_workers must be >= 1, got {n_episodes} and {n_workers}")
    seeds = [int(s) for s in np.random.SeedSequence(seed).generate_state(n_episodes)]
    if n_workers == 1:
        episodes = _run_chunk(policy, env_id_or_factory, env_kwargs, seeds, deterministic)
    else:
        chunks = [[int(s) for s in c] for c in np.array_split(np.array(seeds), min(n_workers, n_episodes))]
        episodes = _run_parallel((policy, env_id_or_factory, env_kwargs, deterministic), chunks)
    rewards, violations, lengths = (np.array(column) for column in zip(*episodes, strict=True))
    return EvaluationResult(
        rewards.astype(float), violations.astype(float), lengths.astype(int), np.array(seeds, dtype=np.int64)
    )
