"""The warehouse generator: seeded and reproducible, rooms joined by doors, shelves and rotated
boxes, and every layout connected (an independent flood fill at the robot's clearance)."""

from __future__ import annotations

import math

import numpy as np
import pytest
from scipy import ndimage

from msviper_gym.envs.findfollow import WarehouseLayout, load_scenarios, sample_layout

SET = load_scenarios()
ROBOT_R = SET.robot.radius
CELL = 0.1


def layouts(stage: str, seeds: range) -> list[WarehouseLayout]:
    return [sample_layout(SET.get(stage), SET.robot, np.random.default_rng(s)) for s in seeds]


def segment_distance(px: np.ndarray, py: np.ndarray, segs: np.ndarray) -> np.ndarray:
    """Distance from each point to the nearest segment (vectorised numpy; points x segments)."""
    ax, ay, bx, by = (segs[:, k][None, :] for k in range(4))
    ex, ey = bx - ax, by - ay
    len2 = np.maximum(ex * ex + ey * ey, 1e-18)
    f = np.clip(((px[:, None] - ax) * ex + (py[:, None] - ay) * ey) / len2, 0.0, 1.0)
    return np.hypot(px[:, None] - ax - f * ex, py[:, None] - ay - f * ey).min(axis=1)


def free_components(layout: WarehouseLayout) -> tuple[np.ndarray, float, float]:
    """Label the cells whose centre keeps the robot radius from every segment (4-connected)."""
    w, h = layout.world.room
    xs = (np.arange(math.ceil(w / CELL)) + 0.5) * CELL
    ys = (np.arange(math.ceil(h / CELL)) + 0.5) * CELL
    gx, gy = np.meshgrid(xs, ys)
    d = segment_distance(gx.ravel(), gy.ravel(), layout.world.segments).reshape(gx.shape)
    inside = (gx > 0) & (gx < w) & (gy > 0) & (gy < h)
    labels, _ = ndimage.label((d > ROBOT_R) & inside)
    return labels, w, h


def label_at(labels: np.ndarray, x: float, y: float) -> int:
    return int(labels[int(y / CELL), int(x / CELL)])


def check_connected(layout: WarehouseLayout) -> None:
    labels, _, _ = free_components(layout)
    start = label_at(labels, *layout.world.robot[:2])
    assert start > 0, "the robot starts in free space"
    for cx, cy, *_ in layout.doors:
        assert label_at(labels, cx, cy) == start, "every door is reachable"
    for x, y in layout.route:
        assert label_at(labels, x, y) == start, "the person's whole route is reachable"
    assert label_at(labels, *layout.world.ped_pos[0]) == start


@pytest.mark.parametrize("stage", ["exit", "find", "follow"])
def test_every_layout_is_connected(stage: str) -> None:
    for layout in layouts(stage, range(8)):
        check_connected(layout)


@pytest.mark.slow
@pytest.mark.parametrize("stage", ["exit", "find", "follow"])
def test_hundreds_of_layouts_are_connected(stage: str) -> None:
    for layout in layouts(stage, range(100, 250)):
        check_connected(layout)


def test_rooms_and_doors_form_a_connected_graph() -> None:
    for layout in layouts("find", range(20)):
        n_rooms = len(layout.rooms)
        assert n_rooms == 6
        seen, todo = {layout.start_room}, [layout.start_room]
        while todo:
            r = todo.pop()
            for a, b in layout.door_rooms:
                for u, v in ((a, b), (b, a)):
                    if u == r and v not in seen:
                        seen.add(int(v))
                        todo.append(int(v))
        assert len(seen) == n_rooms
        assert len(layout.doors) >= n_rooms - 1
        lo, hi = SET.get("find").warehouse.door_width
        assert ((layout.doors[:, 2] >= lo) & (layout.doors[:, 2] <= hi)).all()
        assert (layout.doors[:, 2] > 2 * ROBOT_R).all()


def test_same_seed_same_warehouse_and_seeds_differ() -> None:
    for stage in ("exit", "follow"):
        a, b = layouts(stage, range(3, 4))[0], layouts(stage, range(3, 4))[0]
        for name in ("segments", "ped_pos", "ped_waypoints", "robot", "goal"):
            np.testing.assert_array_equal(getattr(a.world, name), getattr(b.world, name))
        np.testing.assert_array_equal(a.doors, b.doors)
        c = layouts(stage, range(4, 5))[0]
        assert not np.array_equal(a.world.robot, c.world.robot)


def test_shelves_boxes_and_the_start_room() -> None:
    rotated = shelves = 0
    for layout in layouts("find", range(30)):
        world = layout.world
        x, y, _ = world.robot
        x0, y0, x1, y1 = layout.rooms[layout.start_room]
        assert x0 < x < x1 and y0 < y < y1
        # the robot starts clear of everything, and the person starts in another room
        assert segment_distance(np.array([x]), np.array([y]), world.segments)[0] > ROBOT_R
        px, py = world.ped_pos[0]
        assert not (x0 < px < x1 and y0 < py < y1)
        first_box = layout.n_walls + 4 * layout.n_shelves
        shelves += layout.n_shelves
        # no shelf stands in the start room
        shelf_rows = world.segments[layout.n_walls:first_box]
        mid = (shelf_rows[:, :2] + shelf_rows[:, 2:4]) / 2
        assert not ((mid[:, 0] > x0) & (mid[:, 0] < x1) & (mid[:, 1] > y0) & (mid[:, 1] < y1)).any()
        boxes = world.segments[first_box:]
        angles = np.arctan2(boxes[:, 3] - boxes[:, 1], boxes[:, 2] - boxes[:, 0]) % (np.pi / 2)
        rotated += int((np.minimum(angles, np.pi / 2 - angles) > 0.05).sum())
    assert shelves > 0 and rotated > 0


def test_follow_starts_behind_the_person_in_the_band() -> None:
    band = SET.get("follow").following.band
    for layout in layouts("follow", range(20)):
        world = layout.world
        rx, ry, heading = world.robot
        px, py = world.ped_pos[0]
        d = math.hypot(px - rx, py - ry)
        assert band[0] <= d <= band[1]
        assert math.isclose(heading, math.atan2(py - ry, px - rx))
        v = world.ped_vel[0]
        assert (px - rx) * v[0] + (py - ry) * v[1] >= 0.5 * d * np.hypot(*v) - 1e-9


def test_route_is_a_loop_through_doors() -> None:
    for layout in layouts("find", range(10)):
        route = layout.route
        assert len(route) >= 2
        k = len(route)
        # walking out and back the same way: the route reads the same backwards from point 0
        if k > 2:
            np.testing.assert_array_equal(route[1:], route[1:][::-1])


def test_compiled_hypot_is_cpythons_math_hypot_bit_for_bit() -> None:
    # The compiled generator measures with py_hypot so that it draws the warehouses the Python
    # generator drew; the C library's hypot differs from CPython's in the last bit for about
    # 0.6% of inputs, which would move points and change later decisions.
    from msviper_gym.envs.findfollow.generator import py_hypot

    rng = np.random.default_rng(3)
    values = np.concatenate([rng.uniform(-20.0, 20.0, 40_000), rng.uniform(-1e-3, 1e-3, 10_000),
                             rng.normal(0.0, 1e6, 10_000)])
    pairs = list(zip(values[::2].tolist(), values[1::2].tolist(), strict=True))
    special = [0.0, -0.0, 5e-324, -2.2250738585072014e-308, 1e-310, 1.0, 3.0, 4.0, 1e308,
               math.inf, -math.inf]
    pairs += [(a, b) for a in special for b in special]
    for a, b in pairs:
        assert py_hypot(a, b) == math.hypot(a, b), (a, b)
    assert math.isnan(py_hypot(math.nan, 1.0)) and py_hypot(math.nan, math.inf) == math.inf
