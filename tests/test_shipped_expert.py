"""The Indoor experts shipped in experts/: loadable, documented, and as good as their manifests say.

``indoor`` acts on the 15-action expanded set; ``indoor-standard`` on the 6 standard actions
(ids 0-5, valid ids of the 15-action table too), trained with entropy coefficient 0.
"""

from __future__ import annotations

import json

import gymnasium as gym
import pytest

from msviper_gym.evaluation import evaluate
from msviper_gym.experts import load_expert
from msviper_gym.resources import expert_path, shipped_experts

ENV_ID = "MSViper/Indoor-v0"
#: Shipped expert -> the env keyword arguments it was trained (and must be run) with.
EXPERTS = {"indoor": {}, "indoor-standard": {"action_set": "standard"}}


@pytest.mark.parametrize("name", sorted(EXPERTS))
def test_shipped_expert_is_listed_small_and_has_a_manifest(name: str) -> None:
    assert name in shipped_experts()
    path = expert_path(name)
    assert path.stat().st_size <= 1_000_000
    manifest = json.loads((path.parent / "manifest.json").read_text())
    assert manifest["env_id"] == ENV_ID
    assert manifest["env_kwargs"] == EXPERTS[name]
    assert [s["scenario"] for s in manifest["stages"]] == ["empty", "static", "pedestrians", "crowd"]
    assert {"command", "seed", "commit", "wall_seconds"} <= set(manifest)


def test_unknown_expert_name_suggests_the_known_one() -> None:
    with pytest.raises(FileNotFoundError, match="Did you mean 'indoor'"):
        expert_path("indor")


@pytest.mark.parametrize("name", sorted(EXPERTS))
def test_shipped_expert_matches_the_env_spaces(name: str) -> None:
    expert = load_expert(expert_path(name))
    env = gym.make(ENV_ID, **EXPERTS[name])
    expert.check_spaces(env.observation_space, env.action_space)


def test_standard_expert_acts_only_with_the_six_standard_actions() -> None:
    expert = load_expert(expert_path("indoor-standard"))
    assert gym.make(ENV_ID, action_set="standard").action_space.n == 6
    with pytest.raises(Exception, match=r"(?i)action|space"):
        expert.check_spaces(gym.make(ENV_ID).observation_space, gym.make(ENV_ID).action_space)


@pytest.mark.slow
@pytest.mark.parametrize("name", sorted(EXPERTS))
def test_shipped_expert_reaches_80_percent_on_the_final_stage(name: str) -> None:
    """The bar: >= 80% success over 100 seeded episodes of the final curriculum stage."""
    expert = load_expert(expert_path(name))
    make = lambda scenario, seed: gym.make(ENV_ID, scenario=scenario, **EXPERTS[name])  # noqa: E731
    result = evaluate(expert, make, "crowd", n_episodes=100, seed=123_000)
    assert result.summary["success_rate"] >= 0.80, result.summary
