"""The pybullet world of the terrain env: one client per env, the height scan, the wheels."""

from __future__ import annotations

import math
from pathlib import Path

import numpy as np
import pybullet
import pytest

from msviper_gym.envs.terrain import (
    PhysicsClosedError,
    TerrainEnv,
    load_scenarios,
    sample_heightfield,
)
from msviper_gym.envs.terrain.physics import HuskyWorld, robot_urdf


def _episode(env: TerrainEnv, seed: int, actions: list[int]) -> list[np.ndarray]:
    obs, _ = env.reset(seed=seed)
    return [obs] + [env.step(a)[0] for a in actions]


def test_envs_in_one_process_do_not_interfere() -> None:
    actions = [2, 2, 4, 9, 0, 2, 12, 2]
    alone = _episode(TerrainEnv("bumps"), 5, actions)
    a, b = TerrainEnv("bumps"), TerrainEnv("rough")
    assert a.world.client._client != b.world.client._client
    obs_a, _ = a.reset(seed=5)
    b.reset(seed=9)
    interleaved = [obs_a]
    for act in actions:  # step the other env between every step of the first
        b.step(5)
        interleaved.append(a.step(act)[0])
        b.step(2)
    for x, y in zip(alone, interleaved, strict=True):
        assert np.array_equal(x, y)
    a.close()
    b.close()


def test_closing_one_env_leaves_the_others_running_and_releases_its_client() -> None:
    a, b = TerrainEnv("flat"), TerrainEnv("flat")
    a.reset(seed=0)
    b.reset(seed=0)
    cid = a.world.client._client
    a.close()
    a.close()  # idempotent
    assert not pybullet.isConnected(physicsClientId=cid)
    assert pybullet.isConnected(physicsClientId=b.world.client._client)
    for _ in range(20):
        obs, *_ = b.step(2)
    assert np.all(np.isfinite(obs))
    with pytest.raises(PhysicsClosedError, match="closed"):
        a.step(2)
    with pytest.raises(PhysicsClosedError):
        a.reset()
    b.close()


def test_the_height_scan_sees_only_the_terrain_and_matches_the_heightfield() -> None:
    env = TerrainEnv("bumps")
    env.reset(seed=3)
    hf = env.heightfield
    x = hf.coordinates()
    rng = np.random.default_rng(0)
    iy, ix = rng.integers(2, hf.n - 2, size=(2, 40))
    points = np.column_stack([x[ix], x[iy]])
    points[0] = env.world.state().position[:2]  # right under the robot: the ground, not the chassis
    ix[0] = iy[0] = -1
    heights = env.world.ray_heights(points, 10.0, -10.0)
    expected = hf.heights[iy, ix].astype(float)
    expected[0] = hf.height_at(*points[0])
    np.testing.assert_allclose(heights, expected, atol=2e-3)
    assert np.isnan(env.world.ray_heights(np.array([[100.0, 0.0]]), 10.0, -10.0)[0])  # off the terrain
    env.close()


def test_elevation_features_are_relative_to_the_ground_under_the_robot() -> None:
    env = TerrainEnv("flat")
    obs, _ = env.reset(seed=0)
    elevation = obs[env.feature_layout.indices(group="elevation")]
    assert np.all(np.abs(elevation) < 1e-3)  # level ground reads 0 everywhere
    env.close()
    env = TerrainEnv("slopes")
    obs, _ = env.reset(seed=1)
    for _ in range(30):
        obs, *_ = env.step(2)
    grid = obs[env.feature_layout.grid_array("elevation")][0]  # (rings, sectors)
    assert np.abs(grid[-1]).max() > np.abs(grid[0]).max()  # an incline grows with distance
    env.close()


@pytest.mark.parametrize("yaw", [0.0, 0.03, math.pi / 2, math.pi, 1.0])
def test_the_husky_rests_level_at_any_heading(yaw: float) -> None:
    # Bullet's cylinders sink a wheel into a heightfield near grid-aligned headings; spheres do not
    s = load_scenarios()
    world = HuskyWorld(s.robot, s.physics)
    world.set_terrain(sample_heightfield(s.get("flat"), np.random.default_rng(0)))
    world.place_robot(0.0, 0.0, yaw)
    state = world.state()
    assert abs(state.roll) < 0.01 and abs(state.pitch) < 0.01
    assert state.position[2] == pytest.approx(world.ground_offset, abs=0.01)
    world.close()


def test_robot_urdf_keeps_the_husky_and_swaps_only_the_wheel_shapes() -> None:
    original = robot_urdf("husky/husky.urdf", "cylinder")
    variant = robot_urdf("husky/husky.urdf", "sphere")
    assert original.endswith("husky/husky.urdf")
    text = Path(variant).read_text(encoding="utf-8")
    assert text.count("<sphere") == 4 and "<cylinder" not in text and "<visual" not in text
    assert text.count("<inertial") == Path(original).read_text(encoding="utf-8").count("<inertial")
    with pytest.raises(FileNotFoundError, match="pybullet_data"):
        robot_urdf("no/such.urdf")
