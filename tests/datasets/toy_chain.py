"""A test-only risky env and its two scripted behaviour policies (registered on import).

Two lanes along a line: the safe lane moves 1 cell per step; the risky lane moves 2, but a step started in it
moves 0 with probability ``slip``. Reward: -1 per step (``reward_step``) and +10 at the goal (``reward_goal``).
``info["cost"]`` = 1.0 while in the risky lane, at reset and every step (the env contract).
"""

from __future__ import annotations

import gymnasium as gym
import numpy as np

import risky_envs.policies

ENV_ID = "RiskyToyChain-v0"
RIGHT, TO_RISKY, TO_SAFE = 0, 1, 2


class ToyChainEnv(gym.Env):
    def __init__(self, length: int = 10, slip: float = 0.3, dict_obs: bool = False):
        self.length, self.slip, self.dict_obs = int(length), float(slip), bool(dict_obs)
        self.action_space = gym.spaces.Discrete(3)
        if dict_obs:
            self.observation_space = gym.spaces.Dict(
                {"position": gym.spaces.Box(0.0, self.length, (1,), np.float32), "lane": gym.spaces.Discrete(2)}
            )
        else:
            self.observation_space = gym.spaces.Box(0.0, self.length, (2,), np.float32)

    def _obs(self):
        if self.dict_obs:
            return {"position": np.array([self.x], np.float32), "lane": int(self.lane)}
        return np.array([self.x, self.lane], dtype=np.float32)

    def _info(self, step: float = 0.0, goal: float = 0.0):
        risky = bool(self.lane == 1)
        return {"cost": float(risky), "in_risky_region": risky, "reward_step": step, "reward_goal": goal}

    def reset(self, *, seed=None, options=None):
        super().reset(seed=seed)
        self.x, self.lane = 0, 0
        return self._obs(), self._info()

    def step(self, action):
        action = int(action)
        if action == RIGHT:
            advance = 2 if self.lane == 1 else 1
            if self.lane == 1 and self.np_random.random() < self.slip:
                advance = 0
            self.x = min(self.x + advance, self.length)
        else:
            self.lane = 1 if action == TO_RISKY else 0
        terminated = self.x >= self.length
        goal = 10.0 if terminated else 0.0
        return self._obs(), -1.0 + goal, terminated, False, self._info(-1.0, goal)


class ToyChainPolicy:
    """Risky: enter the risky lane, then run. Risk-averse: run in the safe lane."""

    def __init__(self, env, risky: bool, seed=None):
        self.risky = risky
        self.dict_obs = env.dict_obs

    def reset(self):
        pass

    def predict(self, observation, state=None, episode_start=None, deterministic=True):
        lane = observation["lane"] if self.dict_obs else int(observation[1])
        if self.risky and lane == 0:
            return TO_RISKY, state
        return RIGHT, state


if ENV_ID not in gym.registry:
    gym.register(ENV_ID, entry_point="toy_chain:ToyChainEnv", max_episode_steps=30)
risky_envs.policies.FAMILIES.setdefault(ENV_ID, {"toy": "toy_chain:ToyChainPolicy"})  # test-only table entry
