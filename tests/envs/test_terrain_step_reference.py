"""The terrain env's faster step against its earlier, plainer code, kept here as the reference.

``ReferenceTerrainEnv`` is ``TerrainEnv`` with the per-step code as it was before the speed-up:
the height scan's points stacked with ``np.vstack``/``np.column_stack`` for every ray cast, the
observation assembled by index arrays, the fault check by ``np.linalg.norm``, the scenario looked
up on every step and the stuck check scanning a window of ``(position, driving)`` pairs. Two
envs (each with its own pybullet client) run the same seeds and actions; every observation,
reward, ending and info value must be identical, bit for bit.
"""

from __future__ import annotations

import dataclasses
import math
from collections import deque
from typing import Any

import gymnasium as gym
import numpy as np
import pybullet
import pytest

from msviper_gym.envs.terrain import TerrainEnv, load_scenarios
from msviper_gym.envs.terrain.env import _check_action
from msviper_gym.envs.terrain.physics import _TERRAIN_GROUP


class ReferenceTerrainEnv(TerrainEnv):
    """The step of ``TerrainEnv`` before its speed-up (written plainly, slower)."""

    def _ray_heights(self, xy: np.ndarray, top: float, bottom: float) -> np.ndarray:
        starts = np.column_stack([xy, np.full(len(xy), top)])
        ends = np.column_stack([xy, np.full(len(xy), bottom)])
        hits = pybullet.rayTestBatch(starts.tolist(), ends.tolist(), collisionFilterMask=_TERRAIN_GROUP,
                                     physicsClientId=self.world._id)
        return np.array([h[3][2] if h[0] >= 0 else np.nan for h in hits], dtype=np.float64)

    def _elevation(self, state: Any) -> np.ndarray:
        cos, sin = math.cos(state.yaw), math.sin(state.yaw)
        rot = np.array([[cos, -sin], [sin, cos]])
        points = np.vstack([state.position[:2], state.position[:2] + self._scan_offsets @ rot.T])
        z = state.position[2]
        h = self._ray_heights(points, z + self.scenarios.height_scan.ray_height, z - self.scenarios.height_scan.ray_height)
        limit = self.scenarios.height_scan.max_abs
        base = h[0] if np.isfinite(h[0]) else z
        rel = np.where(np.isfinite(h[1:]), h[1:] - base, -limit)
        return np.clip(rel, -limit, limit)

    def __init__(self, *args: Any, **kwargs: Any) -> None:
        super().__init__(*args, **kwargs)
        self._index = {g: self.feature_layout.indices(group=g) for g in ("imu", "attitude", "elevation")}

    def _observe(self, state: Any, distance: float, angle: float, prev_action: int) -> np.ndarray:
        obs = np.empty(len(self.feature_layout), dtype=np.float32)
        obs[0], obs[1], obs[2] = distance, angle, prev_action
        obs[self._index["imu"]] = self._rates.ravel()
        obs[self._index["attitude"]] = (state.roll, state.pitch)
        obs[self._index["elevation"]] = self._elevation(state)
        return np.clip(obs, self._low, self._high)

    def _fault(self, state: Any) -> bool:
        return (
            not state.is_finite()
            or float(np.linalg.norm(state.linear_velocity)) > self._physics.max_speed
            or float(np.abs(state.body_rates).max()) > self._physics.max_rate
        )

    def _max_steps(self) -> int:
        steps = self.scenarios.get(self._scenario).max_steps(self.dt)
        return steps if self.max_episode_steps is None else min(steps, self.max_episode_steps)

    def reset(self, *, seed: int | None = None, options: dict[str, Any] | None = None) -> Any:
        out = super().reset(seed=seed, options=options)
        self._window = deque(maxlen=self._stuck_window + 1)
        self._window.append((self._last_state.position[:2].copy(), True))
        return out

    def _is_stuck(self) -> bool:
        window = self._window
        if len(window) <= self._stuck_window:
            return False
        if not all(driving for _, driving in list(window)[1:]):
            return False
        return float(np.linalg.norm(window[-1][0] - window[0][0])) < self._term.stuck_distance

    def step(self, action: Any) -> Any:

        if not self._started:
            raise gym.error.ResetNeeded("call reset() before step()")
        a = _check_action(action, self.action_table.n)
        linear, angular = self._velocities[a]
        self.world.drive(float(linear), float(angular))
        self.world.step(self._physics.substeps)
        state = self.world.state()
        self._steps += 1
        if self._fault(state):
            self._started = False
            self._broken = True
            prev = self._last_state
            return self._obs.copy(), float(self._rewards.physics_fault), True, False, self._info(
                prev, np.zeros(2), self._distance, physics_fault=True
            )
        self._rates[1:] = self._rates[:-1].copy()
        self._rates[0] = state.body_rates[:2]
        distance, angle = self._goal_polar(state)
        self._path_length += float(np.linalg.norm(state.position[:2] - self._last_state.position[:2]))
        self.path.append(state.position.copy())
        self._window.append((state.position[:2].copy(), bool(self.action_table.fractions[a, 0] > 0.0)))
        self._obs = self._observe(state, distance, angle, a)
        r = self._rewards
        vibration = self._vibration()
        reward = r.progress * (self._distance - distance) + r.step - r.vibration * vibration
        half = self.heightfield.half_size if self.heightfield is not None else math.inf
        flags: dict[str, bool] = {}
        if abs(state.roll) > self._flip or abs(state.pitch) > self._flip or state.up_z < self._flip_cos:
            flags["flipped"], reward = True, reward + r.flipped
        elif max(abs(state.position[0]), abs(state.position[1])) > half - self._term.border:
            flags["off_terrain"], reward = True, reward + r.off_terrain
        elif distance <= self.scenarios.get(self._scenario).goal_radius:
            flags["is_success"], reward = True, reward + r.goal
        elif self._is_stuck():
            flags["stuck"], reward = True, reward + r.stuck
        terminated = bool(flags)
        truncated = not terminated and self._steps >= self._max_steps()
        if truncated:
            flags["timeout"] = True
        self._distance = distance
        self._last_state = state
        executed = np.array([state.forward_speed, state.body_rates[2]])
        return self._obs.copy(), float(reward), terminated, truncated, self._info(state, executed, distance, **flags)


def _same(a: Any, b: Any) -> bool:
    if isinstance(a, np.ndarray) or isinstance(b, np.ndarray):
        return np.asarray(a).dtype == np.asarray(b).dtype and np.array_equal(a, b, equal_nan=True)
    if isinstance(a, float) and isinstance(b, float) and math.isnan(a):
        return math.isnan(b)
    return type(a) is type(b) and a == b


def _run_both(make: Any, seeds: list[int], steps: int, rng_seed: int, drive: float = 0.5) -> dict[str, int]:
    """Step a TerrainEnv and a ReferenceTerrainEnv with the same seeds and random actions
    (``drive`` of them full speed ahead); assert every output equal; count the endings."""
    fast, ref = make(TerrainEnv), make(ReferenceTerrainEnv)
    rng = np.random.default_rng(rng_seed)
    endings: dict[str, int] = {}
    try:
        for seed in seeds:
            out_f, out_r = fast.reset(seed=seed), ref.reset(seed=seed)
            assert np.array_equal(out_f[0], out_r[0])
            for _ in range(steps):
                a = 2 if rng.random() < drive else int(rng.integers(15))
                obs_f, rew_f, term_f, trunc_f, info_f = fast.step(a)
                obs_r, rew_r, term_r, trunc_r, info_r = ref.step(a)
                assert obs_f.dtype == obs_r.dtype and np.array_equal(obs_f, obs_r)
                assert (rew_f, term_f, trunc_f) == (rew_r, term_r, trunc_r)
                assert info_f.keys() == info_r.keys()
                for key in info_f:
                    assert _same(info_f[key], info_r[key]), key
                if term_f or trunc_f:
                    for flag in ("is_success", "flipped", "stuck", "off_terrain", "timeout"):
                        endings[flag] = endings.get(flag, 0) + int(info_f[flag])
                    fast.reset()
                    ref.reset()
    finally:
        fast.close()
        ref.close()
    return endings


@pytest.mark.parametrize("scenario", ["flat", "bumps", "rough", "washboard"])
def test_the_step_matches_the_reference_bit_for_bit(scenario: str) -> None:
    _run_both(lambda cls: cls(scenario), seeds=[0, 1], steps=120, rng_seed=7)


def test_endings_match_the_reference_stuck_and_timeout() -> None:
    """A robot too weak to move gets stuck after 5 s of driving (the stuck window); a short
    time limit truncates: both ends come on the same step in both envs."""
    s = load_scenarios()
    weak = dataclasses.replace(s, robot=dataclasses.replace(s.robot, max_wheel_torque=0.01))
    endings = _run_both(lambda cls: cls("flat", scenario_file=weak), seeds=[0], steps=200, rng_seed=1, drive=0.98)
    assert endings.get("stuck", 0) >= 1
    endings = _run_both(lambda cls: cls("rough", max_episode_steps=25), seeds=[3], steps=60, rng_seed=2)
    assert endings.get("timeout", 0) + endings.get("is_success", 0) >= 2


def test_reset_options_switch_the_scenario_in_both() -> None:
    fast, ref = TerrainEnv("flat"), ReferenceTerrainEnv("flat")
    try:
        for name in ("bumps", "washboard"):
            a, _ = fast.reset(seed=4, options={"scenario": name})
            b, _ = ref.reset(seed=4, options={"scenario": name})
            assert np.array_equal(a, b)
            for action in (2, 2, 9, 14, 2):
                assert np.array_equal(fast.step(action)[0], ref.step(action)[0])
    finally:
        fast.close()
        ref.close()
