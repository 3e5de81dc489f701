"""World physics of the indoor env: robot kinematics, collisions, social-force pedestrians."""

from __future__ import annotations

import math

import numpy as np
import pytest

from msviper_gym.envs.indoor import IndoorEnv, WorldLayout, load_scenarios
from msviper_gym.envs.indoor.scenarios import RobotConfig, ScenarioSet
from msviper_gym.envs.indoor.world import box_segments, room_segments

FWD, STOP, LEFT, FWD_LEFT = 2, 3, 5, 4


def env_with(layout: WorldLayout, **kwargs) -> IndoorEnv:
    env = IndoorEnv("empty", max_episode_steps=10_000, **kwargs)
    env.reset(seed=0, options={"layout": layout})
    return env


def open_room(robot=(5.0, 5.0, 0.0), goal=(9.5, 9.5), **kw) -> WorldLayout:
    return WorldLayout.build(room=(20.0, 20.0), robot=robot, goal=goal, **kw)


def test_straight_line_and_spin_kinematics() -> None:
    env = env_with(open_room())
    for _ in range(10):
        env.step(FWD)  # 0.5 m/s for 1 s
    np.testing.assert_allclose(env.world.robot, [5.5, 5.0, 0.0], atol=1e-12)
    for _ in range(10):
        env.step(LEFT)  # turn on the spot at 1.5 rad/s for 1 s
    np.testing.assert_allclose(env.world.robot, [5.5, 5.0, 1.5], atol=1e-12)


def test_arc_is_integrated_exactly() -> None:
    env = env_with(open_room())
    steps = 20  # 2 s at v = 0.5, w = 1.5: an arc of radius 1/3 m
    for _ in range(steps):
        env.step(FWD_LEFT)
    rho, turn = 0.5 / 1.5, 1.5 * 0.1 * steps
    expected_x = 5.0 + rho * math.sin(turn)
    expected_y = 5.0 + rho * (1 - math.cos(turn))
    x, y, th = env.world.robot
    assert (x, y) == pytest.approx((expected_x, expected_y), abs=1e-12)
    assert th == pytest.approx((turn + math.pi) % (2 * math.pi) - math.pi, abs=1e-12)


def test_heading_stays_wrapped() -> None:
    env = env_with(open_room())
    for _ in range(100):
        env.step(LEFT)
        assert -math.pi <= env.world.robot[2] < math.pi


def test_acceleration_limits_ramp_the_executed_velocity() -> None:
    base = load_scenarios()
    limited = ScenarioSet(
        scenarios=base.scenarios,
        robot=RobotConfig(max_linear_accel=1.0, max_angular_accel=5.0),
        lidar=base.lidar, rewards=base.rewards, social_force=base.social_force,
    )
    env = IndoorEnv("empty", scenario_file=limited)
    env.reset(seed=0, options={"layout": open_room()})
    velocities = [env.step(FWD)[4]["executed_velocity"][0] for _ in range(7)]
    np.testing.assert_allclose(velocities, [0.1, 0.2, 0.3, 0.4, 0.5, 0.5, 0.5], atol=1e-12)
    _, _, _, _, info = env.step(STOP)
    assert info["executed_velocity"][0] == pytest.approx(0.4)


def test_collision_is_geometric_overlap_of_the_robot_disc() -> None:
    r = RobotConfig().radius
    # facing a wall 0.3 m ahead of the robot's surface: 0.05 m per step forward
    env = env_with(open_room(robot=(20.0 - r - 0.3, 5.0, 0.0)))
    hits = []
    for _ in range(8):
        _, reward, terminated, _, info = env.step(FWD)
        hits.append(info["collision"])
        if terminated:
            break
    assert hits == [False] * 5 + [True]  # at 0.05 m clearance still free, then overlap
    assert reward == -20.0


def test_collision_with_box_pillar_and_pedestrian() -> None:
    cases = {
        "box": {"boxes": [((6.0, 5.0), (1.0, 1.0), 0.0)]},
        "pillar": {"pillars": [(6.0, 5.0, 0.5)]},
        "pedestrian": {"pedestrians": [{"pos": (6.0, 5.0), "radius": 0.5}]},
    }
    for name, extra in cases.items():
        env = env_with(open_room(**extra))
        info = {"collision": False}
        steps = 0
        while not info["collision"]:
            *_, info = env.step(FWD)
            steps += 1
            assert steps < 40, name
        if name == "pedestrian":  # it steps back from the robot, so compare with its disc
            assert -0.06 < info["min_ped_distance"] < 0.0
            continue
        # the robot front reached the obstacle's near surface at x = 5.5
        assert env.world.robot[0] + RobotConfig().radius > 5.5 - 1e-9, name
        assert env.world.robot[0] + RobotConfig().radius - 5.5 < 0.06, name


def test_min_ped_distance_is_surface_gap() -> None:
    env = env_with(open_room(pedestrians=[{"pos": (8.0, 5.0), "radius": 0.3}]))
    _, info = env.reset(options={"layout": open_room(pedestrians=[{"pos": (8.0, 5.0), "radius": 0.3}])})
    assert info["min_ped_distance"] == pytest.approx(3.0 - 0.2 - 0.3)
    _, info = env.reset(options={"layout": open_room()})
    assert info["min_ped_distance"] == math.inf


def test_walker_loops_through_its_waypoints() -> None:
    route = [(3.0, 3.0), (9.0, 3.0)]
    ped = {"pos": (3.0, 3.0), "radius": 0.25, "speed": 0.8, "waypoints": route}
    env = env_with(open_room(robot=(15.0, 15.0, 0.0), pedestrians=[ped]))
    xs = []
    for _ in range(400):
        env.step(STOP)
        xs.append(env.world.ped_pos[0, 0])
    xs = np.array(xs)
    assert xs.max() > 8.6 and xs[np.argmax(xs):].min() < 3.4  # went there and came back
    speeds = np.hypot(*env.sim.world.ped_vel[0, :1].T)
    assert speeds.max() <= 1.3 * 0.8 + 1e-12


def test_preferred_speed_is_reached_in_free_space() -> None:
    ped = {"pos": (2.0, 10.0), "radius": 0.25, "speed": 0.7, "waypoints": [(2.0, 10.0), (18.0, 10.0)]}
    env = env_with(open_room(robot=(10.0, 2.0, 0.0), pedestrians=[ped]))
    for _ in range(60):
        env.step(STOP)
    vx, vy = env.sim.world.ped_vel[0, 0]
    assert math.hypot(vx, vy) == pytest.approx(0.7, rel=0.02)


def test_standing_pedestrian_steps_aside_for_the_robot_and_returns() -> None:
    ped = {"pos": (6.0, 5.0), "radius": 0.3, "speed": 0.0}
    env = env_with(open_room(robot=(5.2, 5.0, 0.0), pedestrians=[ped]))
    start_gap = env.sim.world.min_ped[0]
    for _ in range(10):
        env.step(STOP)
    moved = env.world.ped_pos[0].copy()
    assert moved[0] > 6.05  # pushed away from the robot
    assert env.sim.world.min_ped[0] > start_gap
    env.reset(options={"layout": open_room(robot=(1.0, 1.0, 0.0), pedestrians=[{**ped, "pos": (6.4, 5.0),
                                                                                 "waypoints": [(6.0, 5.0)]}])})
    for _ in range(60):
        env.step(STOP)
    np.testing.assert_allclose(env.world.ped_pos[0], [6.0, 5.0], atol=0.02)


def test_pedestrians_avoid_each_other_and_walls() -> None:
    a = {"pos": (2.0, 10.0), "radius": 0.3, "speed": 1.0, "waypoints": [(2.0, 10.0), (18.0, 10.0)]}
    b = {"pos": (18.0, 10.05), "radius": 0.3, "speed": 1.0, "waypoints": [(18.0, 10.05), (2.0, 10.05)]}
    env = env_with(open_room(robot=(10.0, 2.0, 0.0), pedestrians=[a, b]))
    gaps = []
    for _ in range(250):
        env.step(STOP)
        p = env.world.ped_pos
        gaps.append(np.hypot(*(p[0] - p[1])) - 0.6)
    assert min(gaps) > -0.05  # head-on walkers pass each other
    wall = {"pos": (10.0, 0.8), "radius": 0.3, "speed": 1.0,
            "waypoints": [(10.0, 0.8), (10.0, -5.0)]}  # heads into the wall y = 0
    env.reset(options={"layout": open_room(robot=(15.0, 15.0, 0.0), pedestrians=[wall])})
    ys = []
    for _ in range(100):
        env.step(STOP)
        ys.append(env.world.ped_pos[0, 1])
    assert min(ys) > 0.3 - 0.1  # held off the wall by the obstacle force


def test_pedestrians_keep_away_from_the_robot() -> None:
    ped = {"pos": (2.0, 5.0), "radius": 0.3, "speed": 1.0, "waypoints": [(2.0, 5.0), (18.0, 5.0)]}
    env = env_with(open_room(robot=(10.0, 5.0, 0.0), pedestrians=[ped]))
    gaps = []
    for _ in range(200):
        *_, info = env.step(STOP)
        gaps.append(info["min_ped_distance"])
    assert min(gaps) > 0.0  # the walker goes round the stopped robot, no collision


def test_geometry_builders() -> None:
    box = box_segments((1.0, 2.0), (2.0, 1.0), 0.0)
    assert box.shape == (4, 6)
    centre = np.array([1.0, 2.0])
    for ax, ay, bx, by, nx, ny in box:
        mid = np.array([(ax + bx) / 2, (ay + by) / 2])
        assert np.dot([nx, ny], mid - centre) > 0  # outward
        assert math.hypot(nx, ny) == pytest.approx(1.0)
    room = room_segments(4.0, 3.0)
    for ax, ay, bx, by, nx, ny in room:
        mid = np.array([(ax + bx) / 2, (ay + by) / 2])
        assert np.dot([nx, ny], np.array([2.0, 1.5]) - mid) > 0  # inward
