"""FeatureLayout: the machine-readable description of a flat observation vector."""

from __future__ import annotations

import json
import math

import gymnasium as gym
import numpy as np
import pytest
from gymnasium import spaces

from msviper_gym.errors import MsviperError
from msviper_gym.layout import (
    Feature,
    FeatureLayout,
    FeatureLayoutError,
    FeatureLookupError,
    MissingFeatureGroupError,
    get_feature_layout,
)
from msviper_gym.sensors import LidarSpec
from msviper_gym.wrappers import GridSpec

NAV = FeatureLayout.navigation()


# ---------------------------------------------------------------- the navigation layout
def test_navigation_layout_order_and_names():
    assert len(NAV) == 213
    assert NAV.groups == ("grid", "goal", "prev_action")
    assert NAV.names[0] == "grid[l0,r0,s0]"
    assert NAV.names[23] == "grid[l0,r2,s3]"
    assert NAV.names[93] == "grid[l1,r2,s3]"
    assert NAV.names[209] == "grid[l2,r6,s9]"
    assert NAV.names[210:] == ("goal_distance", "goal_angle", "prev_action")
    for lag in range(3):
        for ring in range(7):
            for sector in range(10):
                i = NAV.grid_index(lag, ring, sector)
                assert i == lag * 70 + ring * 10 + sector
                f = NAV[i]
                assert (f.group, f.lag, f.ring, f.sector) == ("grid", lag, ring, sector)


def test_cells_record_the_region_they_cover():
    f = NAV[NAV.grid_index(0, 4, 0)]
    assert (f.r_min, f.r_max) == (1.0, 2.0)
    assert f.angle_min == pytest.approx(-2 * math.pi / 3)
    assert f.angle_max == pytest.approx(-2 * math.pi / 3 + 4 * math.pi / 30)
    assert (f.low, f.high) == (0.0, 1.0)
    # Ring 0 of a clamping grid also holds everything closer than 0.1 m.
    assert NAV.ring_edges() == (0.0, 0.3, 0.5, 0.7, 1.0, 2.0, 3.0, 4.0)
    ignore = FeatureLayout.navigation(GridSpec(near="ignore"))
    assert ignore.ring_edges() == GridSpec().ring_edges
    sectors = NAV.sector_edges()
    assert len(sectors) == 11
    assert np.allclose(sectors, GridSpec().sector_edges(LidarSpec()))


def test_custom_grid_history_and_lidar():
    lidar = LidarSpec(n_beams=64, fov=(-math.pi / 2, math.pi / 2))
    layout = FeatureLayout.navigation(GridSpec((0.2, 1.0, 4.0), 4), 2, lidar)
    assert len(layout) == 2 * 8 + 3
    assert layout.grid_shape() == (2, 2, 4)
    assert layout.sector_edges() == pytest.approx(np.linspace(-math.pi / 2, math.pi / 2, 5))


# ---------------------------------------------------------------- queries
def test_indices_filters_combine():
    assert NAV.indices(group="grid", sector=3, lag=range(3), ring=0).tolist() == [3, 73, 143]
    assert NAV.indices(group="goal").tolist() == [210, 211]
    assert NAV.indices(group=["goal", "prev_action"]).tolist() == [210, 211, 212]
    assert NAV.indices(lag=0).size == 70
    assert NAV.indices(ring=[0, 6], lag=1, sector={9}).tolist() == [79, 139]
    assert NAV.indices().size == 213
    assert NAV.indices(lag=5).size == 0  # a lag the layout lacks matches nothing
    assert NAV.indices(sector=np.int64(2), lag=2, ring=range(7)).tolist() == list(
        range(142, 210, 10)
    )
    assert NAV.indices(group="goal").dtype == np.int64
    with pytest.raises(TypeError, match="lag must be an int"):
        NAV.indices(lag="0")
    with pytest.raises(TypeError, match="ring must be an int"):
        NAV.indices(ring=[1.5])


def test_unknown_groups_and_names_are_typed_errors():
    with pytest.raises(MissingFeatureGroupError, match=r"no group 'gird'.*Did you mean 'grid'"):
        NAV.indices(group="gird")
    with pytest.raises(FeatureLookupError, match="Did you mean 'goal_angle'"):
        NAV.index("goal_angel")
    assert NAV.index("prev_action") == 212
    with pytest.raises(FeatureLookupError, match=r"lags 0\.\.2, rings 0\.\.6, sectors 0\.\.9"):
        NAV.grid_index(3, 0, 0)
    with pytest.raises(FeatureLookupError) as info:
        NAV.grid_index(0, 0, 0, group="elevation")
    assert isinstance(info.value, MissingFeatureGroupError) and isinstance(info.value, LookupError)


def test_require_names_the_missing_group_and_who_needs_it():
    NAV.require(["grid", "goal"])
    NAV.require("prev_action")
    assert NAV.has_group("grid") and not NAV.has_group("imu")
    with pytest.raises(MissingFeatureGroupError) as info:
        NAV.require(["grid", "imu"], by="VibrationDetector")
    message = str(info.value)
    assert "'imu'" in message and "VibrationDetector needs" in message
    assert "['grid', 'goal', 'prev_action']" in message
    assert isinstance(info.value, MsviperError)


def test_grid_array_turns_a_vector_into_its_cube():
    x = np.arange(213, dtype=np.float32)
    cube = x[NAV.grid_array()]
    assert cube.shape == (3, 7, 10)
    assert cube[1, 2, 3] == 93
    partial = FeatureLayout([Feature("c", "grid", lag=0, ring=1, sector=2)])
    arr = partial.grid_array()
    assert arr.shape == (1, 2, 3) and arr[0, 1, 2] == 0 and (arr == -1).sum() == 5


def test_sequence_protocol_and_repr():
    assert "goal_angle" in NAV and "nope" not in NAV and 3 not in NAV
    assert list(NAV)[211].name == "goal_angle"
    assert NAV.features[0] is NAV[0]
    assert repr(NAV) == "FeatureLayout(213 features: grid 210, goal 2, prev_action 1)"
    assert repr(FeatureLayout()) == "FeatureLayout(0 features: none)"
    assert FeatureLayout.navigation() == NAV and hash(FeatureLayout.navigation()) == hash(NAV)


def test_bounds():
    low, high = FeatureLayout.navigation(
        goal_distance_high=8.0, prev_action_bounds=(0, 14)
    ).bounds()
    assert low.shape == high.shape == (213,)
    assert low[:210].max() == 0 and high[:210].min() == 1
    assert (low[210], high[210]) == (0.0, 8.0)
    assert (low[211], high[211]) == (-math.pi, math.pi)
    assert (low[212], high[212]) == (0.0, 14.0)
    low, high = NAV.bounds()
    assert high[210] == np.inf and low[212] == -np.inf


# ---------------------------------------------------------------- building layouts
def test_concatenating_a_third_party_imu_layout():
    imu = FeatureLayout.from_names(["roll_rate", "pitch_rate", "yaw_rate"], "imu", low=-5, high=5)
    layout = NAV + imu
    assert len(layout) == 216 and layout.groups[-1] == "imu"
    assert layout.indices(group="imu").tolist() == [213, 214, 215]
    layout.require(["grid", "imu"])
    assert FeatureLayout.concat(NAV, imu) == layout
    with pytest.raises(FeatureLayoutError, match="duplicate feature name 'roll_rate'"):
        imu + imu
    assert NAV.__add__(3) is NotImplemented


def test_stacked_layouts_name_each_lag():
    grid1 = FeatureLayout.grid(history=1)
    assert grid1.stacked(3) == FeatureLayout.grid(history=3)
    plain = FeatureLayout.from_names(["speed"], "odometry").stacked(2)
    assert plain.names == ("speed", "speed[l1]") and [f.lag for f in plain] == [0, 1]
    with pytest.raises(FeatureLayoutError, match="already has lags"):
        NAV.stacked(2)
    with pytest.raises(FeatureLayoutError, match="history"):
        grid1.stacked(0)


def test_duplicate_cells_and_invalid_records_are_rejected():
    with pytest.raises(FeatureLayoutError, match="duplicate cell"):
        FeatureLayout(
            [
                Feature("a", "grid", lag=0, ring=0, sector=0),
                Feature("b", "grid", lag=0, ring=0, sector=0),
            ]
        )
    # The same position in another group is fine (an elevation grid beside the lidar grid).
    FeatureLayout(
        [
            Feature("a", "grid", lag=0, ring=0, sector=0),
            Feature("b", "elevation", lag=0, ring=0, sector=0),
        ]
    )
    with pytest.raises(FeatureLayoutError, match="name must be a non-empty str"):
        Feature("", "grid")
    with pytest.raises(FeatureLayoutError, match="lag must be an int >= 0"):
        Feature("x", "grid", lag=-1)
    with pytest.raises(FeatureLayoutError, match="ring must be an int"):
        Feature("x", "grid", ring=True)
    with pytest.raises(FeatureLayoutError, match=r"r_min=2\.0 must not exceed r_max=1\.0"):
        Feature("x", "grid", r_min=2.0, r_max=1.0)
    with pytest.raises(FeatureLayoutError, match="NaN"):
        Feature("x", "goal", low=float("nan"))
    with pytest.raises(FeatureLayoutError, match="must be a number"):
        Feature("x", "goal", high="1")
    with pytest.raises(FeatureLayoutError, match="entry 1 must be a Feature or a dict"):
        FeatureLayout([Feature("a", "g"), 3])
    with pytest.raises(FeatureLayoutError, match="history must be an int >= 1"):
        FeatureLayout.grid(history=0)


def test_edges_need_consistent_cells():
    layout = FeatureLayout(
        [
            Feature("a", "grid", lag=0, ring=0, sector=0, r_min=0.0, r_max=1.0),
            Feature("b", "grid", lag=1, ring=0, sector=0, r_min=0.0, r_max=2.0),
        ]
    )
    with pytest.raises(FeatureLayoutError, match="disagree"):
        layout.ring_edges()
    gap = FeatureLayout(
        [
            Feature("a", "grid", lag=0, ring=0, sector=0, r_min=0.0, r_max=1.0),
            Feature("b", "grid", lag=0, ring=1, sector=0, r_min=1.5, r_max=2.0),
        ]
    )
    with pytest.raises(FeatureLayoutError, match="not adjacent"):
        gap.ring_edges()
    with pytest.raises(FeatureLayoutError, match="no r_min/r_max"):
        FeatureLayout([Feature("a", "grid", lag=0, ring=0, sector=0)]).ring_edges()


# ---------------------------------------------------------------- serialisation
def test_json_round_trip():
    layout = FeatureLayout.navigation(prev_action_bounds=(0, 5)) + FeatureLayout.from_names(
        ["roll"], "imu"
    )
    data = json.loads(json.dumps(layout.to_list()))
    assert FeatureLayout.from_list(data) == layout
    unbounded = FeatureLayout.navigation(goal_distance_high=math.inf)
    assert unbounded == NAV
    assert FeatureLayout.from_list(json.loads(json.dumps(unbounded.to_list()))) == unbounded
    assert data[210] == {"name": "goal_distance", "group": "goal", "low": 0.0}  # inf omitted
    assert data[212] == {"name": "prev_action", "group": "prev_action", "low": 0.0, "high": 5.0}
    assert data[0]["lag"] == 0 and data[0]["ring"] == 0 and data[0]["sector"] == 0
    assert set(data[0]) == {
        "name",
        "group",
        "lag",
        "ring",
        "sector",
        "r_min",
        "r_max",
        "angle_min",
        "angle_max",
        "low",
        "high",
    }


@pytest.mark.parametrize(
    ("data", "match"),
    [
        ({"name": "x"}, "must be a list of dicts"),
        (["x"], "entry 0 must be a dict"),
        ([{"name": "x", "group": "g", "sectr": 1}], "unknown field 'sectr'.*Did you mean 'sector'"),
        ([{"name": "x"}], r"entry 0 lacks \['group'\]"),
        ([{"name": "x", "group": "g"}, {"name": "y", "group": "g", "lag": 1.5}], "entry 1: .*lag"),
        ([{"name": "x", "group": "g"}, {"name": "x", "group": "h"}], "duplicate feature name"),
    ],
)
def test_from_list_validates(data, match):
    with pytest.raises(FeatureLayoutError, match=match):
        FeatureLayout.from_list(data)


# ---------------------------------------------------------------- layouts on envs
class _Env(gym.Env):
    observation_space = spaces.Box(0, 1, (3,), np.float32)
    action_space = spaces.Discrete(2)

    def reset(self, *, seed=None, options=None):
        return np.zeros(3, np.float32), {}

    def step(self, action):
        return np.zeros(3, np.float32), 0.0, False, False, {}


def test_get_feature_layout_walks_the_wrapper_chain():
    env = _Env()
    assert get_feature_layout(env) is None
    env.feature_layout = FeatureLayout.from_names(["a", "b", "c"], "imu")  # a third-party env
    wrapped = gym.wrappers.TimeLimit(env, 10)
    assert get_feature_layout(wrapped) is env.feature_layout
    # A wrapper that reshapes the observation makes the layout stale.
    grown = gym.wrappers.TransformObservation(
        wrapped, lambda o: np.append(o, 0.0), spaces.Box(0, 1, (4,), np.float32)
    )
    assert get_feature_layout(grown) is None
    # A layout of the wrong length on the env itself is not trusted either.
    env.feature_layout = FeatureLayout.from_names(["a"], "imu")
    assert get_feature_layout(env) is None
