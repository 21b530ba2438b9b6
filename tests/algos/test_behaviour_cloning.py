"""Behaviour cloning recovers actions that are a function of the observation, and cannot where they are not."""

import numpy as np

from drlhf_algos.offline.behaviour_cloning import behaviour_cloning


def test_actions_that_are_a_function_of_the_observation_are_recovered():
    rng = np.random.default_rng(0)
    observations = rng.normal(size=(2000, 3)).astype(np.float32)
    actions = np.tanh(observations @ np.array([[1.0, -0.5], [0.3, 0.8], [-0.7, 0.2]], dtype=np.float32))
    act, loss = behaviour_cloning(observations, actions, updates=600, seed=0, hidden=64)
    probe = rng.normal(size=(50, 3)).astype(np.float32)
    error = np.abs(
        np.stack([act(o) for o in probe]) - np.tanh(probe @ np.array([[1.0, -0.5], [0.3, 0.8], [-0.7, 0.2]]))
    )
    assert loss < 0.01 and error.mean() < 0.1


def test_random_actions_leave_the_irreducible_variance():
    rng = np.random.default_rng(1)
    observations = rng.normal(size=(2000, 3)).astype(np.float32)
    actions = rng.uniform(-1, 1, size=(2000, 2)).astype(np.float32)  # variance 1/3 whatever the observation
    _, loss = behaviour_cloning(observations, actions, updates=300, seed=0, hidden=64)
    assert loss > 0.25
