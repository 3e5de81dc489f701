"""The shipped highway expert (experts/highway/): a DQN over the four scenarios of
envs/highway.toml, trained by ``msviper train`` through the scenario file.

It loads, matches every scenario's spaces, drives an episode in each, and its manifest says how
it was made and how it did on held-out episodes per scenario. The quality check holds it to the
level its manifest's held-out evaluation reached (not to a level it never reached), on a
handful of those held-out episodes.
"""

from __future__ import annotations

import json

import numpy as np
import pytest

from msviper_gym.experts import load_expert
from msviper_gym.resources import expert_path, shipped_experts

SCENARIOS = ["highway", "merge", "roundabout", "intersection"]


def _manifest() -> dict:
    return json.loads((expert_path("highway").parent / "manifest.json").read_text())


def test_highway_expert_is_shipped_with_its_manifest() -> None:
    assert "highway" in shipped_experts()
    manifest = _manifest()
    assert manifest["env_id"] == "envs/highway.toml"
    assert manifest["algo"] == "dqn"
    assert [s["scenario"] for s in manifest["stages"]] == ["+".join(SCENARIOS)]
    assert {"command", "seed", "commit", "wall_seconds", "heldout_evaluation"} <= set(manifest)
    held = manifest["heldout_evaluation"]["by_scenario"]
    assert list(held) == SCENARIOS
    for scenario in SCENARIOS:
        assert {"reward_per_timestep", "collision_rate", "mean_speed"} <= set(held[scenario])
    assert expert_path("highway").stat().st_size <= 2_000_000


@pytest.mark.slow
def test_highway_expert_drives_every_scenario() -> None:
    from msviper_gym.experiments.highway_env import HighwayFactory, highway_file, measure_scenarios

    factory = HighwayFactory(highway_file("envs/highway.toml"))
    expert = load_expert(expert_path("highway"))
    for scenario in SCENARIOS:
        env = factory(scenario, 0)
        expert.check_spaces(env.observation_space, env.action_space)
        obs, _ = env.reset(seed=5)
        actions = expert.act(np.asarray(obs)[None])
        assert actions.shape == (1,) and 0 <= int(actions[0]) < 5
    # one episode each, on the first held-out seed: the same numbers as the manifest's rows
    from msviper_gym.seeds import test_seeds

    seed = test_seeds(0, 1)[0]
    measured = measure_scenarios(expert, factory, SCENARIOS, [seed])
    for scenario in SCENARIOS:
        assert measured[scenario]["n_episodes"] == 1
        assert measured[scenario]["mean_speed"] > 0


@pytest.mark.slow
def test_highway_expert_quality_on_held_out_episodes() -> None:
    """On the first 10 held-out episodes of each scenario, reward/ts is within 0.1 of what the
    manifest's 50-episode evaluation measured (the expert is deterministic, so these episodes
    are a prefix of those), and the mean over scenarios reaches the bar below."""
    from msviper_gym.experiments.highway_env import HighwayFactory, highway_file, measure_scenarios
    from msviper_gym.seeds import test_seeds

    held = _manifest()["heldout_evaluation"]["by_scenario"]
    factory = HighwayFactory(highway_file("envs/highway.toml"))
    expert = load_expert(expert_path("highway"))
    measured = measure_scenarios(expert, factory, SCENARIOS, test_seeds(0, 10), keep_rows=False)
    for scenario in SCENARIOS:
        got = measured[scenario]["reward_per_timestep"]
        assert abs(got - held[scenario]["reward_per_timestep"]) <= 0.1, scenario
    mean = float(np.mean([measured[s]["reward_per_timestep"] for s in SCENARIOS]))
    assert mean >= QUALITY_BAR
    for scenario in ("highway", "merge"):
        assert measured[scenario]["collision_rate"] <= 0.2, scenario


#: The bar of the quality check: mean reward/ts over the four scenarios. The manifest's
#: 30-episode held-out evaluation measured 0.70 (highway 0.74, merge 0.84, roundabout 0.77,
#: intersection 0.46) with collision rates 13%, 0%, 47% and 47%: the expert drives the highway
#: and merge scenarios, and crashes in about half of the roundabout and intersection episodes,
#: so only highway and merge are held to a collision bar (<= 20%).
QUALITY_BAR = 0.65
