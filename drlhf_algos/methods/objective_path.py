"""Whether a run did what its objective says: the exact reference's prescribed path beside the paths it took.

On a grid (one-hot observations, discrete actions) :func:`objective_path` solves the run's objective exactly on the
dataset's empirical MDP (:mod:`drlhf_algos.reference`) for the reward its learner trained on
(:func:`training_rewards`), and checks each recorded evaluation path against it: a path *follows* where every step
is an outcome the data gives to an action the objective prescribes there. The record goes into ``result.json`` as
``extra["objective_path"]``; ``drlhf report`` shows the mean of ``followed`` as "Followed its objective". For
static CVaR it also holds the exact threshold b at each decision of the prescribed path (b0 first).
"""

from __future__ import annotations

import numpy as np

from drlhf_algos.reference import EmpiricalMDP, follows, nominal_path, path_distribution, solve

N_PATHS = 5
"""Most probable prescribed paths kept in the record (with their probabilities under the data's noise)."""


def training_rewards(config, data, labels, normaliser) -> tuple[np.ndarray, np.ndarray, str]:
    """Per-transition reward mean and std (N,) the offline learner of ``config`` (a MethodConfig) trains on, and
    their name: the true rewards (no reward config), else the relabelled mean mapped by ``normaliser``, with the
    std on the same scale where the learner samples rewards (``sample_rewards``) and 0 where it takes the mean."""
    if config.reward is None:
        return np.asarray(data.privileged.rewards, float), np.zeros(data.num_transitions), "true"
    mean = np.asarray(labels.mean, float)
    scale = 1.0 if normaliser is None else normaliser.scale
    mean = mean if normaliser is None else np.asarray(normaliser(mean), float)
    if config.sample_rewards:
        return mean, np.asarray(labels.std, float) / scale, "learned Gaussian"
    return mean, np.zeros_like(mean), "learned mean"


def cell_positions(labels: list[int], n_cols: int) -> list[list[float]]:
    """Cell labels as the ``[x, y]`` cell centres runs record (``PathRecorder``)."""
    return [[label % n_cols + 0.5, label // n_cols + 0.5] for label in labels]


def cell_labels(positions: list[list[float]], n_cols: int) -> list[int]:
    """Recorded ``[x, y]`` cell centres as cell labels (row * n_cols + col)."""
    return [int(y) * n_cols + int(x) for x, y in positions]


def prescribed_policy(dataset, mean, std, offline):
    """(empirical MDP, exact optimal policy) of the learner config ``offline``'s objective (``objective``,
    ``cvar_alpha``, ``gamma``; CQL, which has no ``objective``, is the expectation) under rewards ``mean``/``std``."""
    mdp = EmpiricalMDP.from_dataset(dataset, mean, offline.gamma, reward_std=std)
    return mdp, solve(mdp, getattr(offline, "objective", "expectation"), getattr(offline, "cvar_alpha", 1.0))


def objective_path(dataset, mean, std, reward: str, offline, trajectories, geometry, solved=None) -> dict | None:
    """The record described in the module docstring, or None off a grid; ``trajectories`` are the recorded
    ``[x, y]`` paths, ``solved`` a :func:`prescribed_policy` already computed for the same inputs."""
    if geometry is None or geometry.get("kind") != "grid" or not dataset.discrete:
        return None
    mdp, policy = solved or prescribed_policy(dataset, mean, std, offline)
    objective = getattr(offline, "objective", "expectation")
    n_cols = int(geometry["n_cols"])
    followed = [follows(policy, mdp, cell_labels(path, n_cols)) for path in trajectories or []]
    paths, thresholds = path_distribution(policy, mdp)[:N_PATHS], []
    nominal = nominal_path(policy, mdp, thresholds)
    return {
        "objective": objective,
        "reward": reward,
        "cvar_alpha": getattr(offline, "cvar_alpha", None) if objective != "expectation" else None,
        "value": policy.value(mdp),
        "converged": bool(policy.converged),
        "prescribed_path": cell_positions(nominal, n_cols),
        "thresholds": thresholds if objective == "static_cvar" else None,
        "prescribed_paths": [{"path": cell_positions(p, n_cols), "probability": q} for p, q in paths],
        "followed": followed,
        "followed_fraction": float(np.mean(followed)) if followed else None,
    }


__all__ = ["cell_labels", "cell_positions", "objective_path", "prescribed_policy", "training_rewards"]
