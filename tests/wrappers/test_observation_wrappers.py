"""The single wrappers (grid, history, goal, previous action), each alone on fake envs."""

from __future__ import annotations

import math

import gymnasium as gym
import numpy as np
import pytest
from gymnasium import spaces

from msviper_gym.errors import MsviperError
from msviper_gym.layout import FeatureLayout, get_feature_layout
from msviper_gym.sensors import LidarSpec
from msviper_gym.wrappers import (
    GoalPolarObservation,
    GridHistoryObservation,
    GridSpec,
    LidarSpecMismatchError,
    ObservationSpaceError,
    OccupancyGridObservation,
    PreviousActionObservation,
    goal_to_polar,
    scan_to_grid,
)

LIDAR = LidarSpec()
W = (LIDAR.fov[1] - LIDAR.fov[0]) / 10


class ScriptedEnv(gym.Env):
    """An env with the Indoor-v0 observation contract whose scans and goals follow a script.

    ``script[t]`` is ``(scan, goal)`` of the observation after ``t`` steps (``t = 0`` at reset);
    the episode terminates on the last entry. ``prev_action`` reports the last action (3 at
    reset). ``box=True`` gives the scan alone as a Box observation.
    """

    def __init__(
        self,
        script,
        *,
        lidar_spec=LIDAR,
        n_actions=6,
        with_prev=True,
        box=False,
        goal_low=(0.0, -math.pi),
        goal_high=(20.0, math.pi),
        scan_key="scan",
    ):
        self.script = script
        if lidar_spec is not None:
            self.lidar_spec = lidar_spec
        n_beams = len(script[0][0])
        scan_space = spaces.Box(0.0, 4.0, (n_beams,), np.float32)
        self.box = box
        if box:
            self.observation_space = scan_space
        else:
            entries = {
                scan_key: scan_space,
                "goal": spaces.Box(
                    np.array(goal_low, np.float32),
                    np.array(goal_high, np.float32),
                    dtype=np.float32,
                ),
            }
            if with_prev:
                entries["prev_action"] = spaces.Discrete(n_actions)
            self.observation_space = spaces.Dict(entries)
        self.scan_key = scan_key
        self.with_prev = with_prev
        self.action_space = spaces.Discrete(n_actions)
        self.t = 0

    def _obs(self, action):
        scan, goal = self.script[self.t]
        scan = np.asarray(scan, np.float32)
        if self.box:
            return scan
        obs = {self.scan_key: scan, "goal": np.asarray(goal, np.float32)}
        if self.with_prev:
            obs["prev_action"] = int(action)
        return obs

    def reset(self, *, seed=None, options=None):
        super().reset(seed=seed)
        self.t = 0
        return self._obs(3), {}

    def step(self, action):
        self.t += 1
        done = self.t == len(self.script) - 1
        return self._obs(action), 0.0, done, False, {}


def empty_scan(n=512):
    return np.full(n, 4.0, np.float32)


def post(r: float, theta: float) -> np.ndarray:
    """A scan with one small obstacle whose near face is at range r, angle theta."""
    scan = empty_scan()
    angles = LIDAR.angles
    near = np.abs(angles - theta) < 0.015
    scan[near] = r
    return scan


def sector_center(s):
    return LIDAR.fov[0] + (s + 0.5) * W


def lit_cells(grid, n_cells=70):
    """{lag: {(ring, sector)}} of a stacked grid vector."""
    grid = np.asarray(grid)
    return {
        lag: {divmod(int(c), 10) for c in np.flatnonzero(grid[lag * n_cells : (lag + 1) * n_cells])}
        for lag in range(len(grid) // n_cells)
    }


GOAL = (5.0, 0.25)


# ---------------------------------------------------------------- OccupancyGridObservation
def test_occupancy_replaces_the_scan_entry_of_a_dict():
    scan = post(1.5, sector_center(4))
    env = OccupancyGridObservation(ScriptedEnv([(scan, GOAL), (empty_scan(), GOAL)]))
    assert set(env.observation_space.spaces) == {"grid", "goal", "prev_action"}
    assert env.observation_space["grid"] == spaces.Box(0, 1, (70,), np.uint8)
    assert env.feature_layout is None
    obs, _ = env.reset(seed=0)
    assert set(obs) == {"grid", "goal", "prev_action"}
    assert np.array_equal(obs["grid"], scan_to_grid(scan))
    assert {divmod(int(c), 10) for c in np.flatnonzero(obs["grid"])} == {(4, 4)}
    assert obs["prev_action"] == 3 and np.allclose(obs["goal"], GOAL)
    assert env.observation_space.contains(obs)
    obs, *_ = env.step(1)
    assert not obs["grid"].any() and obs["prev_action"] == 1


def test_occupancy_on_a_box_scan_has_a_layout():
    env = OccupancyGridObservation(ScriptedEnv([(post(0.6, sector_center(5)), GOAL)], box=True))
    assert env.observation_space == spaces.Box(0, 1, (70,), np.uint8)
    assert env.feature_layout == FeatureLayout.grid(GridSpec(), LIDAR, 1)
    assert get_feature_layout(env) is env.feature_layout
    obs, _ = env.reset()
    assert obs.dtype == np.uint8 and env.observation_space.contains(obs)
    # 0.6 m is ring 2.
    assert np.flatnonzero(obs).tolist() == [2 * 10 + 5]


def test_occupancy_custom_grid_and_keys():
    spec = GridSpec(ring_edges=(0.0, 1.0, 4.0), n_sectors=4)
    env = OccupancyGridObservation(
        ScriptedEnv([(post(0.5, -1.9), GOAL)], scan_key="ranges"),
        spec,
        scan_key="ranges",
        grid_key="cells",
    )
    assert env.observation_space["cells"].shape == (8,)
    obs, _ = env.reset()
    assert np.flatnonzero(obs["cells"]).tolist() == [0]


def test_occupancy_takes_the_lidar_spec_from_the_env():
    lidar = LidarSpec(n_beams=64, fov=(-math.pi / 2, math.pi / 2), max_range=3.0)
    scan = np.full(64, 3.0, np.float32)
    scan[0] = 2.5  # ring 5, sector 0; the other beams read the env lidar's 3 m max range
    env = OccupancyGridObservation(ScriptedEnv([(scan, GOAL)], lidar_spec=lidar))
    assert env.lidar_spec is lidar
    obs, _ = env.reset()
    assert np.flatnonzero(obs["grid"]).tolist() == [50]
    # An agreeing argument is fine, a contradicting one is an error.
    OccupancyGridObservation(ScriptedEnv([(scan, GOAL)], lidar_spec=lidar), lidar_spec=lidar)
    with pytest.raises(LidarSpecMismatchError, match="contradicts") as info:
        OccupancyGridObservation(ScriptedEnv([(scan, GOAL)], lidar_spec=lidar), lidar_spec=LIDAR)
    assert isinstance(info.value, MsviperError)


def test_occupancy_uses_the_argument_when_the_env_declares_no_lidar():
    lidar = LidarSpec(n_beams=64)
    env = ScriptedEnv([(np.full(64, 4.0), GOAL)], lidar_spec=None)
    assert OccupancyGridObservation(env, lidar_spec=lidar).lidar_spec is lidar
    with pytest.raises(ObservationSpaceError, match=r"shape \(512,\), got \(64,\)"):
        OccupancyGridObservation(env)  # default lidar: 512 beams


def test_occupancy_rejects_unusable_spaces():
    env = ScriptedEnv([(empty_scan(), GOAL)], scan_key="scans")
    with pytest.raises(ObservationSpaceError, match="Did you mean 'scans'"):
        OccupancyGridObservation(env)
    with pytest.raises(ObservationSpaceError, match="already has a 'goal' entry"):
        OccupancyGridObservation(ScriptedEnv([(empty_scan(), GOAL)]), grid_key="goal")
    env = ScriptedEnv([(empty_scan(), GOAL)])
    env.observation_space = spaces.Discrete(3)
    with pytest.raises(ObservationSpaceError, match="Box scan or a Dict"):
        OccupancyGridObservation(env)


# ---------------------------------------------------------------- GridHistoryObservation
def moving_post_script():
    """The obstacle moves A → B → C, then leaves; every position lights one known cell."""
    a = post(2.5, sector_center(5))  # ring 5, sector 5
    b = post(1.5, sector_center(5))  # ring 4, sector 5
    c = post(0.8, sector_center(6))  # ring 3, sector 6
    return [(a, GOAL), (b, GOAL), (c, GOAL), (empty_scan(), GOAL), (empty_scan(), GOAL)]


A, B, C = {(5, 5)}, {(4, 5)}, {(3, 6)}


def test_history_lags_follow_a_moving_obstacle_exactly():
    env = GridHistoryObservation(
        OccupancyGridObservation(ScriptedEnv(moving_post_script(), box=True))
    )
    assert env.observation_space == spaces.Box(0, 1, (210,), np.uint8)
    obs, _ = env.reset()
    assert lit_cells(obs) == {0: A, 1: A, 2: A}  # at reset every lag is the first grid
    obs, *_ = env.step(0)
    assert lit_cells(obs) == {0: B, 1: A, 2: A}
    obs, *_ = env.step(0)
    assert lit_cells(obs) == {0: C, 1: B, 2: A}
    obs, *_ = env.step(0)
    assert lit_cells(obs) == {0: set(), 1: C, 2: B}
    obs, *_ = env.step(0)
    assert lit_cells(obs) == {0: set(), 1: set(), 2: C}
    assert env.observation_space.contains(obs)
    # A new episode forgets the old one.
    obs, _ = env.reset()
    assert lit_cells(obs) == {0: A, 1: A, 2: A}


def test_history_layout_names_every_lag():
    env = GridHistoryObservation(
        OccupancyGridObservation(ScriptedEnv(moving_post_script(), box=True))
    )
    layout = env.feature_layout
    assert layout == FeatureLayout.grid(GridSpec(), LIDAR, 3)
    assert layout.names[70] == "grid[l1,r0,s0]" and layout.names[209] == "grid[l2,r6,s9]"
    assert get_feature_layout(env) is layout


def test_history_on_a_dict_and_other_lengths():
    base = OccupancyGridObservation(ScriptedEnv(moving_post_script()))
    env = GridHistoryObservation(base, history=2)
    assert env.observation_space["grid"].shape == (140,)
    assert env.observation_space["goal"] == base.observation_space["goal"]
    assert env.feature_layout is None
    obs, _ = env.reset()
    env.step(0)
    obs, *_ = env.step(0)
    assert lit_cells(obs["grid"]) == {0: C, 1: B}
    one = GridHistoryObservation(OccupancyGridObservation(ScriptedEnv(moving_post_script())), 1)
    one.reset()
    obs, *_ = one.step(0)
    assert lit_cells(obs["grid"]) == {0: B}


def test_history_output_is_not_aliased():
    env = GridHistoryObservation(
        OccupancyGridObservation(ScriptedEnv(moving_post_script(), box=True))
    )
    first, _ = env.reset()
    kept = first.copy()
    env.step(0)
    assert np.array_equal(first, kept)


def test_history_rejects_bad_arguments():
    env = OccupancyGridObservation(ScriptedEnv(moving_post_script()))
    with pytest.raises(ObservationSpaceError, match="history must be an int >= 1"):
        GridHistoryObservation(env, history=0)
    with pytest.raises(ObservationSpaceError, match="Did you mean 'grid'"):
        GridHistoryObservation(env, key="gird")
    with pytest.raises(ObservationSpaceError, match=r"1-D gymnasium\.spaces\.Box"):
        GridHistoryObservation(env, key="prev_action")


# ---------------------------------------------------------------- GoalPolarObservation
def goal_env(goals, **kwargs):
    return ScriptedEnv([(empty_scan(), g) for g in goals], **kwargs)


def test_polar_goals_are_wrapped_and_clipped():
    goals = [(2.0, 0.5), (3.0, 1.5 * math.pi), (25.0, -3.5 * math.pi), (-1.0, math.pi)]
    env = GoalPolarObservation(
        goal_env(goals, goal_low=(-5, -20), goal_high=(30, 20)), max_distance=10.0
    )
    space = env.observation_space["goal"]
    assert space.dtype == np.float32
    assert space.low.tolist() == [0.0, np.float32(-math.pi)]
    assert space.high.tolist() == [10.0, np.float32(math.pi)]
    seen = [env.reset()[0]["goal"]] + [env.step(0)[0]["goal"] for _ in goals[1:]]
    # 1.5π ≡ -π/2 and -3.5π ≡ π/2; 25 m clips to 10 m, a negative distance to 0; π stays π.
    expected = [(2.0, 0.5), (3.0, -0.5 * math.pi), (10.0, 0.5 * math.pi), (0.0, math.pi)]
    for got, want in zip(seen, expected, strict=True):
        assert got.dtype == np.float32
        assert got == pytest.approx(np.array(want, np.float32), abs=1e-6)
        assert space.contains(got)


def test_cartesian_goals_become_polar():
    goals = [(1.0, 1.0), (0.0, -2.0), (-1.0, 0.0), (3.0, 4.0)]
    env = GoalPolarObservation(
        goal_env(goals, goal_low=(-3, -4), goal_high=(3, 4)), goal_format="cartesian"
    )
    assert env.observation_space["goal"].high[0] == pytest.approx(5.0)
    seen = [env.reset()[0]["goal"]] + [env.step(0)[0]["goal"] for _ in goals[1:]]
    expected = [
        (math.sqrt(2), math.pi / 4),
        (2.0, -math.pi / 2),
        (1.0, math.pi),
        (5.0, math.atan2(4, 3)),
    ]
    for got, want in zip(seen, expected, strict=True):
        assert got == pytest.approx(np.array(want, np.float32), abs=1e-6)
        assert env.observation_space["goal"].contains(got)


def test_goal_wrapper_on_a_box_goal_has_a_layout():
    class GoalOnly(gym.Env):
        observation_space = spaces.Box(-10, 10, (2,), np.float32)
        action_space = spaces.Discrete(2)

        def reset(self, *, seed=None, options=None):
            return np.array([0.0, -3.0], np.float32), {}

        def step(self, action):
            return np.array([3.0, 4.0], np.float32), 0.0, False, False, {}

    env = GoalPolarObservation(GoalOnly(), "cartesian", max_distance=4.0)
    assert env.feature_layout.names == ("goal_distance", "goal_angle")
    assert env.feature_layout.bounds()[1].tolist() == [4.0, math.pi]
    obs, _ = env.reset()
    assert obs == pytest.approx([3.0, -math.pi / 2])
    obs, *_ = env.step(0)
    assert obs == pytest.approx([4.0, math.atan2(4, 3)])


def test_goal_to_polar_is_vectorised():
    rng = np.random.default_rng(0)
    xy = rng.normal(size=(3, 4, 2))
    out = goal_to_polar(xy, "cartesian", max_distance=1.5)
    assert out.shape == (3, 4, 2) and out.dtype == np.float32
    assert np.allclose(out[..., 0], np.minimum(np.hypot(xy[..., 0], xy[..., 1]), 1.5))
    assert np.allclose(out[..., 1], np.arctan2(xy[..., 1], xy[..., 0]))
    assert np.allclose(goal_to_polar([[1.0, 7.0]]), [[1.0, 7.0 - 2 * math.pi]])


def test_goal_wrapper_rejects_bad_arguments():
    with pytest.raises(ObservationSpaceError, match="Did you mean 'cartesian'"):
        GoalPolarObservation(goal_env([GOAL]), goal_format="cartesain")
    with pytest.raises(ObservationSpaceError, match="max_distance must be > 0"):
        GoalPolarObservation(goal_env([GOAL]), max_distance=0)
    with pytest.raises(ObservationSpaceError, match="Did you mean 'goal'"):
        GoalPolarObservation(goal_env([GOAL]), goal_key="goals")
    with pytest.raises(ObservationSpaceError, match=r"shape \(2,\)"):
        GoalPolarObservation(goal_env([GOAL]), goal_key="scan")
    with pytest.raises(ObservationSpaceError, match=r"shape \(\.\.\., 2\)"):
        goal_to_polar(np.zeros(3))


# ---------------------------------------------------------------- PreviousActionObservation
def test_prev_action_from_the_observation_becomes_a_float():
    env = PreviousActionObservation(ScriptedEnv([(empty_scan(), GOAL)] * 4))
    assert not env.track
    assert env.observation_space["prev_action"] == spaces.Box(0.0, 5.0, (1,), np.float32)
    obs, _ = env.reset()
    assert obs["prev_action"].tolist() == [3.0] and obs["prev_action"].dtype == np.float32
    obs, *_ = env.step(5)
    assert obs["prev_action"].tolist() == [5.0]
    assert env.observation_space.contains(obs)


def test_prev_action_is_tracked_when_the_env_does_not_give_it():
    env = PreviousActionObservation(
        ScriptedEnv([(empty_scan(), GOAL)] * 4, with_prev=False, n_actions=15)
    )
    assert env.track and env.reset_action == 3
    obs, _ = env.reset()
    assert obs["prev_action"].tolist() == [3.0]
    for a in (0, 14, np.int64(7)):
        obs, *_ = env.step(a)
        assert obs["prev_action"].tolist() == [float(a)]
    obs, _ = env.reset()
    assert obs["prev_action"].tolist() == [3.0]


def test_prev_action_tracking_defaults_and_overrides():
    env = ScriptedEnv([(empty_scan(), GOAL)] * 3, with_prev=False, n_actions=2)
    assert PreviousActionObservation(env).reset_action == 0  # no stop action 3 in Discrete(2)
    wrapped = PreviousActionObservation(
        ScriptedEnv([(empty_scan(), GOAL)] * 3, n_actions=6), source="track", reset_action=2
    )
    obs, _ = wrapped.reset()
    assert obs["prev_action"].tolist() == [2.0]  # tracked, ignoring the env's own entry


def test_prev_action_appends_to_a_box_and_extends_the_layout():
    inner = OccupancyGridObservation(
        ScriptedEnv([(post(0.6, sector_center(5)), GOAL)] * 3, box=True)
    )
    env = PreviousActionObservation(inner)
    assert env.observation_space.shape == (71,) and env.observation_space.dtype == np.float32
    assert env.observation_space.high[-1] == 5.0
    assert env.feature_layout.names[-1] == "prev_action" and len(env.feature_layout) == 71
    obs, _ = env.reset()
    assert obs[-1] == 3.0 and obs[25] == 1.0
    obs, *_ = env.step(4)
    assert obs[-1] == 4.0 and env.observation_space.contains(obs)


def test_prev_action_rejects_bad_arguments():
    env = ScriptedEnv([(empty_scan(), GOAL)] * 2, with_prev=False)
    with pytest.raises(ObservationSpaceError, match="no 'prev_action' entry"):
        PreviousActionObservation(env, source="observation")
    with pytest.raises(ObservationSpaceError, match="Did you mean 'track'"):
        PreviousActionObservation(env, source="trak")
    with pytest.raises(ObservationSpaceError, match="reset_action=9"):
        PreviousActionObservation(env, reset_action=9)
    env.action_space = spaces.Box(-1, 1, (2,))
    with pytest.raises(ObservationSpaceError, match="Discrete action space"):
        PreviousActionObservation(env)
