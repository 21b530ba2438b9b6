"""The empirical MDP of a discrete offline dataset, and the return supports the exact solvers share.

States are the dataset's observations (one-hot rows, or one integer column), labelled by the one's position (or the
integer), so that a path is a list of the labels a run's observations carry. Each transition of the dataset is one
equally likely outcome of its (state, action): outcomes with the same next state and termination flag are merged,
with probability ``count / N(s, a)``. An outcome's per-step reward is Gaussian, ``N(mean, std^2)``: ``mean`` is the
mean of its transitions' reward means and ``std^2`` the mean of their variances plus the variance of their means
(the first two moments of what a learner sampling those transitions sees; 0 for true rewards, which are fixed
per outcome). Terminal outcomes end the return (the learners' ``1 - terminal`` bootstrap); a truncated transition
is an ordinary one. Actions a state never takes in the data are unavailable there: a conservative learner pushes
them down, and the data says nothing of where they lead. A state seen only as a (non-terminal) next state has no
action and return 0.
"""

from __future__ import annotations

import dataclasses

import numpy as np

from drlhf_algos.offline.data import OfflineDataset


def state_labels(observations: np.ndarray) -> np.ndarray:
    """Integer label of each observation row: the one's index of a one-hot row, or the value of one integer column."""
    obs = np.asarray(observations)
    if obs.ndim == 2 and obs.shape[1] == 1 and np.all(obs == np.round(obs)) and obs.min() >= 0:
        return obs[:, 0].astype(np.int64)
    if obs.ndim == 2 and np.isin(obs, (0.0, 1.0)).all() and (obs.sum(1) == 1).all():
        return obs.argmax(1).astype(np.int64)
    raise ValueError(
        f"the exact reference needs one-hot or integer-index observations; got rows of shape {obs.shape[1:]} that "
        "are neither"
    )


@dataclasses.dataclass(frozen=True)
class EmpiricalMDP:
    """Outcome arrays (O,) of an empirical MDP with S states and A actions; see the module docstring."""

    labels: np.ndarray  # (S,) observation label of each state index
    available: np.ndarray  # (S, A) bool: the data takes the action there
    state: np.ndarray  # (O,) state index of the outcome's (s, a)
    action: np.ndarray  # (O,)
    next_state: np.ndarray  # (O,) state index of s' (the terminal cell too: paths end there)
    terminal: np.ndarray  # (O,) bool: the return ends after this outcome
    prob: np.ndarray  # (O,) P(outcome | s, a)
    reward_mean: np.ndarray  # (O,)
    reward_std: np.ndarray  # (O,)
    start: int  # state index of the most frequent episode start
    gamma: float
    horizon: int  # longest episode in the data: paths are followed at most this many steps

    @property
    def n_states(self) -> int:
        return len(self.labels)

    @property
    def n_actions(self) -> int:
        return self.available.shape[1]

    def index(self, label: int) -> int | None:
        """The state index of an observation label, or None for a label the data never shows."""
        found = np.flatnonzero(self.labels == label)
        return int(found[0]) if len(found) else None

    def outcomes(self, s: int, a: int) -> np.ndarray:
        """Indices of the outcomes of (s, a)."""
        return np.flatnonzero((self.state == s) & (self.action == a))

    @classmethod
    def from_dataset(
        cls, dataset: OfflineDataset, reward_mean, gamma: float, reward_std=None, n_actions: int | None = None
    ) -> EmpiricalMDP:
        """The MDP of ``dataset`` (discrete actions) under per-transition reward means and stds (N,)."""
        if not dataset.discrete:
            raise ValueError("the exact reference needs a discrete action space")
        n = len(dataset)
        mean = _per_transition("reward_mean", reward_mean, n)
        std = np.zeros(n) if reward_std is None else _per_transition("reward_std", reward_std, n)
        obs, nxt = state_labels(dataset.observations), state_labels(dataset.next_observations)
        labels = np.unique(np.concatenate([obs, nxt]))
        s, s_next = np.searchsorted(labels, obs), np.searchsorted(labels, nxt)
        n_actions = n_actions or dataset.action_dim
        keys = np.stack([s, dataset.actions, s_next, dataset.terminals.astype(np.int64)], axis=1)
        groups, inverse, counts = np.unique(keys, axis=0, return_inverse=True, return_counts=True)
        inverse = inverse.reshape(-1)
        m = np.bincount(inverse, mean) / counts
        second = np.bincount(inverse, std**2 + mean**2) / counts
        pair = groups[:, 0] * n_actions + groups[:, 1]
        totals = np.bincount(pair, counts, minlength=len(labels) * n_actions)
        available = (totals > 0).reshape(len(labels), n_actions)
        starts = s[np.concatenate([[0], np.flatnonzero(dataset.episode_ends[:-1]) + 1])]
        lengths = np.diff(np.concatenate([[-1], np.flatnonzero(dataset.episode_ends)]))
        return cls(
            labels=labels,
            available=available,
            state=groups[:, 0],
            action=groups[:, 1],
            next_state=groups[:, 2],
            terminal=groups[:, 3].astype(bool),
            prob=counts / totals[pair],
            reward_mean=m,
            reward_std=np.sqrt(np.maximum(second - m**2, 0.0)),
            start=int(np.bincount(starts).argmax()),
            gamma=float(gamma),
            horizon=int(lengths.max()),
        )


def _per_transition(name: str, values, n: int) -> np.ndarray:
    values = np.asarray(values, dtype=np.float64)
    if values.shape != (n,) or not np.all(np.isfinite(values)):
        raise ValueError(f"{name} must be a finite array of shape ({n},), got shape {values.shape}")
    return values


def _extreme_return(mdp: EmpiricalMDP, reward: np.ndarray, low: bool) -> float:
    """The smallest (``low``) or largest return of at most ``horizon`` steps from any state, with per-outcome
    rewards ``reward`` (O,): finite-horizon value iteration over every action and outcome."""
    sign = 1.0 if low else -1.0
    pair = mdp.state * mdp.n_actions + mdp.action
    v = np.zeros(mdp.n_states)
    for _ in range(mdp.horizon):
        best = np.full(mdp.n_states * mdp.n_actions, np.inf)
        np.minimum.at(best, pair, sign * (reward + mdp.gamma * ~mdp.terminal * v[mdp.next_state]))
        v = np.where(mdp.available.any(1), sign * best.reshape(mdp.available.shape).min(1), 0.0)
    return float(v.min() if low else v.max())


def return_support(mdp: EmpiricalMDP, n_atoms: int) -> np.ndarray:
    """A uniform grid (n_atoms,) over the returns of at most ``horizon`` steps, rewards within 6 stds of their mean.

    The bounds are the smallest and largest such return from any state, widened by 1% of the span; a loop longer
    than the horizon can go beyond them, and the solvers fold such mass onto the end atoms.
    """
    lo = min(_extreme_return(mdp, mdp.reward_mean - 6 * mdp.reward_std, low=True), 0.0)
    hi = max(_extreme_return(mdp, mdp.reward_mean + 6 * mdp.reward_std, low=False), 0.0)
    pad = 0.01 * (hi - lo) + 1e-3
    return np.linspace(lo - pad, hi + pad, n_atoms)
