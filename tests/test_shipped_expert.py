"""The Indoor expert shipped in experts/indoor: loadable, documented, and as good as its manifest says."""

from __future__ import annotations

import json

import gymnasium as gym
import pytest

from msviper_gym.evaluation import evaluate
from msviper_gym.experts import load_expert
from msviper_gym.resources import expert_path, shipped_experts

ENV_ID = "MSViper/Indoor-v0"


def test_shipped_expert_is_listed_small_and_has_a_manifest() -> None:
    assert "indoor" in shipped_experts()
    path = expert_path("indoor")
    assert path.stat().st_size <= 1_000_000
    manifest = json.loads((path.parent / "manifest.json").read_text())
    assert manifest["env_id"] == ENV_ID
    assert [s["scenario"] for s in manifest["stages"]] == ["empty", "static", "pedestrians", "crowd"]
    assert {"command", "seed", "commit", "wall_seconds"} <= set(manifest)


def test_unknown_expert_name_suggests_the_known_one() -> None:
    with pytest.raises(FileNotFoundError, match="Did you mean 'indoor'"):
        expert_path("indor")


def test_shipped_expert_matches_the_env_spaces() -> None:
    expert = load_expert(expert_path("indoor"))
    env = gym.make(ENV_ID)
    expert.check_spaces(env.observation_space, env.action_space)


@pytest.mark.slow
def test_shipped_expert_reaches_80_percent_on_the_final_stage() -> None:
    """The issue's bar: >= 80% success over 100 seeded episodes of the final curriculum stage."""
    expert = load_expert(expert_path("indoor"))
    result = evaluate(expert, ENV_ID, "crowd", n_episodes=100, seed=123_000)
    assert result.summary["success_rate"] >= 0.80, result.summary
