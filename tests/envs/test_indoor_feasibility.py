"""Scenarios that cannot work are refused before any episode, naming the key (issue 14)."""

from __future__ import annotations

import numpy as np
import pytest

from msviper_gym.envs.indoor.generator import START_TRIES, PlacementError, sample_layout
from msviper_gym.envs.indoor.scenarios import (
    MAX_PEDESTRIANS,
    RobotConfig,
    Scenario,
    ScenarioError,
    load_scenarios,
    parse_scenarios,
)


def one(table: dict) -> dict:
    return {"scenarios": {"s": {"room": [8.0, 8.0], "goal_distance": [2.0, 4.0], **table}}}


@pytest.mark.parametrize(
    ("table", "key", "words"),
    [
        ({"room": [2.0, 2.0], "clearance": 5.0}, r"\.clearance", "no place for the robot"),
        ({"room": [3.0, 9.0], "clearance": 1.3}, r"\.clearance", "each side must exceed 3"),
        ({"goal_distance": [9.5, 10.0]}, r"\.goal_distance", "farther than any two free points"),
        ({"blockade": {"spacing": 1e-4}}, r"\.blockade\.spacing", "makes 35001 people; at most 200"),
        ({"blockade": {"kind": "pillars", "spacing": 0.01}}, r"\.blockade\.spacing", "pillars"),
        ({"pedestrians": {"walking": [10, 150], "standing": 60}}, r"\.pedestrians\.walking",
         "up to 210 pedestrians"),
        ({"obstacles": {"pillars": 500}}, r"\.obstacles\.pillars", "up to 500 obstacles"),
        ({"doorway": {"position": [0.1, 0.2]}}, r"\.doorway\.position", "too narrow"),
    ],
)
def test_infeasible_scenarios_are_refused_naming_the_key(table: dict, key: str, words: str) -> None:
    with pytest.raises(ScenarioError, match=rf"<data>: \[scenarios\.s\]{key}: .*{words}"):
        parse_scenarios(one(table))


def test_the_shipped_scenarios_and_a_dense_but_feasible_one_pass() -> None:
    shipped = load_scenarios()
    assert "blockade" in shipped.names
    dense = parse_scenarios(one({"pedestrians": {"walking": MAX_PEDESTRIANS - 10, "standing": 10}}))
    assert dense.get("s").capacity()[2] == MAX_PEDESTRIANS


def test_a_robot_with_no_free_spot_is_an_error_after_bounded_tries() -> None:
    """Built in code (bypassing the file checks), the old sampler put the robot and goal outside
    a 2 x 2 m room; now it tries a bounded number of times and says so."""
    scenario = Scenario(name="tiny", room=(2.0, 2.0), clearance=5.0, goal_distance=(0.5, 1.0))
    with pytest.raises(PlacementError, match=rf"'tiny': found no free spot for the robot in {START_TRIES:,} tries"):
        sample_layout(scenario, RobotConfig(), np.random.default_rng(0))


def test_feasible_worlds_keep_robot_and_goal_inside_the_room() -> None:
    scenarios = load_scenarios()
    robot = scenarios.robot
    for name in scenarios.names:
        s = scenarios.get(name)
        for seed in range(5):
            world = sample_layout(s, robot, np.random.default_rng(seed))
            margin = robot.radius + s.clearance - 1e-9
            for x, y in (world.robot[:2], world.goal):
                assert margin <= x <= s.room[0] - margin and margin <= y <= s.room[1] - margin
