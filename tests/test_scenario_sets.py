"""Scenario-set files: the one reader, its validation and its one-line errors."""

from __future__ import annotations

from pathlib import Path

import pytest

from msviper_gym.errors import UnknownScenarioError
from msviper_gym.registration import scenario_set
from msviper_gym.scenario_sets import (
    ScenarioSet,
    ScenarioSetError,
    load_scenario_set,
    read_scenario_set,
    table_layout,
)

HIGHWAY = Path(__file__).resolve().parents[1] / "envs" / "highway.toml"


def doc(**extra):
    base = {
        "schema_version": 1,
        "shared": {"max_episode_steps": 50, "config": {"a": 1, "b": {"c": 2, "d": 3}}},
        "stages": [
            {"name": "short", "env_id": "CartPole-v1", "timesteps": 100},
            {"name": "long", "env_id": "CartPole-v1", "kwargs": {"max_episode_steps": 200},
             "config": {"b": {"c": 9}}},
        ],
    }
    base.update(extra)
    return base


def test_stages_merge_shared_tables_key_by_key() -> None:
    s = read_scenario_set(doc())
    assert s.curriculum == ("short", "long") and s.timesteps == (100, None)
    assert s.stage("short").make_kwargs() == {"max_episode_steps": 50, "config": {"a": 1, "b": {"c": 2, "d": 3}}}
    assert s.stage("long").make_kwargs() == {"max_episode_steps": 200, "config": {"a": 1, "b": {"c": 9, "d": 3}}}
    # a copy: editing it leaves the set alone
    s.stage("long").make_kwargs()["config"]["a"] = 5
    assert s.stage("long").kwargs["config"]["a"] == 1


def test_curriculum_may_reorder_and_repeat() -> None:
    s = read_scenario_set(doc(curriculum=["long", "short", "long"]))
    assert s.curriculum == ("long", "short", "long") and s.timesteps == (None, 100, None)


@pytest.mark.parametrize(
    ("change", "words"),
    [
        ({"stagez": []}, "Did you mean 'stages'"),
        ({"schema_version": 2}, "schema_version = 2"),
        ({"stages": []}, "one or more [[stages]]"),
        ({"curriculum": ["shrot"]}, "Did you mean 'short'"),
        ({"stages": [{"name": "a", "env_id": "X-v0", "timestep": 3}]}, "Did you mean 'timesteps'"),
        ({"stages": [{"name": "a", "env_id": "X-v0", "timesteps": 0}]}, "integer >= 1"),
        ({"stages": [{"name": "a", "env_id": ""}]}, "env_id must be a non-empty string"),
        ({"stages": [{"name": "a", "env_id": "X"}, {"name": "a", "env_id": "Y"}]}, "listed twice"),
        ({"stages": [{"name": "a", "env_id": "X", "config": {}, "kwargs": {"config": {}}}]}, "twice"),
        ({"layout": {"names": ["a"], "groups": ["g", "h"]}}, "2 groups for 1 names"),
        ({"layout": {"rows": ["r"], "columns": ["c"], "row_groups": []}}, "0 row_groups for 1 rows"),
        ({"layout": {"name": ["a"]}}, "Did you mean 'names'"),
        ({"info": {"collision": 3}}, "[info] collision"),
        ({"info": {"collision": "collision"}}, "another key"),
        ({"info": "crashed"}, "[info]"),
    ],
)
def test_bad_files_are_one_line_errors(change, words) -> None:
    with pytest.raises(ScenarioSetError) as err:
        read_scenario_set(doc(**change), "my.toml")
    assert words in str(err.value) and "\n" not in str(err.value)


def test_unknown_stage_names_the_nearest() -> None:
    with pytest.raises(UnknownScenarioError, match="Did you mean 'short'"):
        read_scenario_set(doc()).stage("shor")


def test_from_pairs_names_repeated_ids() -> None:
    s = ScenarioSet.from_pairs(
        [("CartPole-v1", {"max_episode_steps": 20}), ("CartPole-v1", None), ("Acrobot-v1", {})],
        feature_names=None,
    )
    assert s.names == ("CartPole-v1#0", "CartPole-v1#1", "Acrobot-v1")
    assert s.stage("CartPole-v1#0").kwargs == {"max_episode_steps": 20}


def test_table_layout_names_rows_and_columns() -> None:
    layout = table_layout(["ego", "vehicle[1]"], ["x", "vx"], ["ego", "vehicle"])
    assert layout.names == ("ego.x", "ego.vx", "vehicle[1].x", "vehicle[1].vx")
    assert layout.indices(group="vehicle").tolist() == [2, 3]


def test_the_highway_file_is_read_by_the_one_reader() -> None:
    s = load_scenario_set(HIGHWAY)
    assert s.curriculum == ("highway", "merge", "roundabout", "intersection")
    assert [st.env_id for st in s.stages] == [
        "highway-fast-v0", "merge-v0", "roundabout-v0", "intersection-v0",
    ]
    observation = {st.name: st.kwargs["config"]["observation"] for st in s.stages}
    assert len({repr(v) for v in observation.values()}) == 1  # one shared observation config
    obs = observation["merge"]
    assert obs["type"] == "Kinematics" and obs["vehicles_count"] == 5
    assert obs["features"] == ["presence", "x", "y", "vx", "vy"]
    assert obs["absolute"] is False and obs["normalize"] is True and obs["order"] == "sorted"
    assert {st.kwargs["config"]["action"]["type"] for st in s.stages} == {"DiscreteMetaAction"}
    assert len(s.layout) == 25 and s.layout.groups == ("ego", "vehicle")
    assert s.layout.names[:2] == ("ego.presence", "ego.x") and "vehicle[2].vx" in s.layout
    assert s.info_aliases == {"collision": "crashed"}  # highway-env's name for a crash
    # registration.scenario_set reads a scenario-set path through the same reader
    assert scenario_set(str(HIGHWAY)).curriculum == s.curriculum


def test_missing_file_and_bad_toml(tmp_path) -> None:
    with pytest.raises(ScenarioSetError, match="does not exist"):
        load_scenario_set(tmp_path / "nope.toml")
    bad = tmp_path / "bad.toml"
    bad.write_text("schema_version = = 1")
    with pytest.raises(ScenarioSetError, match="not valid TOML"):
        load_scenario_set(bad)


def test_info_aliases_are_read_and_pin_the_description() -> None:
    plain = read_scenario_set(doc())
    aliased = read_scenario_set(doc(info={"collision": "crashed"}))
    assert plain.info_aliases == {} and aliased.info_aliases == {"collision": "crashed"}
    assert "info=" not in plain.describe()  # sets without [info] describe themselves as before
    assert "('collision', 'crashed')" in aliased.describe()
