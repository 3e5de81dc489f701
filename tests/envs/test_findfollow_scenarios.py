"""envs/findfollow.toml: the stages, the curriculum budgets, and one-line errors for bad values."""

from __future__ import annotations

from pathlib import Path

import gymnasium as gym
import numpy as np
import pytest

import msviper_gym  # noqa: F401  (registers the ids)
from msviper_gym.envs.findfollow import (
    FindFollowEnv,
    GenerationError,
    ScenarioError,
    UnknownScenarioError,
    load_scenarios,
    make_findfollow_vector_env,
    sample_layout,
)
from msviper_gym.envs.findfollow import generator as generator_module
from msviper_gym.errors import MsviperError
from msviper_gym.registration import scenario_set

ENV_ID = "MSViper/FindFollow-v0"
MINIMAL = "[scenarios.one]\nstage = 'find'\n"
#: Indoor-v0 trains 3 M steps in 628 s here; the whole curriculum must fit in 30 minutes.
INDOOR_STEPS_PER_SECOND = 3_000_000 / 628


def write(tmp_path: Path, body: str) -> Path:
    path = tmp_path / "s.toml"
    path.write_text(body, encoding="utf-8")
    return path


def test_packaged_file_has_the_three_stages_and_budgets() -> None:
    s = load_scenarios()
    assert s.names == ["exit", "find", "follow"]
    assert s.curriculum == ("exit", "find", "follow")
    assert [s.get(n).stage for n in s.names] == ["exit", "find", "follow"]
    assert len(s.timesteps) == 3 and all(t > 0 for t in s.timesteps)
    # sized from Indoor-v0's measured training rate, with room for a 1.5x slower env
    assert 1.5 * sum(s.timesteps) / INDOOR_STEPS_PER_SECOND <= 30 * 60
    assert scenario_set(ENV_ID).timesteps == s.timesteps  # what `msviper train` reads
    assert gym.spec(ENV_ID).max_episode_steps == s.max_episode_steps() == 900
    assert gym.spec(ENV_ID).kwargs["scenario_file"] == "findfollow.toml"


def test_registry_scenario_file_is_what_the_env_reads(tmp_path: Path) -> None:
    body = MINIMAL + "time_limit = 5.0\n"
    env = gym.make(ENV_ID, scenario="one", scenario_file=str(write(tmp_path, body)))
    assert env.unwrapped.scenarios.names == ["one"]
    env.reset(seed=0)
    assert env.unwrapped.scenario == "one"


@pytest.mark.parametrize(
    ("body", "match"),
    [
        (MINIMAL + "warehouse = { door_width = [0.3, 0.5] }\n",
         r"warehouse\.door_width: \[0\.3, 0\.5\] m does not fit; expected \[low, high\] within \[0\.60, "),
        (MINIMAL + "warehouse = { size = [6.0, 6.0] }\n",
         r"warehouse\.size: 6\.0 x 6\.0 m is too small for 2 x 3 rooms of at least 3\.00 m.*expected size >= \["),
        (MINIMAL + "warehouse = { grid = [1, 1] }\n", r"warehouse\.grid: \[1, 1\] gives 1 room; expected at least 2"),
        (MINIMAL + "warehouse = { door_widht = 1.0 }\n", r"warehouse: unknown key 'door_widht'.*Did you mean 'door_width'"),
        (MINIMAL + "warehouse = { split_jitter = 0.9 }\n", r"split_jitter: expected a number <= 0\.5"),
        (MINIMAL + "warehouse = { aisle_width = 0.3 }\n", r"aisle_width: .* expected a low end >= 0\.50"),
        (MINIMAL + "target = { rooms = [1, 9] }\n", r"target\.rooms: \[1, 9\]; expected a count within \[1, 6\]"),
        (MINIMAL + "target = { fov_deg = 400.0 }\n", r"fov_deg: expected a number <= 360"),
        (MINIMAL + "following = { band = [0.2, 1.0] }\n", r"following\.band: .*expected a low end > 0\.50"),
        (MINIMAL + "following = { find_range = 9.0 }\n", r"find_range: 9\.0 m; expected <= target\.range"),
        ("[scenarios.one]\nstage = 'folow'\n", r"unknown value 'folow'.*Did you mean 'follow'"),
        (MINIMAL + "rewards = { sucess = 1.0 }\n", r"rewards: unknown key 'sucess'.*Did you mean 'success'"),
        ("[curriculum]\norder = ['one', 'two']\n" + MINIMAL, r"curriculum\.order: unknown scenario 'two'"),
        ("[curriculum]\norder = ['one']\ntimesteps = [1, 2]\n" + MINIMAL, r"2 budgets for 1 stages"),
        ("[robot\n", r"not valid TOML"),
    ],
)
def test_bad_values_are_one_line_errors_naming_key_and_range(tmp_path: Path, body: str, match: str) -> None:
    with pytest.raises(ScenarioError, match=match) as err:
        load_scenarios(write(tmp_path, body))
    assert isinstance(err.value, MsviperError) and isinstance(err.value, ValueError)
    assert "s.toml" in str(err.value) and "\n" not in str(err.value)


def test_bad_values_fail_before_any_episode(tmp_path: Path) -> None:
    path = write(tmp_path, MINIMAL + "warehouse = { door_width = 0.5 }\n")
    with pytest.raises(ScenarioError, match="door_width"):
        gym.make(ENV_ID, scenario="one", scenario_file=str(path))
    with pytest.raises(ScenarioError, match="door_width"):
        make_findfollow_vector_env(2, scenario_file=str(path))


def test_unknown_scenario_names_the_stages() -> None:
    with pytest.raises(UnknownScenarioError, match=r"'folow'.*expected one of \['exit', 'find', 'follow'\].*Did you mean 'follow'"):
        FindFollowEnv("folow")
    env = FindFollowEnv()
    with pytest.raises(UnknownScenarioError, match="Did you mean 'exit'"):
        env.reset(seed=0, options={"scenario": "exti"})


def test_generation_gives_up_after_the_bounded_tries(monkeypatch: pytest.MonkeyPatch) -> None:
    calls = []

    def never(*args):
        calls.append(1)
        return np.zeros(len(args[-1]), dtype=bool)

    monkeypatch.setattr(generator_module, "reachable_cells", never)
    s = load_scenarios()
    scenario = s.get("find")
    with pytest.raises(GenerationError, match=r"no connected warehouse within warehouse.tries = 50 attempts"):
        sample_layout(scenario, s.robot, np.random.default_rng(0))
    assert 0 < len(calls) <= scenario.warehouse.tries
