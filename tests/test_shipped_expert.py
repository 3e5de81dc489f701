"""The experts shipped in experts/: loadable, documented, and as good as their manifests say.

``indoor`` acts on the 15-action expanded set; ``indoor-standard`` on the 6 standard actions
(ids 0-5, valid ids of the 15-action table too), trained with entropy coefficient 0;
``terrain`` drives MSViper/Terrain-v0 with the 15 expanded actions; ``findfollow`` drives
MSViper/FindFollow-v0 with them (its bar is the issue's following bar, not the 80% success).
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
EXPERTS = {"indoor": {}, "indoor-standard": {"action_set": "standard"}, "terrain": {},
           "findfollow": {}}
#: Shipped expert -> its env, where it is not ENV_ID.
ENVS = {"terrain": "MSViper/Terrain-v0", "findfollow": "MSViper/FindFollow-v0"}
#: Env -> its curriculum stages (the last: the final stage of the 80% bar).
STAGES = {"MSViper/Indoor-v0": ["empty", "static", "pedestrians", "crowd"],
          "MSViper/Terrain-v0": ["flat", "slopes", "bumps", "rough"],
          "MSViper/FindFollow-v0": ["exit", "find", "follow"]}


@pytest.mark.parametrize("name", sorted(EXPERTS))
def test_shipped_expert_is_listed_small_and_has_a_manifest(name: str) -> None:
    assert name in shipped_experts()
    path = expert_path(name)
    assert path.stat().st_size <= 1_000_000
    manifest = json.loads((path.parent / "manifest.json").read_text())
    env_id = ENVS.get(name, ENV_ID)
    assert manifest["env_id"] == env_id
    assert manifest["env_kwargs"] == EXPERTS[name]
    assert [s["scenario"] for s in manifest["stages"]] == STAGES[env_id]
    assert {"command", "seed", "commit", "wall_seconds"} <= set(manifest)


def test_unknown_expert_name_suggests_the_known_one() -> None:
    with pytest.raises(FileNotFoundError, match="Did you mean 'indoor'"):
        expert_path("indor")


@pytest.mark.parametrize("name", sorted(EXPERTS))
def test_shipped_expert_matches_the_env_spaces(name: str) -> None:
    expert = load_expert(expert_path(name))
    env = gym.make(ENVS.get(name, ENV_ID), **EXPERTS[name])
    expert.check_spaces(env.observation_space, env.action_space)


def test_standard_expert_acts_only_with_the_six_standard_actions() -> None:
    expert = load_expert(expert_path("indoor-standard"))
    assert gym.make(ENV_ID, action_set="standard").action_space.n == 6
    with pytest.raises(Exception, match=r"(?i)action|space"):
        expert.check_spaces(gym.make(ENV_ID).observation_space, gym.make(ENV_ID).action_space)


@pytest.mark.slow
@pytest.mark.parametrize("name", sorted(set(EXPERTS) - {"findfollow"}))
def test_shipped_expert_reaches_80_percent_on_the_final_stage(name: str) -> None:
    """The bar: >= 80% success over 100 seeded episodes of the final curriculum stage."""
    expert = load_expert(expert_path(name))
    env_id = ENVS.get(name, ENV_ID)
    make = lambda scenario, seed: gym.make(env_id, scenario=scenario, **EXPERTS[name])  # noqa: E731
    result = evaluate(expert, make, STAGES[env_id][-1], n_episodes=100, seed=123_000)
    assert result.summary["success_rate"] >= 0.80, result.summary


@pytest.mark.slow
def test_findfollow_expert_keeps_the_person_in_the_band() -> None:
    """The issue's bar: on 100 held-out follow episodes, in the band >= 70% of the time (the
    mean following share) with <= 5% collisions (measured: 76.8%, 1%)."""
    expert = load_expert(expert_path("findfollow"))
    make = lambda scenario, seed: gym.make("MSViper/FindFollow-v0", scenario=scenario)  # noqa: E731
    result = evaluate(expert, make, "follow", n_episodes=100, seed=123_000)
    assert result.summary["mean_following_share"] >= 0.70, result.summary
    assert result.summary["collision_rate"] <= 0.05, result.summary
