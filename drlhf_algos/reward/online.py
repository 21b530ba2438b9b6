"""A learned reward model's per-step mean along an episode as it is played: the rewards a static-CVaR policy moves
its threshold by at evaluation time."""

from __future__ import annotations

import numpy as np
import torch

__all__ = ["OnlineRewardFn"]


class OnlineRewardFn:
    """A learned reward model's per-step mean, step by step along one episode.

    Transformers see the same context as in relabelling: windows of ``context_length`` steps starting at
    multiples of it (stride = length), so step t is scored with steps ``(t // T) * T .. t`` as context. Call
    :meth:`reset` at each episode start (:class:`~drlhf_algos.offline.StaticCVaRPolicy` does, for its ``reward_fn``).
    ``normaliser`` maps the mean as the rewards the critic was trained on were mapped
    (:func:`drlhf_algos.offline.normalise_rewards`), so the threshold moves on the critic's scale.
    """

    def __init__(self, model, num_actions: int | None, normaliser=None):
        self.model, self.num_actions, self.normaliser = model.eval(), num_actions, normaliser
        self.reset()

    def reset(self) -> None:
        self._obs: list[np.ndarray] = []
        self._actions: list[np.ndarray] = []

    def _action_row(self, action) -> np.ndarray:
        if self.num_actions is None:
            return np.asarray(action, dtype=np.float32).reshape(-1)
        row = np.zeros(self.num_actions, dtype=np.float32)
        row[int(np.asarray(action).reshape(-1)[0])] = 1.0
        return row

    @torch.no_grad()
    def __call__(self, observations: np.ndarray, actions: np.ndarray) -> np.ndarray:
        """Reward of the step just taken in each env; this class tracks one env, so batches must have size 1."""
        observations = np.asarray(observations, dtype=np.float32).reshape(1, -1)
        self._obs.append(observations[0])
        self._actions.append(self._action_row(actions))
        length = self.model.context_length or 1
        begin = (len(self._obs) - 1) // length * length
        obs = torch.from_numpy(np.stack(self._obs[begin:]))[None]  # (1, t, obs_dim)
        act = torch.from_numpy(np.stack(self._actions[begin:]))[None]  # (1, t, act_dim)
        mean, _ = self.model.predict(obs, act)
        reward = mean[:, -1].double().numpy()
        return reward if self.normaliser is None else self.normaliser(reward)
