"""Synthetic Bradley-Terry preference data with a known reward, for tests, benchmarks and sanity checks.

Observations are i.i.d. standard normal per step, actions uniform in [-1, 1]; the true per-step reward is
``r(s, a) = scale * tanh(s @ w) + 0.1 * a.sum()`` with ``w`` a random unit vector. Pairs of segments are drawn
uniformly; labels follow the Bradley-Terry model on the true segment returns: Bernoulli draws (``"bernoulli"``),
the probabilities themselves (``"soft"``), or the deterministic winner (``"hard"``).
"""

from __future__ import annotations

import dataclasses

import numpy as np

from drlhf_algos.preferences.data import PreferenceData, PrivilegedSignals

__all__ = ["synthetic_preferences", "true_segment_returns"]


def true_segment_returns(data: PreferenceData, episodes: np.ndarray, starts: np.ndarray) -> np.ndarray:
    """Sums of the privileged true rewards over the given segments (real steps only)."""
    steps = np.asarray(starts)[:, None] + np.arange(data.segment_length)
    ep_len = data.episode_lengths[episodes][:, None]
    flat = data.episode_offsets[episodes][:, None] + np.minimum(steps, ep_len - 1)
    return (data.privileged.rewards[flat] * (steps < ep_len)).sum(1)


def synthetic_preferences(
    num_episodes: int = 40,
    episode_length: int = 20,
    segment_length: int = 5,
    num_pairs: int = 400,
    obs_dim: int = 4,
    act_dim: int = 2,
    labels: str = "bernoulli",
    reward_scale: float = 1.0,
    seed: int = 0,
) -> PreferenceData:
    """A :class:`PreferenceData` whose ``privileged.rewards`` are the true per-step rewards."""
    rng = np.random.default_rng(seed)
    n = num_episodes * episode_length
    observations = rng.standard_normal((n, obs_dim)).astype(np.float32)
    actions = rng.uniform(-1, 1, (n, act_dim)).astype(np.float32)
    w = rng.standard_normal(obs_dim)
    rewards = reward_scale * np.tanh(observations @ (w / np.linalg.norm(w))) + 0.1 * actions.sum(1)
    lengths = np.full(num_episodes, episode_length, dtype=np.int64)
    terminations = np.zeros(n, dtype=bool)
    terminations[episode_length - 1 :: episode_length] = True
    pair_episodes = rng.integers(0, num_episodes, (num_pairs, 2))
    pair_starts = rng.integers(0, max(episode_length - segment_length, 0) + 1, (num_pairs, 2))
    data = PreferenceData(
        observations=observations,
        actions=actions,
        episode_lengths=lengths,
        terminations=terminations,
        truncations=np.zeros(n, dtype=bool),
        pair_episodes=pair_episodes,
        pair_starts=pair_starts,
        segment_length=segment_length,
        labels=np.full(num_pairs, 0.5),
        annotators=np.zeros(num_pairs, dtype=np.int64),
        annotator_specs=({"name": "bradley_terry", "params": {"labels": labels}},),
        privileged=PrivilegedSignals(rewards=rewards.astype(np.float64)),
    )
    r1 = true_segment_returns(data, pair_episodes[:, 0], pair_starts[:, 0])
    r2 = true_segment_returns(data, pair_episodes[:, 1], pair_starts[:, 1])
    p = 1.0 / (1.0 + np.exp(r2 - r1))
    if labels == "bernoulli":
        y = (rng.random(num_pairs) < p).astype(np.float64)
    elif labels == "soft":
        y = p
    elif labels == "hard":
        y = np.where(r1 == r2, 0.5, (r1 > r2).astype(np.float64))
    else:
        raise ValueError(f"labels: expected 'bernoulli', 'soft' or 'hard', got {labels!r}")
    return dataclasses.replace(data, labels=y)
