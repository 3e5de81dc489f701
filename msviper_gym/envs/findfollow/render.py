"""Draw a warehouse into a numpy RGB image (the indoor env's rasteriser and window).

The frame shows the rooms (the start room tinted blue), the walls (dark), the shelves (brown)
and boxes (grey), the person's route (a thin red loop), the detector's view cone (yellow, cut
short where walls and boxes occlude it, brighter when the person is in view), the person (red; pink while pausing; ringed when in
view), the workers (orange), the current goal (green), the exit point (a green ring) and the
robot (blue, with a heading tick); optionally the lidar beams. World +y points up.
"""

from __future__ import annotations

import math
from typing import TYPE_CHECKING

import numpy as np

from msviper_gym.envs.findfollow.scenarios import STAGES
from msviper_gym.envs.findfollow.sim import (
    C_HALF_FOV,
    C_RANGE,
    F_EXIT_X,
    F_EXIT_Y,
    F_GOAL_X,
    F_GOAL_Y,
    F_SAVED_X,
    F_SAVED_Y,
    I_PAUSED,
    I_SAVED_K,
    I_STAGE,
    I_VISIBLE,
)
from msviper_gym.envs.indoor.lidar import cast_scan
from msviper_gym.envs.indoor.render import (
    BEAM,
    FLOOR,
    GOAL,
    HIT,
    OBSTACLE,
    WALKER,
    WALL,
    Canvas,
    Image,
    closed_loops,
)

if TYPE_CHECKING:  # pragma: no cover
    from msviper_gym.envs.findfollow.sim import FindFollowSimulation

__all__ = ["render_frame"]

_START_ROOM = (218, 228, 245)
_SHELF = (150, 110, 70)
_PERSON = (215, 40, 40)
_PAUSED = (240, 130, 170)
_ROUTE = (230, 150, 150)
_CONE = (245, 215, 60)


def _boxes(canvas: Canvas, segs: np.ndarray, color: tuple[int, int, int],
           thickness: float = 0.05) -> None:
    """Boxes (closed loops of one-sided faces) filled, other segments as walls ``thickness`` m."""
    loops, rest = closed_loops(segs)
    for quad in loops:
        canvas.polygon(quad, color)
    for k in rest:
        ax, ay, bx, by = segs[k, :4]
        canvas.line(ax, ay, bx, by, WALL, max(2.0, thickness * canvas.scale))


def _cone(canvas: Canvas, sim: FindFollowSimulation, i: int, half: float, reach: float,
          alpha: float) -> None:
    """The detector's view: a fan of rays over its field of view, cut short by walls and
    boxes (the lidar's ray cast), drawn as thin triangles."""
    world = sim.world
    n = max(3, math.ceil(math.degrees(2.0 * half) / 2.0) + 1)
    angles = np.linspace(-half, half, n)
    params = np.array([-half, angles[1] - angles[0], reach])
    ranges = np.empty(n)
    cast_scan(world.pose[i], world.segments[i], world.n_segments[i], world.circles[i],
              world.n_circles[i], world.ped_pos[i], world.ped_radius[i], 0, np.cos(angles),
              np.sin(angles), params, ranges)
    x, y, heading = world.pose[i]
    ex = x + ranges * np.cos(angles + heading)
    ey = y + ranges * np.sin(angles + heading)
    for k in range(n - 1):
        canvas.polygon(np.array([[x, y], [ex[k], ey[k]], [ex[k + 1], ey[k + 1]]]), _CONE, alpha=alpha)


def render_frame(sim: FindFollowSimulation, i: int, *, size: int = 480, beams: bool = False) -> Image:
    """Draw warehouse ``i`` of ``sim`` into a ``(size, size, 3)`` uint8 image."""
    world = sim.world
    layout = sim.layouts[i]
    width, height = (float(v) for v in world.room[i])
    canvas = Canvas(size, width, height)
    canvas.polygon(np.array([[0, 0], [width, 0], [width, height], [0, height]], float), FLOOR)
    segs = world.segments[i, : world.n_segments[i]]
    n_walls = n_shelf_rows = 0
    if layout is not None:
        x0, y0, x1, y1 = layout.rooms[layout.start_room]
        canvas.polygon(np.array([[x0, y0], [x1, y0], [x1, y1], [x0, y1]]), _START_ROOM)
        n_walls = layout.n_walls
        n_shelf_rows = 4 * layout.n_shelves
    thickness = sim.scenarios.get(sim.scenario_names[i]).warehouse.wall_thickness
    _boxes(canvas, segs[:n_walls], WALL, thickness)
    _boxes(canvas, segs[n_walls : n_walls + n_shelf_rows], _SHELF)
    _boxes(canvas, segs[n_walls + n_shelf_rows :], OBSTACLE)

    n_wp = int(world.ped_n_waypoints[i, 0]) if world.n_peds[i] else 0
    route = world.ped_waypoints[i, 0, :n_wp]
    if sim.ints[i, I_PAUSED] and n_wp:  # show the route as walked, not the pause spot
        route = route.copy()
        route[sim.ints[i, I_SAVED_K]] = sim.fs[i, F_SAVED_X : F_SAVED_Y + 1]
    for k in range(n_wp):
        a, b = route[k], route[(k + 1) % n_wp]
        canvas.line(a[0], a[1], b[0], b[1], _ROUTE, 1.5, alpha=0.8)

    px, py, heading = world.pose[i]
    c = sim.consts[i]
    visible = bool(sim.ints[i, I_VISIBLE])
    _cone(canvas, sim, i, float(c[C_HALF_FOV]), float(c[C_RANGE]), 0.45 if visible else 0.25)

    if beams:
        spec = sim.lidar_spec
        angles = spec.angles + heading
        ranges = sim.scan[i].astype(np.float64)
        hx = px + ranges * np.cos(angles)
        hy = py + ranges * np.sin(angles)
        for k in range(0, spec.n_beams, 8):
            canvas.line(px, py, hx[k], hy[k], BEAM, 1.0, alpha=0.6)
        hit = ranges < spec.max_range
        for x, y in zip(hx[hit], hy[hit], strict=True):
            canvas.disc(x, y, 0.02, HIT)

    if sim.ints[i, I_STAGE] != STAGES.index("follow"):
        canvas.disc(sim.fs[i, F_EXIT_X], sim.fs[i, F_EXIT_Y], 0.25, GOAL, ring=2.0)
    gx, gy = sim.fs[i, F_GOAL_X], sim.fs[i, F_GOAL_Y]
    canvas.disc(gx, gy, 0.12, GOAL)

    for k in range(world.n_peds[i]):
        x, y = world.ped_pos[i, k]
        r = world.ped_radius[i, k]
        if k == 0:
            canvas.disc(x, y, r, _PAUSED if sim.ints[i, I_PAUSED] else _PERSON)
            if visible:
                canvas.disc(x, y, r + 0.08, _CONE, ring=3.0)
        else:
            canvas.disc(x, y, r, WALKER)
        canvas.velocity_arrow(x, y, r, *world.ped_vel[i, k])

    canvas.robot(px, py, heading, sim.robot.radius)
    return canvas.img
