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


def test_reachable_cells_answers_as_a_breadth_first_fill_does() -> None:
    """The connected-runs fill reaches, from any start, exactly the targets that a 4-connected
    labelling of the same free cells (the cell rule written again in numpy) puts in the
    start's component: reachable, cut-off and blocked targets, blocked starts included."""
    from msviper_gym.envs.findfollow.generator import reachable_cells

    rng = np.random.default_rng(11)
    answers = {True: 0, False: 0}
    for layout in layouts("find", range(6)) + layouts("exit", range(6, 9)):
        segs = layout.world.segments
        w, h = layout.world.room
        nx, ny = math.ceil(w / CELL), math.ceil(h / CELL)
        cx0 = (np.arange(nx) + 0.5) * CELL
        cy0 = (np.arange(ny) + 0.5) * CELL
        blocked = np.zeros((ny, nx), dtype=bool)
        for ax, ay, bx, by, _nx, _ny in segs:
            ex, ey = bx - ax, by - ay
            len2 = ex * ex + ey * ey
            cx = (cx0 - ax)[None, :]
            cy = (cy0 - ay)[:, None]
            f = np.minimum(1.0, np.maximum(0.0, (cx * ex + cy * ey) / len2)) if len2 > 0 else 0.0
            dx, dy = cx - f * ex, cy - f * ey
            blocked |= dx * dx + dy * dy < ROBOT_R * ROBOT_R
        labels, _ = ndimage.label(~blocked)  # 4-connected
        for _ in range(20):
            start = rng.uniform(0.0, 1.0, 2) * (w, h)
            targets = rng.uniform(0.0, 1.0, (15, 2)) * (w, h)
            got = reachable_cells(segs, len(segs), w, h, ROBOT_R, CELL, start, targets)
            root = label_at(labels, *start)
            expected = [root > 0 and label_at(labels, x, y) == root for x, y in targets]
            assert got.tolist() == expected
            for answer in expected:
                answers[answer] += 1
    assert min(answers.values()) > 100  # both answers are common


def test_reachable_cells_is_four_connected_on_random_mazes() -> None:
    """Point obstacles at cell centres with a radius under half a cell block exactly their own
    cell: random mazes at 35-55 % density, where diagonal-only contacts and long detours are
    everywhere, reach exactly the cells of the start's 4-connected component."""
    from msviper_gym.envs.findfollow.generator import reachable_cells

    rng = np.random.default_rng(12)
    nx, ny, radius = 40, 30, 0.05
    w, h = nx * CELL, ny * CELL
    answers = {True: 0, False: 0}
    for density in (0.35, 0.45, 0.55):
        for _ in range(10):
            blocked = rng.random((ny, nx)) < density
            jj, ii = np.nonzero(blocked)
            px, py = (ii + 0.5) * CELL, (jj + 0.5) * CELL
            segs = np.stack([px, py, px, py, 0 * px, 0 * py], axis=1)
            labels, _ = ndimage.label(~blocked)
            free = np.argwhere(~blocked)
            start_cell = free[rng.integers(len(free))]
            start = (start_cell[::-1] + 0.5) * CELL
            cells = rng.integers(0, (ny, nx), size=(60, 2))
            targets = (cells[:, ::-1] + 0.5) * CELL
            got = reachable_cells(segs, len(segs), w, h, radius, CELL, start, targets)
            root = labels[tuple(start_cell)]
            expected = [labels[j, i] == root for j, i in cells]
            assert got.tolist() == expected
            for answer in expected:
                answers[answer] += 1
    assert min(answers.values()) > 100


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
