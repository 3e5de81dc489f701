"""10,000 random steps over every terrain scenario: no exception, no NaN, observations in bounds."""

from __future__ import annotations

import numpy as np
import pytest

from msviper_gym.envs.terrain import TerrainEnv

SCENARIOS = ["flat", "slopes", "bumps", "rough", "washboard"]


@pytest.mark.slow
def test_ten_thousand_random_steps() -> None:
    rng = np.random.default_rng(0)
    env = TerrainEnv(SCENARIOS[0])
    space = env.observation_space
    obs, _ = env.reset(seed=0)
    episodes, faults = 0, 0
    for _ in range(10_000):
        # mostly forward, so that episodes also reach bumps, goals and edges
        action = 2 if rng.random() < 0.5 else int(rng.integers(15))
        obs, reward, terminated, truncated, info = env.step(action)
        assert np.all(np.isfinite(obs)) and space.contains(obs)
        assert np.isfinite(reward) and np.isfinite(info["vibration"])
        assert np.all(np.isfinite(info["executed_velocity"]))
        if terminated or truncated:
            episodes += 1
            faults += info["physics_fault"]
            obs, _ = env.reset(options={"scenario": SCENARIOS[episodes % len(SCENARIOS)]})
    env.close()
    assert episodes > 20 and faults == 0
