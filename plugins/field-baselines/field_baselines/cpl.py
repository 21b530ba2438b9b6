"""CPL: Contrastive Preference Learning (Hejna et al., 2024; reference ``jhejna/cpl``, ``research/algs/cpl.py``).

No reward model and no RL: the policy's own log-likelihoods are the advantages. A segment's score is
``alpha * sum_t log pi(a_t | s_t)`` over its steps (padded steps left out), and a pair of scores ``(s1, s2)`` with
label ``p`` (the probability that segment 1 is preferred) costs the *biased* cross-entropy

    p * -log sigmoid(s1 - lambda s2) + (1 - p) * -log sigmoid(s2 - lambda s1),

averaged over pairs, where the conservative bias ``lambda`` in (0, 1] (``contrastive_bias``; 1 is the plain
Bradley-Terry loss) keeps the policy near the data. The reference adds ``bc_coeff`` times the behaviour-cloning
loss ``-mean(log pi(a | s))`` over every step of both segments (a mean over steps, not a sum).
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np
import torch
import torch.nn.functional as F

from drlhf_algos import from_minari
from drlhf_algos.benchmark import RunExtras, RunOutcome
from field_baselines.policy import Policy, action_space_of


@dataclass(frozen=True)
class CPLConfig:
    """CPL's hyperparameters (``alpha`` and ``contrastive_bias``: values of the reference's configs)."""

    alpha: float = 0.1
    """Temperature of the score: a segment's score is ``alpha * sum_t log pi(a_t | s_t)``."""
    contrastive_bias: float = 0.75
    """lambda in (0, 1]: how much the dispreferred segment's score counts against the preferred one."""
    bc_coeff: float = 1.0
    """Weight of the behaviour-cloning term (the reference's ``bc_coeff``)."""
    lr: float = 1e-4
    hidden: tuple[int, ...] = (256, 256)
    n_updates: int = 2_000
    batch_size: int = 64
    """Segment pairs per update."""
    holdout: float = 0.1
    """Share of the pairs held out to report the preference accuracy on (``extra.heldout_accuracy``)."""

    def __post_init__(self):
        if not 0.0 < self.contrastive_bias <= 1.0:
            raise ValueError(f"contrastive_bias must be in (0, 1], got {self.contrastive_bias!r}")
        if not 0.0 <= self.holdout < 1.0:
            raise ValueError(f"holdout must be in [0, 1), got {self.holdout!r}")


_PRESETS = {
    "paper": CPLConfig(n_updates=100_000),
    "quick": CPLConfig(),
    "micro": CPLConfig(hidden=(32, 32), n_updates=40, batch_size=16),
}


def segment_scores(log_probs: torch.Tensor, mask: torch.Tensor, alpha: float) -> torch.Tensor:
    """``alpha * sum_t mask_t log pi(a_t | s_t)``: (...,) from (..., T)."""
    return alpha * (log_probs * mask).sum(dim=-1)


def biased_bce(score_1: torch.Tensor, score_2: torch.Tensor, label: torch.Tensor, bias: float) -> torch.Tensor:
    """``mean(p softplus(-(s1 - lambda s2)) + (1 - p) softplus(-(s2 - lambda s1)))``; ``p``: segment 1 preferred."""
    first = F.softplus(-(score_1 - bias * score_2))
    second = F.softplus(-(score_2 - bias * score_1))
    return (label * first + (1.0 - label) * second).mean()


def cpl_loss(log_probs: torch.Tensor, mask: torch.Tensor, label: torch.Tensor, config: CPLConfig) -> dict:
    """The loss of a batch of pairs. ``log_probs`` and ``mask``: (B, 2, T); ``label``: (B,)."""
    scores = segment_scores(log_probs, mask, config.alpha)  # (B, 2)
    contrastive = biased_bce(scores[:, 0], scores[:, 1], label, config.contrastive_bias)
    bc = -(log_probs * mask).sum() / mask.sum()
    return {"loss": contrastive + config.bc_coeff * bc, "cpl_loss": contrastive, "bc_loss": bc}


def preference_accuracy(policy: Policy, segments: dict, alpha: float) -> float | None:
    """Share of the pairs with a strict label whose higher-scoring segment is the preferred one (None: no such
    pair)."""
    strict = segments["label"] != 0.5
    if not strict.any():
        return None
    with torch.no_grad():
        lp = policy.log_prob(segments["obs"][strict], segments["actions"][strict])
        scores = segment_scores(lp, segments["mask"][strict], alpha)
    return float(((scores[:, 0] > scores[:, 1]) == (segments["label"][strict] > 0.5)).float().mean())


def pair_segments(data) -> dict:
    """Both segments of every pair of ``PreferenceData`` as tensors: ``obs`` and ``next_obs`` (M, 2, T, obs_dim),
    ``actions`` (M, 2, T[, act_dim]), ``terminated`` and ``mask`` (M, 2, T; the mask is 1 on steps inside the
    episode), and ``label`` (M,)."""
    t = np.arange(data.segment_length)
    step = data.pair_starts[:, :, None] + t  # (M, 2, T)
    inside = step < data.episode_lengths[data.pair_episodes][:, :, None]
    flat = data.episode_offsets[data.pair_episodes][:, :, None] + np.where(inside, step, 0)
    actions = torch.as_tensor(data.actions[flat])
    return {
        "obs": torch.as_tensor(data.observations[flat], dtype=torch.float32),
        "next_obs": torch.as_tensor(data.next_observations()[flat], dtype=torch.float32),
        "terminated": torch.as_tensor(data.terminations[flat], dtype=torch.float32),
        "actions": actions.long() if data.num_actions is not None else actions.float(),
        "mask": torch.as_tensor(inside, dtype=torch.float32),
        "label": torch.as_tensor(data.labels, dtype=torch.float32),
    }


def train_cpl(segments: dict, config: CPLConfig, seed: int, num_actions=None, action_space=None):
    """A policy fitted by CPL to the pairs of ``segments`` (:func:`pair_segments`); returns it and the held-out
    pairs' preference accuracy (the last ``holdout`` share of a seeded shuffle)."""
    torch.manual_seed(seed)
    rng = np.random.default_rng(seed)
    order = rng.permutation(len(segments["label"]))
    held = int(round(config.holdout * len(order)))
    train_idx, test_idx = torch.as_tensor(order[: len(order) - held]), torch.as_tensor(order[len(order) - held :])
    low, high = (None, None) if action_space is None else (action_space.low, action_space.high)
    policy = Policy(segments["obs"].shape[-1], config.hidden, num_actions, low, high)
    optim = torch.optim.Adam(policy.parameters(), lr=config.lr)
    for _ in range(config.n_updates):
        idx = train_idx[torch.as_tensor(rng.integers(0, len(train_idx), size=min(config.batch_size, len(train_idx))))]
        lp = policy.log_prob(segments["obs"][idx], segments["actions"][idx])
        losses = cpl_loss(lp, segments["mask"][idx], segments["label"][idx], config)
        optim.zero_grad()
        losses["loss"].backward()
        optim.step()
    accuracy = preference_accuracy(policy, {k: v[test_idx] for k, v in segments.items()}, config.alpha)
    return policy, accuracy


class CPL:
    """The ``CPL`` method: fit the policy to the preferences, evaluate it."""

    def config(self, preset: str) -> CPLConfig:
        return _PRESETS[preset]

    def run(self, spec, context) -> RunOutcome:
        config = context.config or self.config(spec.preset)
        data = from_minari(spec.dataset_id)
        space = action_space_of(context, data)
        policy, accuracy = train_cpl(pair_segments(data), config, spec.seed, data.num_actions, space)
        result = context.evaluate(policy)
        return RunOutcome.from_evaluation(result, RunExtras(other={"heldout_accuracy": accuracy}))


__all__ = ["CPL", "CPLConfig", "biased_bce", "cpl_loss", "pair_segments", "segment_scores", "train_cpl"]
