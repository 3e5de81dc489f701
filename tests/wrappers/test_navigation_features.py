"""The 213-feature navigation observation: single env, FeatureStack and vector env agree."""

from __future__ import annotations

import warnings

import gymnasium as gym
import numpy as np
import pytest
from gymnasium import spaces
from gymnasium.vector import AutoresetMode, SyncVectorEnv

from msviper_gym.layout import FeatureLayout, get_feature_layout
from msviper_gym.sensors import LidarSpec
from msviper_gym.wrappers import (
    BatchShapeError,
    FeatureStack,
    GoalPolarObservation,
    GridHistoryObservation,
    GridSpec,
    NavigationFeatureObservation,
    NavigationFeatureVectorObservation,
    ObservationSpaceError,
    OccupancyGridObservation,
    PreviousActionObservation,
)

LIDAR = LidarSpec()
W = (LIDAR.fov[1] - LIDAR.fov[0]) / 10


class RandomNavEnv(gym.Env):
    """Seeded random episodes (2–6 steps) with the Indoor-v0 observation contract."""

    def __init__(self, *, n_actions=6, with_prev=True, cartesian=False, lidar_spec=LIDAR):
        self.lidar_spec = lidar_spec
        n = lidar_spec.n_beams
        self.cartesian = cartesian
        goal = (
            spaces.Box(-8.0, 8.0, (2,), np.float32)
            if cartesian
            else spaces.Box(
                np.array([0.0, -np.pi], np.float32),
                np.array([10.0, np.pi], np.float32),
                dtype=np.float32,
            )
        )
        entries = {"scan": spaces.Box(0.0, lidar_spec.max_range, (n,), np.float32), "goal": goal}
        if with_prev:
            entries["prev_action"] = spaces.Discrete(n_actions)
        self.observation_space = spaces.Dict(entries)
        self.action_space = spaces.Discrete(n_actions)
        self.with_prev = with_prev

    def _obs(self, action):
        rng = self.np_random
        n = self.lidar_spec.n_beams
        far = rng.random(n) < 0.7
        scan = np.where(far, self.lidar_spec.max_range, rng.uniform(0.0, 4.2, n))
        scan = np.minimum(scan, self.lidar_spec.max_range).astype(np.float32)
        if self.cartesian:
            goal = rng.uniform(-8.0, 8.0, 2).astype(np.float32)
        else:
            goal = np.array([rng.uniform(0, 10), rng.uniform(-np.pi, np.pi)], np.float32)
        obs = {"scan": scan, "goal": goal}
        if self.with_prev:
            obs["prev_action"] = int(action)
        return obs

    def reset(self, *, seed=None, options=None):
        super().reset(seed=seed)
        self.t, self.length = 0, int(self.np_random.integers(2, 7))
        return self._obs(3), {}

    def step(self, action):
        self.t += 1
        return self._obs(action), 0.0, self.t >= self.length, False, {}


class ScriptedEnv(gym.Env):
    """Scans from a script (``t = 0`` at reset), a fixed goal, prev_action as in Indoor-v0."""

    def __init__(self, scans, goal=(4.0, -0.5)):
        self.lidar_spec = LIDAR
        self.scans = scans
        self.goal = np.array(goal, np.float32)
        self.observation_space = spaces.Dict(
            {
                "scan": spaces.Box(0.0, 4.0, (512,), np.float32),
                "goal": spaces.Box(
                    np.array([0.0, -np.pi], np.float32),
                    np.array([12.0, np.pi], np.float32),
                    dtype=np.float32,
                ),
                "prev_action": spaces.Discrete(15),
            }
        )
        self.action_space = spaces.Discrete(15)

    def reset(self, *, seed=None, options=None):
        super().reset(seed=seed)
        self.t = 0
        return {"scan": self.scans[0], "goal": self.goal, "prev_action": 3}, {}

    def step(self, action):
        self.t += 1
        obs = {"scan": self.scans[self.t], "goal": self.goal, "prev_action": int(action)}
        return obs, 0.0, self.t == len(self.scans) - 1, False, {}


def post(r, sector):
    """A scan with a small obstacle at range r in the middle of ``sector``."""
    scan = np.full(512, 4.0, np.float32)
    scan[np.abs(LIDAR.angles - (LIDAR.fov[0] + (sector + 0.5) * W)) < 0.015] = r
    return scan


def wall(x):
    """A scan of an endless wall across the front at distance x (analytic ranges)."""
    with np.errstate(divide="ignore"):
        r = np.where(np.cos(LIDAR.angles) > 0, x / np.cos(LIDAR.angles), np.inf)
    return np.minimum(r, 4.0).astype(np.float32)


def lit(obs, lag):
    """(ring, sector) pairs lit at ``lag`` of a 213-feature vector."""
    return {divmod(int(c), 10) for c in np.flatnonzero(obs[lag * 70 : (lag + 1) * 70])}


def chain(env, **goal_kwargs):
    """The four single wrappers, the long way round."""
    env = OccupancyGridObservation(env)
    env = GridHistoryObservation(env, history=3)
    env = GoalPolarObservation(env, **goal_kwargs)
    return PreviousActionObservation(env)


def flatten(obs):
    return np.concatenate([obs["grid"].astype(np.float32), obs["goal"], obs["prev_action"]]).astype(
        np.float32
    )


# ---------------------------------------------------------------- the 213-vector
def test_space_and_layout_are_the_papers():
    env = NavigationFeatureObservation(RandomNavEnv())
    space = env.observation_space
    assert space.shape == (213,) and space.dtype == np.float32
    assert np.all(space.low[:210] == 0) and np.all(space.high[:210] == 1)
    assert space.low[210] == 0 and space.high[210] == 10.0
    assert space.low[211] == np.float32(-np.pi) and space.high[211] == np.float32(np.pi)
    assert (space.low[212], space.high[212]) == (0.0, 5.0)
    layout = env.feature_layout
    assert layout == FeatureLayout.navigation(
        GridSpec(), 3, LIDAR, goal_distance_high=10.0, prev_action_bounds=(0, 5)
    )
    assert layout.names[:2] == ("grid[l0,r0,s0]", "grid[l0,r0,s1]")
    assert layout.names[210:] == ("goal_distance", "goal_angle", "prev_action")
    assert layout.grid_index(2, 6, 9) == 209
    assert np.array_equal(
        np.stack(layout.bounds()).astype(np.float32), np.stack([space.low, space.high])
    )
    assert get_feature_layout(env) is layout
    assert get_feature_layout(gym.wrappers.TimeLimit(env, 5)) is layout


def test_moving_obstacle_lights_known_cells_at_every_lag():
    # A → B → C → wall → empty. A: ring 5 sector 5; B: ring 4 sector 5; C: ring 3 sector 6.
    scans = [post(2.5, 5), post(1.5, 5), post(0.8, 6), wall(1.5), np.full(512, 4.0, np.float32)]
    a, b, c = {(5, 5)}, {(4, 5)}, {(3, 6)}
    w = {(4, s) for s in (3, 4, 5, 6)} | {(5, s) for s in (2, 3, 6, 7)} | {(6, 2), (6, 7)}
    env = NavigationFeatureObservation(ScriptedEnv(scans))
    obs, _ = env.reset(seed=0)
    assert [lit(obs, k) for k in range(3)] == [a, a, a]
    assert obs[210:].tolist() == pytest.approx([4.0, -0.5, 3.0])
    expected = [[b, a, a], [c, b, a], [w, c, b], [set(), w, c]]
    for action, lags in zip([0, 7, 14, 2], expected, strict=True):
        obs, *_ = env.step(action)
        assert [lit(obs, k) for k in range(3)] == lags
        assert obs[212] == action
        assert env.observation_space.contains(obs)
    assert np.count_nonzero(obs[:210]) == len(w) + len(c)


@pytest.mark.parametrize(
    ("env_kwargs", "goal_kwargs"),
    [
        ({}, {}),
        ({"cartesian": True}, {"goal_format": "cartesian", "max_distance": 6.0}),
        ({"with_prev": False, "n_actions": 15}, {"max_distance": 3.0}),
    ],
)
def test_navigation_equals_the_chain_of_single_wrappers(env_kwargs, goal_kwargs):
    nav_goal = {
        ("max_goal_distance" if k == "max_distance" else k): v for k, v in goal_kwargs.items()
    }
    nav = NavigationFeatureObservation(RandomNavEnv(**env_kwargs), **nav_goal)
    ref = chain(RandomNavEnv(**env_kwargs), **goal_kwargs)
    assert nav.observation_space.shape == (213,)
    for seed in range(3):
        x, _ = nav.reset(seed=seed)
        y, _ = ref.reset(seed=seed)
        assert np.array_equal(x, flatten(y))
        rng = np.random.default_rng(seed)
        for _ in range(12):
            action = int(rng.integers(nav.action_space.n))
            x, _, term, trunc, _ = nav.step(action)
            y, *_ = ref.step(action)
            assert x.dtype == np.float32
            assert np.array_equal(x, flatten(y))
            assert nav.observation_space.contains(x)
            if term or trunc:
                break


def test_navigation_passes_gymnasiums_env_checker():
    from gymnasium.utils.env_checker import check_env

    with warnings.catch_warnings():
        warnings.simplefilter("ignore")
        check_env(NavigationFeatureObservation(RandomNavEnv()), skip_render_check=True)


def test_navigation_rejects_unusable_envs():
    env = RandomNavEnv()
    env.observation_space = spaces.Box(0, 4, (512,))
    with pytest.raises(ObservationSpaceError, match="expected a Dict"):
        NavigationFeatureObservation(env)
    env = RandomNavEnv()
    env.observation_space = spaces.Dict({"scan": env.observation_space["scan"]})
    with pytest.raises(ObservationSpaceError, match="unknown observation Dict key 'goal'"):
        NavigationFeatureObservation(env)
    with pytest.raises(ObservationSpaceError, match=r"shape \(64,\), got \(512,\)"):
        NavigationFeatureObservation(
            _without_lidar_spec(RandomNavEnv()), lidar_spec=LidarSpec(n_beams=64)
        )


def _without_lidar_spec(env):
    del env.lidar_spec
    return env


def test_navigation_with_another_grid_and_history():
    spec = GridSpec(ring_edges=(0.2, 1.0, 4.0), n_sectors=4)
    env = NavigationFeatureObservation(RandomNavEnv(), spec, history=2)
    assert env.observation_space.shape == (2 * 8 + 3,)
    assert env.feature_layout.names[8] == "grid[l1,r0,s0]"
    obs, _ = env.reset(seed=1)
    assert np.array_equal(obs[:8], obs[8:16])


# ---------------------------------------------------------------- FeatureStack
def raw(obs):
    return obs["scan"], obs["goal"], obs["prev_action"]


def test_feature_stack_matches_the_single_env_wrapper_with_autoresets():
    n = 4
    envs = [RandomNavEnv() for _ in range(n)]
    refs = [NavigationFeatureObservation(RandomNavEnv()) for _ in range(n)]
    stack = FeatureStack(n, LIDAR, GridSpec(), 3, goal_distance_high=10.0, n_actions=6)
    assert stack.single_observation_space == refs[0].observation_space
    assert stack.feature_layout == refs[0].feature_layout
    first = [env.reset(seed=i)[0] for i, env in enumerate(envs)]
    want = np.stack([ref.reset(seed=i)[0] for i, ref in enumerate(refs)])
    got = stack.reset(None, *(np.stack(v) for v in zip(*map(raw, first), strict=True)))
    assert got.shape == (n, 213) and np.array_equal(got, want)
    rng = np.random.default_rng(0)
    ended = np.zeros(n, bool)
    for _ in range(25):
        actions = rng.integers(6, size=n)
        obs, want, restart = [], [], ended.copy()
        for i in range(n):
            if ended[i]:  # NEXT_STEP-style autoreset: this step brings the reset observation
                o, _ = envs[i].reset()
                w, _ = refs[i].reset()
                ended[i] = False
            else:
                o, _, term, trunc, _ = envs[i].step(actions[i])
                w, _, rterm, rtrunc, _ = refs[i].step(actions[i])
                assert (term, trunc) == (rterm, rtrunc)
                ended[i] = term or trunc
            obs.append(o)
            want.append(w)
        scans, goals, prev = (np.stack(v) for v in zip(*map(raw, obs), strict=True))
        got = stack.step(scans, goals, prev, reset_mask=restart)
        assert np.array_equal(got, np.stack(want))
    assert restart.any() or ended.any()


def _batch(n, seed):
    rng = np.random.default_rng(seed)
    scans = np.minimum(rng.uniform(0, 5, (n, 512)), 4).astype(np.float32)
    goals = np.column_stack([rng.uniform(0, 9, n), rng.uniform(-3, 3, n)]).astype(np.float32)
    return scans, goals, rng.integers(6, size=n)


def test_partial_reset_leaves_the_other_rows_alone():
    stack = FeatureStack(5, n_actions=6)
    stack.reset(None, *_batch(5, 0))
    stack.step(*_batch(5, 1))
    before = stack.observation
    scans, goals, prev = _batch(2, 2)
    after = stack.reset([3, 1], scans, goals, prev)
    keep = [0, 2, 4]
    assert np.array_equal(after[keep], before[keep])
    single = FeatureStack(1, n_actions=6).reset(None, scans[:1], goals[:1], prev[:1])
    assert np.array_equal(after[3], single[0])  # rows follow the order of env_indices
    assert np.array_equal(after[3, :70], after[3, 70:140])
    mask = np.array([False, False, True, False, False])
    masked = stack.reset(mask, *(a[:1] for a in _batch(1, 3)))
    assert np.array_equal(masked[[0, 1, 3, 4]], after[[0, 1, 3, 4]])


def test_step_reset_mask_refills_only_the_masked_rows():
    stack = FeatureStack(3, n_actions=6)
    stack.reset(None, *_batch(3, 0))
    previous = stack.observation
    scans, goals, prev = _batch(3, 1)
    out = stack.step(scans, goals, prev, reset_mask=[False, True, False])
    assert np.array_equal(out[[0, 2], 70:140], previous[[0, 2], 0:70])  # shifted
    assert np.array_equal(out[1, 70:140], out[1, 0:70])  # refilled
    assert np.array_equal(out[1, 140:210], out[1, 0:70])
    assert out[:, 212].tolist() == prev.tolist()


def test_feature_stack_copy_semantics():
    stack = FeatureStack(2, n_actions=6)
    a = stack.reset(None, *_batch(2, 0))
    b = stack.step(*_batch(2, 1), copy=False)
    assert not np.array_equal(a, b)
    assert b is stack.step(*_batch(2, 2), copy=False)  # the internal buffer, reused
    assert stack.observation is not stack.observation


def test_feature_stack_accepts_float64_and_other_integer_inputs():
    scans, goals, prev = _batch(3, 4)
    x = FeatureStack(3, n_actions=6).reset(None, scans, goals, prev)
    y = FeatureStack(3, n_actions=6).reset(
        None, scans.astype(np.float64), goals.astype(np.float64), prev.astype(np.int32)
    )
    # Random readings are never exactly on a ring edge, so both dtypes give the same cells.
    assert np.array_equal(x, y)


def test_feature_stack_rejects_bad_input():
    stack = FeatureStack(3, n_actions=6)
    scans, goals, prev = _batch(3, 0)
    with pytest.raises(BatchShapeError, match=r"expected \(3, 512\)"):
        stack.step(scans[:2], goals, prev)
    with pytest.raises(BatchShapeError, match=r"goals have shape \(3, 3\)"):
        stack.step(scans, np.zeros((3, 3)), prev)
    with pytest.raises(BatchShapeError, match="prev_actions"):
        stack.step(scans, goals, prev[:2])
    with pytest.raises(BatchShapeError, match="reset_mask has 2 entries"):
        stack.step(scans, goals, prev, reset_mask=[True, False])
    with pytest.raises(BatchShapeError, match="out of range"):
        stack.reset([3], scans[:1], goals[:1], prev[:1])
    with pytest.raises(BatchShapeError, match="repeat"):
        stack.reset([1, 1], scans[:2], goals[:2], prev[:2])
    with pytest.raises(BatchShapeError, match=r"shape \(3,\)"):
        stack.reset(np.array([True, False]), scans[:1], goals[:1], prev[:1])
    with pytest.raises(BatchShapeError, match="num_envs"):
        FeatureStack(0)
    with pytest.raises(BatchShapeError, match="not both"):
        FeatureStack(1, n_actions=6, action_bounds=(0, 5))
    with pytest.raises(ObservationSpaceError, match="Did you mean 'polar'"):
        FeatureStack(1, goal_format="polr")


def test_feature_stack_spaces():
    stack = FeatureStack(4, max_goal_distance=5.0, goal_distance_high=9.0, action_bounds=(1, 6))
    assert stack.n_features == 213
    assert stack.observation_space.shape == (4, 213)
    assert stack.single_observation_space.high[210] == 5.0
    assert (stack.single_observation_space.low[212], stack.single_observation_space.high[212]) == (
        1,
        6,
    )
    scans, goals, prev = _batch(4, 0)
    out = stack.reset(None, scans, goals, prev + 1)
    assert stack.observation_space.contains(out)
    assert "num_envs=4" in repr(stack)


# ---------------------------------------------------------------- vector env
def _reference_rollout(n, seed, steps, actions_seed):
    refs = [NavigationFeatureObservation(RandomNavEnv(with_prev=False)) for _ in range(n)]
    rows = [[ref.reset(seed=seed + i)[0]] for i, ref in enumerate(refs)]
    rng = np.random.default_rng(actions_seed)
    ended = [False] * n
    all_actions = []
    for _ in range(steps):
        actions = rng.integers(6, size=n)
        all_actions.append(actions)
        for i, ref in enumerate(refs):
            if ended[i]:
                obs, _ = ref.reset()
                ended[i] = False
            else:
                obs, _, term, trunc, _ = ref.step(actions[i])
                ended[i] = term or trunc
            rows[i].append(obs)
    return np.stack([np.stack(r) for r in rows], axis=1), all_actions


def test_vector_wrapper_matches_single_envs_through_next_step_autoreset():
    n, seed = 3, 10
    want, actions = _reference_rollout(n, seed, 20, 1)
    venv = SyncVectorEnv([lambda: RandomNavEnv(with_prev=False) for _ in range(n)])
    env = NavigationFeatureVectorObservation(venv)
    assert env.single_observation_space.shape == (213,)
    assert env.observation_space.shape == (n, 213)
    assert get_feature_layout(env) is env.feature_layout
    obs, _ = env.reset(seed=seed)
    assert np.array_equal(obs, want[0])
    for t, a in enumerate(actions, start=1):
        obs, *_ = env.step(a)
        assert np.array_equal(obs, want[t]), t


def test_vector_wrapper_partial_reset_when_autoreset_is_disabled():
    n = 3
    venv = SyncVectorEnv(
        [lambda: RandomNavEnv() for _ in range(n)], autoreset_mode=AutoresetMode.DISABLED
    )
    env = NavigationFeatureVectorObservation(venv)
    obs, _ = env.reset(seed=0)
    done = np.zeros(n, bool)
    while not done.any():
        obs, _, term, trunc, _ = env.step(np.zeros(n, int))
        done = term | trunc
    before = obs.copy()
    obs, _ = env.reset(options={"reset_mask": done})
    assert np.array_equal(obs[~done], before[~done])
    for i in np.flatnonzero(done):
        assert np.array_equal(obs[i, :70], obs[i, 140:210])
        assert obs[i, 212] == 3.0


def test_layout_is_found_inside_a_sync_vector_env_of_wrapped_envs():
    venv = SyncVectorEnv([lambda: NavigationFeatureObservation(RandomNavEnv()) for _ in range(2)])
    layout = get_feature_layout(venv)
    assert layout is not None and len(layout) == 213
