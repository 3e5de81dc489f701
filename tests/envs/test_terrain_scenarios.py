"""The terrain scenario file: loading, validation (one line naming the key), and the
heightfields and goals drawn from each scenario."""

from __future__ import annotations

import math
import sys
from pathlib import Path

import numpy as np
import pytest

from msviper_gym.envs.terrain import (
    TerrainEnv,
    TerrainScenarioError,
    UnknownScenarioError,
    load_scenarios,
    sample_goal,
    sample_heightfield,
)
from msviper_gym.envs.terrain.scenarios import parse_scenarios
from msviper_gym.errors import MsviperError
from msviper_gym.resources import scenario_path

if sys.version_info >= (3, 11):
    import tomllib
else:  # pragma: no cover
    import tomli as tomllib


def _data() -> dict:
    return tomllib.loads(scenario_path("terrain.toml").read_text(encoding="utf-8"))


def _error(mutate) -> str:
    data = _data()
    mutate(data)
    with pytest.raises(TerrainScenarioError) as info:
        parse_scenarios(data, source="terrain.toml")
    message = str(info.value)
    assert "\n" not in message
    return message


def test_packaged_file_defines_the_curriculum_and_stress_scenario() -> None:
    s = load_scenarios()
    assert s.curriculum == ("flat", "slopes", "bumps", "rough")
    assert s.stress == ("washboard",)
    assert len(s.timesteps) == 4
    assert s.physics.substeps == 4 and s.physics.control_dt == 0.1
    assert s.robot.urdf == "husky/husky.urdf"
    assert all(sc.description for sc in s.scenarios.values())
    assert load_scenarios() is load_scenarios("terrain") is load_scenarios(s)



def test_curriculum_budgets_are_the_shipped_experts() -> None:
    """`msviper train --env MSViper/Terrain-v0` with the file's budgets repeats the shipped
    expert's training: its manifest records the same stages with the same timesteps."""
    import json

    from msviper_gym.resources import expert_path

    manifest = json.loads((expert_path("terrain").parent / "manifest.json").read_text())
    s = load_scenarios()
    trained = [(stage["scenario"], stage["timesteps"]) for stage in manifest["stages"]]
    assert trained == list(zip(s.curriculum, s.timesteps, strict=True))


@pytest.mark.parametrize(
    ("mutate", "key", "words"),
    [
        (lambda d: d["scenarios"]["rough"]["rough"].update(scale=-0.5), "rough.scale", "> 0"),
        (lambda d: d["defaults"]["terrain"].update(cell=-0.25), "terrain.cell", "> 0"),
        (lambda d: d["defaults"]["terrain"].update(cell=0.5), "terrain.cell", "too coarse to drive on"),
        (lambda d: d["scenarios"]["bumps"].update(ruts={"count": 2, "width": 0.1}), "ruts.width", "finer than the grid"),
        (lambda d: d["scenarios"]["flat"].update(goal_distance=[4.0, 30.0]), "goal_distance", "cannot be placed"),
        (lambda d: d["scenarios"]["flat"].update(goal_distance=0.2), "goal_distance", "inside goal_radius"),
        (lambda d: d["defaults"]["terrain"].update(size=4.0), "terrain.size", "vertices per side"),
        (lambda d: d["scenarios"]["slopes"]["slope"].update(grade_deg=[5.0, 60.0]), "slope.grade_deg", "<= 45"),
        (lambda d: d["scenarios"]["flat"].update(time_limt=10.0), "time_limt", "Did you mean 'time_limit'"),
        (lambda d: d["physics"].update(physics_dt=0.03), "control_dt", "whole number"),
        (lambda d: d["robot"].update(wheel_collision="box"), "wheel_collision", "'sphere'"),
        (lambda d: d["curriculum"].update(order=["flat", "slope"]), "curriculum.order", "Did you mean 'slopes'"),
        (lambda d: d.update(mounds={"count": 3}), "'mounds'", "unknown top-level key"),
        (lambda d: d["scenarios"]["bumps"]["mounds"].update(count=[5, 2]), "mounds.count", "low <= high"),
        (lambda d: d["scenarios"]["bumps"]["mounds"].update(height="high"), "mounds.height", "expected a number"),
    ],
)
def test_a_bad_setting_is_one_line_naming_the_key(mutate, key: str, words: str) -> None:
    message = _error(mutate)
    assert key in message and words in message, message


def test_errors_are_msviper_errors_and_raised_before_any_episode(tmp_path: Path) -> None:
    text = scenario_path("terrain.toml").read_text(encoding="utf-8")
    bad = tmp_path / "bad.toml"
    bad.write_text(text.replace("scale = 0.5                # ... of this correlation length (m)",
                                "scale = -0.5"), encoding="utf-8")
    with pytest.raises(MsviperError, match=r"\[defaults\]\.rough\.scale"):
        TerrainEnv(scenario_file=bad)


def test_an_unknown_scenario_names_the_nearest_one() -> None:
    with pytest.raises(UnknownScenarioError, match="Did you mean 'bumps'"):
        TerrainEnv("bumsp")
    env = TerrainEnv("flat")
    with pytest.raises(UnknownScenarioError, match="washboard"):
        env.reset(options={"scenario": "washbord"})
    env.close()


@pytest.mark.parametrize("name", ["flat", "slopes", "bumps", "rough", "washboard"])
def test_heightfields_are_seeded_level_at_the_start_and_goals_fit(name: str) -> None:
    s = load_scenarios()
    scenario = s.get(name)
    a = sample_heightfield(scenario, np.random.default_rng(7))
    b = sample_heightfield(scenario, np.random.default_rng(7))
    assert np.array_equal(a.heights, b.heights) and a.heights.dtype == np.float32
    assert a.n == scenario.terrain.n and math.isclose(a.half_size, scenario.terrain.size / 2)
    x = a.coordinates()
    xx, yy = np.meshgrid(x, x)
    pad = np.hypot(xx, yy) <= scenario.terrain.start_pad
    assert np.all(a.heights[pad] == 0.0)  # the start is level, at height 0
    rng = np.random.default_rng(3)
    for _ in range(200):
        gx, gy = sample_goal(scenario, rng)
        lo, hi = scenario.goal_distance
        assert lo - 1e-9 <= math.hypot(gx, gy) <= hi + 1e-9
        assert max(abs(gx), abs(gy)) < a.half_size - s.termination.border


def test_scenarios_differ_as_described() -> None:
    s = load_scenarios()
    rng = np.random.default_rng(0)
    flat = sample_heightfield(s.get("flat"), rng).heights
    assert np.all(flat == 0.0)
    roughness = {}
    for name in ("slopes", "bumps", "rough", "washboard"):
        h = sample_heightfield(s.get(name), np.random.default_rng(1)).heights.astype(float)
        # the high-frequency part: height minus the mean of its 4 neighbours
        lap = h[1:-1, 1:-1] - 0.25 * (h[:-2, 1:-1] + h[2:, 1:-1] + h[1:-1, :-2] + h[1:-1, 2:])
        roughness[name] = float(np.abs(lap).mean())
    assert roughness["washboard"] > roughness["rough"] > roughness["slopes"]
    slope = sample_heightfield(s.get("slopes"), np.random.default_rng(2)).heights
    assert float(slope.max() - slope.min()) > 1.0  # a 3-10 deg incline over 24 m
