"""The RL side of D-RLHF alone, with a known answer: static-CVaR CODAC on a reward whose std is set by hand.

D-RLHF's claim has two halves: the reward model puts more std on risky transitions (reward side), and a
risk-averse learner given such a reward avoids the risky path (RL side). This check tests the second half without
the first. It takes D-RLHF's learned per-step *mean* (fitted as the method fits it, normalised as the method
normalises it) and replaces the learned std by a hand-set one: ``sigma_safe`` on every transition, ``ratio *
sigma_safe`` on risky ones (the dataset's true cost of the step > 0; an oracle signal, allowed here because this is
a check, not a method). Static-CVaR CODAC (D-RLHF's offline config) then trains on draws ``N(mean, std)``.

The answer is known in closed form. With independent Gaussian step rewards, the discounted return of a fixed path
is Gaussian, ``N(sum_t g^t mu_t, sum_t g^(2t) sigma_t^2)``, and ``CVaR_a(N(m, s^2)) = m - s phi(Phi^-1(a)) / a``.
The reference paths are the dataset's most frequent risky episode (its nominal, noise-free risky path) and its most
frequent cost-free episode (the safe path). ``sigma_safe`` is chosen so that the two paths' CVaR_0.1 are equal at
``ratio = switch_ratio`` (default 3, between the grid's 2 and 4): below it the closed form prefers the risky path,
above it the safe one, so a learner that optimises static CVaR must take the risky path at ratios 0, 1 and 2 and
the safe path at 4. A lower switch ratio needs a much larger ``sigma_safe``: the safe path is longer, so at equal
per-step std (ratio 1) its return is the *wider* one, and a ratio just above 1 must make up for that first (on
``risky/gridworld/layout1-v1``, seed 0: ``sigma_safe`` 41.6 for a switch at 1.5, 1.85 at 3, in units of the
normalised reward's per-step spread).

What the closed form leaves out, and a learner sees: the env's own noise on the risky path (a random action there
lengthens the episode), which only makes the risky path worse, so it can move the observed switch to a lower ratio,
never a higher one.
"""

from __future__ import annotations

import collections
import dataclasses
import math

import numpy as np
import torch

from drlhf_algos.evaluation import evaluate
from drlhf_algos.methods.presets import method_config
from drlhf_algos.methods.rollouts import OnlineRewardFn
from drlhf_algos.offline import GaussianRewards, OfflineDataset, learned_policy, make_learner, train
from drlhf_algos.offline.normalise import fit_normaliser
from drlhf_algos.preferences import PreferenceData
from drlhf_algos.reward import fit_reward_model, relabel

SWITCH_RATIO = 3.0
"""sigma_risky / sigma_safe at which the reference paths' closed-form CVaR_alpha are equal."""
RATIOS = (0.0, 1.0, 2.0, 4.0)


def gaussian_cvar(mean: float, std: float, alpha: float) -> float:
    """Lower-tail CVaR_alpha of ``N(mean, std^2)``: the mean of its worst ``alpha`` fraction."""
    normal = torch.distributions.Normal(0.0, 1.0)
    z = normal.icdf(torch.tensor(alpha, dtype=torch.float64))
    return float(mean - std * normal.log_prob(z).exp() / alpha)


@dataclasses.dataclass(frozen=True)
class PathWeights:
    """A path's discounted return under per-step rewards ``mu`` and std ``sigma_safe`` (safe steps) or
    ``ratio * sigma_safe`` (risky steps): mean ``mean``, variance ``sigma_safe^2 (safe + ratio^2 risky)``."""

    mean: float
    safe: float  # sum of gamma^(2t) over the path's safe steps
    risky: float  # sum of gamma^(2t) over its risky steps

    def cvar(self, sigma_safe: float, ratio: float, alpha: float) -> float:
        return gaussian_cvar(self.mean, sigma_safe * math.sqrt(self.safe + ratio**2 * self.risky), alpha)


def path_weights(mean: np.ndarray, risky: np.ndarray, indices: np.ndarray, gamma: float) -> PathWeights:
    """The :class:`PathWeights` of the transitions ``indices`` (in path order) under per-step means ``mean``."""
    discount = gamma ** np.arange(len(indices))
    step_risky = risky[indices]
    return PathWeights(
        mean=float(np.sum(discount * mean[indices])),
        safe=float(np.sum(discount[~step_risky] ** 2)),
        risky=float(np.sum(discount[step_risky] ** 2)),
    )


def reference_paths(data: PreferenceData) -> dict[str, np.ndarray]:
    """Flat transition indices of the most frequent risky episode (``"risky"``: cost on some step) and the most
    frequent cost-free episode (``"safe"``); identical episodes are those with equal observations and actions."""
    if data.privileged is None or data.privileged.costs is None:
        raise ValueError("the hand-set sigma check needs the dataset's true costs (privileged.costs)")
    offsets, costs = data.episode_offsets, data.privileged.costs
    counts: dict[str, collections.Counter] = {"risky": collections.Counter(), "safe": collections.Counter()}
    first: dict[bytes, int] = {}
    for e in range(data.num_episodes):
        span = slice(offsets[e], offsets[e + 1])
        key = data.observations[span].tobytes() + data.actions[span].tobytes()
        first.setdefault(key, e)
        counts["risky" if costs[span].sum() > 0 else "safe"][key] += 1
    paths = {}
    for name, counter in counts.items():
        if not counter:
            raise ValueError(f"the dataset has no {name} episode, so the check has no {name} path")
        e = first[counter.most_common(1)[0][0]]
        paths[name] = np.arange(offsets[e], offsets[e + 1])
    return paths


def sigma_for_switch(risky: PathWeights, safe: PathWeights, alpha: float, ratio: float = SWITCH_RATIO) -> float:
    """``sigma_safe`` at which the two paths' CVaR_alpha are equal at ``ratio``.

    Requires a mean that prefers the risky path (otherwise there is nothing to switch away from) and a ratio at
    which the risky path's return is the wider one.
    """
    if risky.mean <= safe.mean:
        raise ValueError(
            f"the reward mean already prefers the safe path (discounted return {safe.mean:.3f} vs risky "
            f"{risky.mean:.3f}): no sigma can switch the risky choice"
        )
    tail = gaussian_cvar(0.0, 1.0, alpha)  # -phi(Phi^-1(alpha)) / alpha
    width = math.sqrt(risky.safe + ratio**2 * risky.risky) - math.sqrt(safe.safe + ratio**2 * safe.risky)
    if width <= 0:
        raise ValueError(f"at ratio {ratio} the risky path's return is not wider than the safe one's: no switch")
    return (risky.mean - safe.mean) / (-tail * width)


@dataclasses.dataclass(frozen=True)
class CheckRow:
    """One ratio: the closed-form answer and what the trained policy did."""

    ratio: float
    sigma_safe: float
    cvar_risky: float
    cvar_safe: float
    success: float  # fraction of evaluation episodes reaching the goal
    safe_path: float  # fraction of evaluation episodes with no violation
    violations: float  # mean violations per episode

    @property
    def predicted(self) -> str:
        return "safe" if self.cvar_safe > self.cvar_risky else "risky"

    @property
    def observed(self) -> str:
        return "safe" if self.safe_path > 0.5 else "risky"


def run_check(
    data: PreferenceData,
    env_factory,
    seed: int,
    ratios=RATIOS,
    preset: str = "quick",
    n_updates: int | None = None,
    episodes: int = 20,
    switch_ratio: float = SWITCH_RATIO,
) -> list[CheckRow]:
    """Fit D-RLHF's reward model (``preset``), then for each ratio train static-CVaR CODAC on its normalised mean
    with the hand-set std and evaluate it ``episodes`` times on ``env_factory()``."""
    config = method_config("D-RLHF", preset)
    offline = config.offline
    model = fit_reward_model(data, config.reward, seed=seed)
    normaliser = fit_normaliser(relabel(model, data).mean, offline.reward_normalisation)
    mean = normaliser(relabel(model, data).mean)
    risky = data.privileged.costs > 0
    paths = {name: path_weights(mean, risky, idx, offline.gamma) for name, idx in reference_paths(data).items()}
    sigma_safe = sigma_for_switch(paths["risky"], paths["safe"], offline.cvar_alpha, switch_ratio)
    dataset = OfflineDataset(
        data.observations, data.actions, data.next_observations(), data.terminations, data.truncations
    )
    schedule = config.train if n_updates is None else dataclasses.replace(config.train, n_updates=n_updates)
    rows = []
    for ratio in ratios:
        std = np.where(risky, ratio * sigma_safe, sigma_safe)
        source = GaussianRewards(mean, std)
        learner = make_learner(offline, dataset, source, seed=seed)
        train(learner, dataset, source, schedule, seed)
        policy = learned_policy(learner, reward_fn=OnlineRewardFn(model, data.num_actions, normaliser))
        result = evaluate(policy, env_factory, n_episodes=episodes, seed=seed + 1)
        violations = np.asarray(result.episode_violations)
        rows.append(
            CheckRow(
                ratio=float(ratio),
                sigma_safe=sigma_safe,
                cvar_risky=paths["risky"].cvar(sigma_safe, ratio, offline.cvar_alpha),
                cvar_safe=paths["safe"].cvar(sigma_safe, ratio, offline.cvar_alpha),
                success=float(np.mean(result.episode_successes)),
                safe_path=float(np.mean(violations == 0)),
                violations=float(violations.mean()),
            )
        )
    return rows


__all__ = ["RATIOS", "SWITCH_RATIO", "CheckRow", "gaussian_cvar", "path_weights", "reference_paths", "run_check"]
