"""The paths an exact policy takes from the start state, and whether a recorded path is one of them.

A policy here is one of :mod:`.objectives`' or :mod:`.static_cvar`'s: ``start(mdp)`` gives its context (the
static-CVaR threshold b0, else None), ``action_scores(s, context)`` its scores (A,) and ``advance(context, r)`` the
context after a step with mean reward r. Paths are lists of observation labels, start included, as a run's
observations carry them (:func:`~.mdp.state_labels`).
"""

from __future__ import annotations

import numpy as np

from .mdp import EmpiricalMDP

TOLERANCE = 1e-6
"""Actions whose score is within this of the best one count as prescribed too (exact ties of the objective)."""
MAX_UNJUDGED = 2
"""Steps of one path that :func:`follows` may leave unjudged (noise outcomes the data did not record); more is
unlikely noise (a random action is rare), so such a path does not follow."""


def _prescribed(policy, s: int, context, tolerance: float) -> np.ndarray:
    scores = policy.action_scores(s, context)
    return np.flatnonzero(scores >= scores.max() - tolerance)


def nominal_path(policy, mdp: EmpiricalMDP, contexts: list | None = None) -> list[int]:
    """The path with the env's noise off: the policy's action (the first of equal scores), then the most frequent
    outcome of it, until a terminal outcome, a state without actions, or ``mdp.horizon`` steps. ``contexts``, if
    given, receives the policy's context at each state it acts in (the static-CVaR threshold, else None)."""
    s, context, path = mdp.start, policy.start(mdp), [int(mdp.labels[mdp.start])]
    for _ in range(mdp.horizon):
        if contexts is not None:
            contexts.append(context)
        if not mdp.available[s].any():
            break
        a = int(np.argmax(policy.action_scores(s, context)))
        found = mdp.outcomes(s, a)
        o = found[np.argmax(mdp.prob[found])]
        path.append(int(mdp.labels[mdp.next_state[o]]))
        if mdp.terminal[o]:
            break
        s, context = int(mdp.next_state[o]), policy.advance(context, mdp.reward_mean[o])
    return path


def path_distribution(policy, mdp: EmpiricalMDP, min_probability: float = 1e-4) -> list[tuple[list[int], float]]:
    """The paths of the policy under the empirical MDP's noise, most probable first, with their probabilities.

    Branches are followed to the horizon; those below ``min_probability`` are dropped, so the probabilities add
    up to the mass of the paths kept."""
    frontier = [([int(mdp.labels[mdp.start])], mdp.start, policy.start(mdp), 1.0)]
    done: dict[tuple[int, ...], float] = {}
    for _ in range(mdp.horizon):
        grown = []
        for path, s, context, p in frontier:
            if not mdp.available[s].any():
                done[tuple(path)] = done.get(tuple(path), 0.0) + p
                continue
            a = int(np.argmax(policy.action_scores(s, context)))
            for o in mdp.outcomes(s, a):
                q = p * mdp.prob[o]
                if q < min_probability:
                    continue
                step = [*path, int(mdp.labels[mdp.next_state[o]])]
                if mdp.terminal[o]:
                    done[tuple(step)] = done.get(tuple(step), 0.0) + q
                else:
                    grown.append((step, int(mdp.next_state[o]), policy.advance(context, mdp.reward_mean[o]), q))
        frontier = grown
    for path, _, _, p in frontier:  # cut off at the horizon
        done[tuple(path)] = done.get(tuple(path), 0.0) + p
    return sorted(((list(k), v) for k, v in done.items()), key=lambda item: -item[1])


def follows(policy, mdp: EmpiricalMDP, path: list[int], tolerance: float = TOLERANCE) -> bool:
    """Whether ``path`` (labels, start first) is one the objective's optimal policy can take.

    Each step must be an outcome the empirical MDP gives to one of the prescribed actions there. Otherwise, where the
    prescribed action's outcomes in the data are deterministic, the step is a deviation. Where they are not (noise),
    the step may be an outcome of the noise that the data did not record: it is a deviation where it is another
    action's most frequent outcome; else it is not judged (at most :data:`MAX_UNJUDGED` per path), and the threshold
    moves by the prescribed action's mean reward. A path into a state the data never shows is judged up to there."""
    s = mdp.index(path[0]) if path else None
    if s is None:
        return False
    context, unjudged = policy.start(mdp), 0
    for label in path[1:]:
        if not mdp.available[s].any():
            return False
        target, prescribed = mdp.index(label), _prescribed(policy, s, context, tolerance)
        choices = [o for a in prescribed for o in mdp.outcomes(s, int(a)) if mdp.next_state[o] == target]
        if choices:
            s, context = target, policy.advance(context, mdp.reward_mean[choices[0]])
            continue
        outcomes = mdp.outcomes(s, int(prescribed[0]))
        unjudged += 1
        if len(outcomes) < 2 or unjudged > MAX_UNJUDGED or _most_frequent_of_another(mdp, s, target):
            return False
        if target is None:
            return True
        reward = float(np.sum(mdp.prob[outcomes] * mdp.reward_mean[outcomes]))
        s, context = target, policy.advance(context, reward)
    return True


def _most_frequent_of_another(mdp: EmpiricalMDP, s: int, target: int | None) -> bool:
    """Whether ``target`` is a most frequent outcome (ties included) of some action at s."""
    for o in np.flatnonzero((mdp.state == s) & (mdp.next_state == target)):
        if mdp.prob[o] >= mdp.prob[mdp.outcomes(s, int(mdp.action[o]))].max():
            return True
    return False
