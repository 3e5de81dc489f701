"""100,000 random steps across the three find-and-follow stages: no error, no NaN, in space."""

from __future__ import annotations

import numpy as np
import pytest

from msviper_gym.envs.findfollow import GOAL_SOURCES, load_scenarios, make_findfollow_vector_env


@pytest.mark.slow
def test_hundred_thousand_random_steps_stay_in_space() -> None:
    names = load_scenarios().names
    per_stage = 12
    n = per_stage * len(names)
    steps = -(-100_000 // n)
    venv = make_findfollow_vector_env(n, "features")
    raw_env = venv.unwrapped
    scenarios = [name for name in names for _ in range(per_stage)]
    obs, _ = venv.reset(seed=2026, options={"scenario": scenarios})
    rng = np.random.default_rng(0)
    episodes = {name: 0 for name in names}
    outcomes = {"is_success": 0, "collision": 0, "timeout": 0, "lost": 0}
    sources = set()
    for _ in range(steps):
        obs, reward, terminated, truncated, info = venv.step(rng.integers(0, 15, size=n))
        assert np.isfinite(obs).all() and np.isfinite(reward).all()
        assert venv.observation_space.contains(obs)
        assert raw_env.observation_space.contains(raw_env._obs())
        assert np.isfinite(info["target_distance"]).all() and np.isfinite(info["path_length"]).all()
        share = info["following_share"]
        assert ((share >= 0.0) & (share <= 1.0)).all()
        sources.update(info["goal_source"])
        for i in np.flatnonzero(terminated | truncated):
            episodes[scenarios[i]] += 1
            for key in outcomes:
                outcomes[key] += bool(info[key][i])
        assert not (terminated & truncated).any()
    assert steps * n >= 100_000
    assert all(count > 0 for count in episodes.values()), episodes
    assert outcomes["collision"] > 0 and outcomes["is_success"] > 0, outcomes
    assert sources == set(GOAL_SOURCES)
