"""100,000 random steps across every indoor scenario: no error, no NaN, never out of space."""

from __future__ import annotations

import numpy as np
import pytest

from msviper_gym.envs.indoor import load_scenarios, make_indoor_vector_env


@pytest.mark.slow
def test_hundred_thousand_random_steps_stay_in_space() -> None:
    names = load_scenarios().names
    per_scenario = 10
    n = per_scenario * len(names)
    steps = -(-100_000 // n)
    venv = make_indoor_vector_env(n, "features", lidar_noise_std=0.02, lidar_dropout=0.01)
    raw_env = venv.unwrapped
    scenarios = [name for name in names for _ in range(per_scenario)]
    obs, _ = venv.reset(seed=2024, options={"scenario": scenarios})
    rng = np.random.default_rng(0)
    episodes = {name: 0 for name in names}
    outcomes = {"is_success": 0, "collision": 0, "timeout": 0}
    for _ in range(steps):
        obs, reward, terminated, truncated, info = venv.step(rng.integers(0, 15, size=n))
        raw = raw_env._obs()
        assert np.isfinite(obs).all() and np.isfinite(reward).all()
        assert venv.observation_space.contains(obs)
        assert raw_env.observation_space.contains(raw)
        assert np.isfinite(info["path_length"]).all()
        for i in np.flatnonzero(terminated | truncated):
            episodes[scenarios[i]] += 1
            for key in outcomes:
                outcomes[key] += bool(info[key][i])
        assert not (terminated & truncated).any()
        assert set(np.unique(reward[terminated])) <= {20.0, -20.0}
    assert steps * n >= 100_000
    assert all(count > 0 for count in episodes.values()), episodes
    assert outcomes["collision"] > 0 and outcomes["timeout"] + outcomes["is_success"] > 0
