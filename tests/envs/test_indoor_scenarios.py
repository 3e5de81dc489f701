"""The indoor scenario file: loading, validation, and the worlds sampled from each scenario."""

from __future__ import annotations

import itertools
import math
import textwrap
from pathlib import Path

import numpy as np
import pytest

from msviper_gym.envs.indoor import (
    ScenarioError,
    UnknownScenarioError,
    load_scenarios,
    sample_layout,
)
from msviper_gym.envs.indoor.scenarios import parse_scenarios
from msviper_gym.errors import MsviperError
from msviper_gym.resources import scenario_path

REQUIRED = {"empty", "static", "pedestrians", "crowd", "blockade", "doorway"}


def test_packaged_file_defines_the_scenarios_and_curriculum() -> None:
    s = load_scenarios()
    assert set(s.names) >= REQUIRED
    assert s.curriculum == ("empty", "static", "pedestrians", "crowd")
    assert set(s.stress) == {"blockade", "doorway"}
    assert (s.rewards.goal, s.rewards.collision, s.rewards.progress) == (20.0, -20.0, 0.2)
    assert s.robot.dt == 0.1 and s.robot.radius == 0.2
    assert s.lidar.spec().n_beams == 512 and s.lidar.spec().max_range == 4.0
    assert s.lidar.spec().fov == (-2 * math.pi / 3, 2 * math.pi / 3)
    assert s.get("pedestrians").pedestrians.walking == (10, 10)
    assert s.get("pedestrians").obstacles.boxes[0] > 0
    assert all(sc.description for sc in s.scenarios.values())


def test_loading_is_cached_and_accepts_names_and_sets() -> None:
    a = load_scenarios()
    assert load_scenarios("indoor") is a
    assert load_scenarios(scenario_path("indoor")) is a
    assert load_scenarios(a) is a


def write(tmp_path: Path, body: str) -> Path:
    path = tmp_path / "s.toml"
    path.write_text(textwrap.dedent(body), encoding="utf-8")
    return path


MINIMAL = """
[scenarios.one]
room = [6.0, 6.0]
goal_distance = [2.0, 3.0]
"""


def test_minimal_file_gets_defaults(tmp_path: Path) -> None:
    s = load_scenarios(write(tmp_path, MINIMAL))
    assert s.names == ["one"]
    assert s.get("one").time_limit == 60.0
    assert s.rewards.goal == 20.0


@pytest.mark.parametrize(
    ("body", "match"),
    [
        ("[robots]\nradius = 1.0\n" + MINIMAL, r"unknown top-level key 'robots'.*Did you mean 'robot'"),
        ("[robot]\nradiu = 0.3\n" + MINIMAL, r"\[robot\]: unknown key 'radiu'.*Did you mean 'radius'"),
        ("[robot]\nradius = 'big'\n" + MINIMAL, r"\[robot\]\.radius: expected a number, got 'big'"),
        ("[robot]\nradius = -1.0\n" + MINIMAL, r"expected a number > 0"),
        ("[lidar]\nn_beams = 1.5\n" + MINIMAL, r"n_beams: expected an integer"),
        ("[lidar]\ndropout = 2.0\n" + MINIMAL, r"dropout: expected a number <= 1.0"),
        (MINIMAL + "time_limt = 3.0\n", r"\[scenarios.one\]: unknown key 'time_limt'.*'time_limit'"),
        ("[scenarios.one]\ngoal_distance = [5.0, 1.0]\n", r"low <= high"),
        (MINIMAL + "obstacles = { boxs = 2 }\n", r"obstacles: unknown key 'boxs'.*'boxes'"),
        (MINIMAL + "pedestrians = { walking = true }\n", r"walking: expected an integer"),
        ("[scenarios.one]\nroom = [6.0]\n", r"room: expected \[x, y\]"),
        ("[scenarios.one]\ngoal_distance = [50.0, 60.0]\n", r"cannot fit"),
        (MINIMAL + "[scenarios.one.blockade]\nkind = 'peeple'\n", r"expected one of.*'people'.*Did you mean 'people'"),
        ("[curriculum]\norder = ['one', 'too']\n" + MINIMAL, r"curriculum.order: unknown scenario 'too'; expected one of \['one'\]"),
        ("schema_version = 2\n" + MINIMAL, r"schema_version 2 is not supported"),
        ("[robot]\n", r"at least one \[scenarios.<name>\]"),
        ("[robot\n", r"not valid TOML"),
    ],
)
def test_validation_errors_name_the_key_and_the_fix(tmp_path: Path, body: str, match: str) -> None:
    with pytest.raises(ScenarioError, match=match) as err:
        load_scenarios(write(tmp_path, body))
    assert isinstance(err.value, MsviperError) and isinstance(err.value, ValueError)
    assert "s.toml" in str(err.value)


def test_unknown_scenario_name_lists_the_valid_ones() -> None:
    with pytest.raises(UnknownScenarioError, match=r"'crowed'.*expected one of.*Did you mean 'crowd'") as err:
        load_scenarios().get("crowed")
    assert isinstance(err.value, MsviperError) and isinstance(err.value, KeyError)


def test_defaults_are_inherited_and_nested_tables_merge() -> None:
    data = {
        "defaults": {"time_limit": 30.0, "pedestrians": {"speed": [0.2, 0.4], "walking": 2}},
        "scenarios": {"a": {"pedestrians": {"walking": 5}}, "b": {"time_limit": 10.0}},
    }
    s = parse_scenarios(data)
    assert s.get("a").time_limit == 30.0 and s.get("b").time_limit == 10.0
    assert s.get("a").pedestrians.walking == (5, 5) and s.get("a").pedestrians.speed == (0.2, 0.4)
    assert s.get("b").pedestrians.walking == (2, 2)
    assert s.max_episode_steps() == 300


def test_registry_horizon_is_the_longest_scenario_limit() -> None:
    import gymnasium as gym

    import msviper_gym  # noqa: F401

    assert gym.spec("MSViper/Indoor-v0").max_episode_steps == load_scenarios().max_episode_steps()


# ---- sampled worlds -------------------------------------------------------------------------


def _clearances(layout, r: float) -> tuple[float, float]:
    """Smallest gap of the robot at start, and of the goal point, to any static geometry."""
    def gap(p: np.ndarray, radius: float) -> float:
        best = math.inf
        for ax, ay, bx, by, *_ in layout.segments:
            e = np.array([bx - ax, by - ay])
            f = np.clip(np.dot(p - [ax, ay], e) / max(e @ e, 1e-12), 0, 1)
            best = min(best, float(np.hypot(*(p - [ax, ay] - f * e))) - radius)
        for cx, cy, cr in layout.circles:
            best = min(best, float(np.hypot(*(p - [cx, cy]))) - cr - radius)
        return best

    return gap(layout.robot[:2], r), gap(layout.goal, r)


@pytest.mark.parametrize("name", sorted(REQUIRED))
def test_sampled_worlds_respect_the_scenario(name: str) -> None:
    s = load_scenarios()
    sc = s.get(name)
    rng = np.random.default_rng(11)
    r = s.robot.radius
    for _ in range(40):
        layout = sample_layout(sc, s.robot, rng)
        width, height = sc.room
        assert layout.room == sc.room
        x, y, th = layout.robot
        assert -math.pi <= th < math.pi
        assert 0 < x < width and 0 < y < height
        assert 0 < layout.goal[0] < width and 0 < layout.goal[1] < height
        start_gap, goal_gap = _clearances(layout, r)
        assert start_gap >= sc.clearance - 1e-9
        assert goal_gap >= sc.clearance - 1e-9
        dist = float(np.hypot(*(layout.goal - layout.robot[:2])))
        if name not in ("blockade",):  # blockade may fall back when the row does not fit
            assert sc.goal_distance[0] - 1e-9 <= dist <= sc.goal_distance[1] + 1e-9
        if layout.n_pedestrians:
            gaps = np.hypot(*(layout.ped_pos - layout.robot[:2]).T) - r - layout.ped_radius
            assert gaps.min() >= 0.0  # nobody starts on the robot
            walkers = layout.ped_speed > 0
            lo, hi = sc.pedestrians.speed
            assert np.all((layout.ped_speed[walkers] >= lo) & (layout.ped_speed[walkers] <= hi))
            assert np.all(layout.ped_n_waypoints[walkers] >= 2)
        s_cap, c_cap, p_cap = sc.capacity()
        assert layout.segments.shape[0] <= s_cap and layout.circles.shape[0] <= c_cap
        assert layout.n_pedestrians <= p_cap


def test_pedestrians_scenario_has_ten_walkers_and_static_obstacles() -> None:
    s = load_scenarios()
    rng = np.random.default_rng(0)
    for _ in range(50):
        layout = sample_layout(s.get("pedestrians"), s.robot, rng)
        assert layout.n_pedestrians == 10
        assert np.all(layout.ped_speed > 0)
        assert layout.segments.shape[0] > 4 and layout.circles.shape[0] > 0


def test_blockade_row_stands_across_the_direct_path() -> None:
    s = load_scenarios()
    rng = np.random.default_rng(1)
    for _ in range(30):
        layout = sample_layout(s.get("blockade"), s.robot, rng)
        start, goal = layout.robot[:2], layout.goal
        assert layout.n_pedestrians >= 4 and np.all(layout.ped_speed == 0)
        # the straight start-goal line passes through (or within a body width of) the row
        d = goal - start
        rel = layout.ped_pos - start
        along = rel @ d / (d @ d)
        across = np.abs(rel[:, 0] * d[1] - rel[:, 1] * d[0]) / np.hypot(*d)
        assert np.all((along > 0.3) & (along < 0.7))
        assert across.min() < 0.6
        # the people stand shoulder to shoulder: the robot cannot pass between them
        p = layout.ped_pos
        spacing = np.hypot(*(p[1:] - p[:-1]).T) - layout.ped_radius[1:] - layout.ped_radius[:-1]
        assert spacing.max() < 2 * s.robot.radius


def test_doorway_separates_start_and_goal() -> None:
    s = load_scenarios()
    sc = s.get("doorway")
    rng = np.random.default_rng(2)
    sides = set()
    for _ in range(30):
        layout = sample_layout(sc, s.robot, rng)
        walls = layout.segments[4:]
        x0, x1 = walls[:, [0, 2]].min(), walls[:, [0, 2]].max()
        assert (layout.robot[0] < x0) != (layout.goal[0] < x0)
        assert (layout.robot[0] > x1) != (layout.goal[0] > x1)
        sides.add(bool(layout.robot[0] < x0))
        ys = np.unique(walls[:, [1, 3]].round(9))
        opening = [b - a for a, b in itertools.pairwise(ys) if a > 0 and b < sc.room[1]]
        assert sc.doorway.width[0] - 1e-9 <= max(opening) <= sc.doorway.width[1] + 1e-9
    assert sides == {True, False}  # both directions through the door


def test_same_generator_state_gives_the_same_world() -> None:
    s = load_scenarios()
    for name in s.names:
        a = sample_layout(s.get(name), s.robot, np.random.default_rng(5))
        b = sample_layout(s.get(name), s.robot, np.random.default_rng(5))
        for field in ("segments", "circles", "ped_pos", "ped_vel", "ped_waypoints", "robot", "goal"):
            np.testing.assert_array_equal(getattr(a, field), getattr(b, field))
