"""Evaluate a policy the way the paper reports it: mean and CVaR_0.1 of episodic reward and of violations.

Episodic reward is the undiscounted sum of env rewards; episodic violations the sum of ``info["cost"]`` over the
steps (the number of steps spent in a risky region). CVaR_0.1 is the mean of the worst 10% of episodes: the
lowest rewards, and the highest violations (ceil(0.1 n) episodes; the worst 10 of 100).

Episode i is reset with seed ``SeedSequence(seed).generate_state(n_episodes)[i]`` and, for stochastic actions,
torch's generator is seeded with the same number, so every episode is the same whichever worker runs it:
``n_workers > 1`` gives exactly the serial results. Policies follow SB3's ``predict`` (with ``episode_start``),
get ``reset()`` at each episode start if they have it, and ``observe_reward(r)`` after each step if they have it
(the static-CVaR policy's threshold update). Where the env reports ``info["success"]``, each episode's last value
is kept and the result carries a success rate. A policy with an ``obs_dim`` (the learned ones) is checked against
the env's observation space first: a mismatch (a Discrete env given to a policy trained on ``from_minari``'s one-hot
observations, say) is one ``ValueError`` naming the flattening to use (:func:`drlhf_algos.dataset_env`).

An action the env refuses (the risky envs refuse non-finite actions, and on the Gridworld non-integral or
out-of-range ones, in their own ``step``), and a non-finite action for a continuous action space of any env,
stop the evaluation with an :class:`InvalidActionError` naming the policy, the episode and the step: a policy that
outputs NaN must not be scored (MuJoCo runs NaN as zero control, which looks like the safest policy).
"""

from __future__ import annotations

import math
import multiprocessing
from collections.abc import Callable
from dataclasses import dataclass
from typing import Any, NamedTuple

import gymnasium as gym
import numpy as np

from drlhf_algos.dataset_env import observation_mismatch


class EpisodeRecord(NamedTuple):
    """What one evaluation episode gives."""

    reward: float
    """Undiscounted sum of env rewards."""
    violations: float
    """Sum of ``info["cost"]`` over the steps."""
    length: int
    """Steps."""
    success: bool | None
    """``info["success"]`` of the last step, or None when the env does not report it."""


class InvalidActionError(ValueError):
    """A policy produced an action the env cannot take; the message names the policy, episode, step and value."""


def policy_name(policy) -> str:
    """``module:QualName`` of a policy's class: how errors name it."""
    return f"{type(policy).__module__}:{type(policy).__qualname__}"


def _step(policy, env: gym.Env, action, episode: int, step: int):
    """``env.step(action)``, with a refused or non-finite action reported as the policy's."""
    env_id = env.spec.id if env.spec is not None else type(env.unwrapped).__name__
    where = f"policy {policy_name(policy)} at step {step} of evaluation episode {episode} in {env_id}"
    if isinstance(env.action_space, gym.spaces.Box):
        values = np.asarray(action, dtype=np.float64) if np.asarray(action).dtype.kind in "biuf" else None
        if values is None or not np.isfinite(values).all():
            raise InvalidActionError(f"{where}: non-finite action {action!r:.80}")
    try:
        return env.step(action)
    except (ValueError, TypeError) as err:
        raise InvalidActionError(f"{where}: {err}") from err


StepHook = Callable[[int, Any, dict], None]
"""``hook(episode_index, observation, info)``, called after ``reset`` and after every step of an episode."""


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
    episode_successes: np.ndarray | None = None
    """(n_episodes,) bool ``info["success"]`` at each episode's end; None unless the env reports it every episode."""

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

    @property
    def success_rate(self) -> float | None:
        """Share of episodes that ended in success, or None when the env does not report it."""
        return None if self.episode_successes is None else float(self.episode_successes.mean())

    def summary(self) -> dict[str, float]:
        """The paper's four figures, plus ``success_rate`` when the env reports success."""
        out = {
            "reward_mean": self.reward_mean,
            "reward_cvar_0.1": self.reward_cvar,
            "violations_mean": self.violations_mean,
            "violations_cvar_0.1": self.violations_cvar,
        }
        if self.episode_successes is not None:
            out["success_rate"] = self.success_rate
        return out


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


def run_episode(
    policy, env: gym.Env, seed: int, deterministic: bool = True, on_step: StepHook | None = None, index: int = 0
) -> EpisodeRecord:
    """One episode from ``env.reset(seed=seed)``; ``on_step(index, obs, info)`` sees every observation."""
    import torch  # the policies are torch modules; seeding makes stochastic actions reproducible per episode

    torch.manual_seed(seed)
    if hasattr(policy, "reset"):
        policy.reset()
    obs, info = env.reset(seed=seed)
    if on_step is not None:
        on_step(index, obs, info)
    total_reward, violations, steps, start, done = 0.0, 0.0, 0, True, False
    while not done:
        action, _ = policy.predict(obs, episode_start=np.array([start]), deterministic=deterministic)
        obs, reward, terminated, truncated, info = _step(policy, env, action, index, steps)
        if hasattr(policy, "observe_reward"):
            policy.observe_reward(reward)
        if on_step is not None:
            on_step(index, obs, info)
        total_reward += float(reward)
        violations += float(info["cost"])
        steps, start, done = steps + 1, False, terminated or truncated
    success = bool(info["success"]) if "success" in info else None
    return EpisodeRecord(total_reward, violations, steps, success)


def check_observations(policy, env: gym.Env) -> None:
    """A one-line ``ValueError`` when ``env``'s observations are not what ``policy`` (with an ``obs_dim``) takes."""
    obs_dim = getattr(policy, "obs_dim", None)
    if isinstance(obs_dim, int) and (reason := observation_mismatch(env.observation_space, obs_dim)) is not None:
        name = env.spec.id if env.spec is not None else type(env.unwrapped).__name__
        raise ValueError(f"{name}: {reason}")


def _run_chunk(policy, env_id_or_factory, env_kwargs, seeds, deterministic: bool, on_step=None) -> list[EpisodeRecord]:
    env = _make_env(env_id_or_factory, env_kwargs)
    try:
        check_observations(policy, env)
        return [run_episode(policy, env, s, deterministic, on_step, i) for i, s in enumerate(seeds)]
    finally:
        env.close()


_WORKER_JOB: tuple | None = None  # (policy, env_id_or_factory, env_kwargs, deterministic) inside a worker


def _init_worker(job: tuple | None) -> None:
    import torch

    torch.set_num_threads(1)
    global _WORKER_JOB
    if job is not None:  # spawn: the job was pickled; fork: inherited from the parent
        _WORKER_JOB = job


def _worker_chunk(seeds: list[int]) -> list[EpisodeRecord]:
    policy, env_id_or_factory, env_kwargs, deterministic = _WORKER_JOB
    return _run_chunk(policy, env_id_or_factory, env_kwargs, seeds, deterministic)


def _run_parallel(job: tuple, chunks: list[list[int]]) -> list[EpisodeRecord]:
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
    on_step: StepHook | None = None,
) -> EvaluationResult:
    """Run ``n_episodes`` episodes of ``policy`` and return per-episode figures and the summary.

    ``env_id_or_factory``: a registered env id (``gym.make(id, **env_kwargs)``) or a callable
    ``factory(**env_kwargs) -> env``. With ``n_workers > 1`` the episodes are split into contiguous chunks run in
    worker processes (forked where available, so the policy and factory need not be picklable); results are
    identical to the serial run. ``on_step(episode_index, obs, info)`` (serial runs only) sees every observation
    of every episode, e.g. to record paths of exactly the evaluated episodes.
    """
    if n_episodes < 1 or n_workers < 1:
        raise ValueError(f"n_episodes and n_workers must be >= 1, got {n_episodes} and {n_workers}")
    if on_step is not None and n_workers > 1:
        raise ValueError("on_step runs in this process: use n_workers=1 with it")
    seeds = [int(s) for s in np.random.SeedSequence(seed).generate_state(n_episodes)]
    if n_workers == 1:
        episodes = _run_chunk(policy, env_id_or_factory, env_kwargs, seeds, deterministic, on_step)
    else:
        chunks = [[int(s) for s in c] for c in np.array_split(np.array(seeds), min(n_workers, n_episodes))]
        episodes = _run_parallel((policy, env_id_or_factory, env_kwargs, deterministic), chunks)
    successes = [e.success for e in episodes]
    return EvaluationResult(
        np.array([e.reward for e in episodes], dtype=float),
        np.array([e.violations for e in episodes], dtype=float),
        np.array([e.length for e in episodes], dtype=int),
        np.array(seeds, dtype=np.int64),
        None if None in successes else np.array(successes, dtype=bool),
    )
