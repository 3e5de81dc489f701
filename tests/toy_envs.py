"""A minimal env used by the registration tests."""

from __future__ import annotations

import gymnasium as gym
import numpy as np


class ToyEnv(gym.Env):
    """One-dimensional counter; records the kwargs the registry passed."""

    observation_space = gym.spaces.Box(0.0, 1.0, (1,), np.float32)
    action_space = gym.spaces.Discrete(2)

    def __init__(self, scenario: str = "default", size: int = 1) -> None:
        self.scenario = scenario
        self.size = size

    def reset(self, *, seed=None, options=None):
        super().reset(seed=seed)
        return np.zeros(1, np.float32), {}

    def step(self, action):
        return np.zeros(1, np.float32), 0.0, False, False, {}
