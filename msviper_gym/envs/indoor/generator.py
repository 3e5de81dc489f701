"""Sample a random world (:class:`~.world.WorldLayout`) from a :class:`~.scenarios.Scenario`.

All randomness comes from the ``numpy.random.Generator`` handed in (the env's ``np_random``),
so a seed fixes the world. The order of construction:

1. the room walls, and the dividing wall of a ``doorway`` scenario (two boxes leaving an
   opening; start and goal are then drawn on opposite sides, in either direction);
2. start and goal, ``goal_distance`` apart, ``radius + clearance`` clear of every wall;
3. the ``blockade`` row across the midpoint of the start-goal line, with at least ``gap`` free
   space between each end and the walls (start and goal are redrawn until that holds);
4. boxes and pillars, a fraction ``on_path`` of them near the start-goal line, never within
   ``clearance`` of start or goal;
5. standing pedestrians (a fraction ``standing_on_path`` near the start-goal line) and walkers
   with looping routes of 2+ waypoints, which cross the start-goal line with probability
   ``crossing``; routes whose legs miss every obstacle are preferred; nobody starts within 1 m
   of the robot;
6. the robot heading: the bearing to the goal plus ``U(-heading_noise, heading_noise)``.

Placement is rejection sampling with bounded tries; an obstacle or pedestrian that finds no
free spot is left out (rare, and deterministic for a given seed). The placement loop is a numba
kernel that reads a block of uniform numbers drawn from the Generator up front (a scalar
Generator call costs about a microsecond, and a crowd world needs hundreds); when a world needs
more numbers than the block holds, the block is extended from the same Generator and the world
is drawn again, so the result is still a function of the Generator's state alone.
"""

from __future__ import annotations

import math

import numpy as np
from numba import njit
from numpy.typing import NDArray

from msviper_gym.envs.indoor.scenarios import RobotConfig, Scenario, ScenarioError
from msviper_gym.envs.indoor.world import WorldLayout

__all__ = ["PlacementError", "sample_layout"]
# add_box, seg_dist and segs_close are also the find-and-follow generator's geometry.

_TRIES = 60           # placement tries per obstacle or pedestrian
_ROUTE_TRIES = 8      # tries per walker to find a route whose legs miss every obstacle
_KEEPOUT = 1.0        # pedestrians start at least this far (surface to surface) from the robot
_MAX_WAYPOINTS = 8

# Indices into the configuration vector handed to the kernel (see _config).
(W, H, R, CLEAR, GD_LO, GD_HI, GOAL_R, HEAD_NOISE,
 DOOR, DOOR_POS_LO, DOOR_POS_HI, DOOR_DEPTH_LO, DOOR_DEPTH_HI, DOOR_W_LO, DOOR_W_HI, DOOR_MARGIN,
 BLOCK, BL_LEN_LO, BL_LEN_HI, BL_SPACING, BL_OFFSET, BL_GAP, BL_R_LO, BL_R_HI,
 BOX_LO, BOX_HI, BOX_S_LO, BOX_S_HI, BOX_ROT, PIL_LO, PIL_HI, PIL_R_LO, PIL_R_HI, ON_PATH,
 WALK_LO, WALK_HI, STAND_LO, STAND_HI, SPEED_LO, SPEED_HI, PED_R_LO, PED_R_HI, WP_LO, WP_HI,
 CROSSING, STAND_ON_PATH, N_CFG) = range(47)

_BLOCKADE_KINDS = {"people": 1.0, "pillars": 2.0, "wall": 3.0}

# counts[3] after a draw: 0, or why no world could be drawn.
_NO_START, _NO_GOAL = 1, 2
#: Placement tries for the start (the goal then has its own) before a world is given up.
START_TRIES = 100 * 200


class PlacementError(ScenarioError):
    """A scenario whose robot or goal found no free spot in the bounded number of tries."""


def _config(s: Scenario, robot: RobotConfig) -> NDArray[np.float64]:
    cfg = np.zeros(N_CFG)
    cfg[W], cfg[H] = s.room
    cfg[R], cfg[CLEAR] = robot.radius, s.clearance
    cfg[GD_LO], cfg[GD_HI] = s.goal_distance
    cfg[GOAL_R], cfg[HEAD_NOISE] = s.goal_radius, s.heading_noise
    if s.doorway is not None:
        d = s.doorway
        cfg[DOOR] = 1.0
        cfg[DOOR_POS_LO], cfg[DOOR_POS_HI] = d.position
        cfg[DOOR_DEPTH_LO], cfg[DOOR_DEPTH_HI] = d.depth
        cfg[DOOR_W_LO], cfg[DOOR_W_HI] = d.width
        cfg[DOOR_MARGIN] = d.margin
    if s.blockade is not None:
        b = s.blockade
        cfg[BLOCK] = _BLOCKADE_KINDS[b.kind]
        cfg[BL_LEN_LO], cfg[BL_LEN_HI] = b.length
        cfg[BL_SPACING], cfg[BL_OFFSET], cfg[BL_GAP] = b.spacing, b.offset, b.gap
        cfg[BL_R_LO], cfg[BL_R_HI] = b.radius
    o = s.obstacles
    cfg[BOX_LO], cfg[BOX_HI] = o.boxes
    cfg[BOX_S_LO], cfg[BOX_S_HI] = o.box_size
    cfg[BOX_ROT] = 1.0 if o.box_rotation else 0.0
    cfg[PIL_LO], cfg[PIL_HI] = o.pillars
    cfg[PIL_R_LO], cfg[PIL_R_HI] = o.pillar_radius
    cfg[ON_PATH] = o.on_path
    p = s.pedestrians
    cfg[WALK_LO], cfg[WALK_HI] = p.walking
    cfg[STAND_LO], cfg[STAND_HI] = p.standing
    cfg[SPEED_LO], cfg[SPEED_HI] = p.speed
    cfg[PED_R_LO], cfg[PED_R_HI] = p.radius
    cfg[WP_LO], cfg[WP_HI] = max(2, p.waypoints[0]), max(2, min(_MAX_WAYPOINTS, p.waypoints[1]))
    cfg[CROSSING], cfg[STAND_ON_PATH] = p.crossing, p.standing_on_path
    return cfg


# ---------------------------------------------------------------------------------------------
# Kernel helpers. ``st`` is the stream state: st[0] next index into ``u``, st[1] = 1 once ``u``
# ran out (the draw is then redone with a longer block).


@njit(cache=True)
def _rand(u: NDArray[np.float64], st: NDArray[np.int64]) -> float:
    i = st[0]
    if i >= u.shape[0]:
        st[1] = 1
        return 0.5
    st[0] = i + 1
    return u[i]


@njit(cache=True)
def _unif(u: NDArray[np.float64], st: NDArray[np.int64], lo: float, hi: float) -> float:
    if lo == hi:
        return lo
    return lo + (hi - lo) * _rand(u, st)


@njit(cache=True)
def _int(u: NDArray[np.float64], st: NDArray[np.int64], lo: float, hi: float) -> int:
    a = int(lo)
    b = int(hi)
    if a == b:
        return a
    return a + min(int(_rand(u, st) * (b - a + 1)), b - a)


@njit(cache=True)
def _normal(u: NDArray[np.float64], st: NDArray[np.int64], std: float) -> float:
    if std == 0.0:
        return 0.0
    u1 = _rand(u, st)
    u2 = _rand(u, st)
    return std * math.sqrt(-2.0 * math.log(1.0 - u1)) * math.cos(2.0 * math.pi * u2)


@njit(cache=True)
def seg_dist(px: float, py: float, ax: float, ay: float, bx: float, by: float) -> float:
    sx = bx - ax
    sy = by - ay
    len2 = sx * sx + sy * sy
    f = 0.0
    if len2 > 0.0:
        f = min(1.0, max(0.0, ((px - ax) * sx + (py - ay) * sy) / len2))
    return math.hypot(px - ax - f * sx, py - ay - f * sy)


@njit(cache=True)
def segs_close(ax: float, ay: float, bx: float, by: float, cx: float, cy: float,
               dx: float, dy: float, tol: float) -> bool:
    o1 = (bx - ax) * (cy - ay) - (by - ay) * (cx - ax)
    o2 = (bx - ax) * (dy - ay) - (by - ay) * (dx - ax)
    o3 = (dx - cx) * (ay - cy) - (dy - cy) * (ax - cx)
    o4 = (dx - cx) * (by - cy) - (dy - cy) * (bx - cx)
    if o1 * o2 < 0.0 and o3 * o4 < 0.0:
        return True
    d = min(seg_dist(ax, ay, cx, cy, dx, dy), seg_dist(bx, by, cx, cy, dx, dy))
    d = min(d, min(seg_dist(cx, cy, ax, ay, bx, by), seg_dist(dx, dy, ax, ay, bx, by)))
    return d < tol


@njit(cache=True)
def _inside(cfg: NDArray[np.float64], x: float, y: float, margin: float) -> bool:
    return margin <= x <= cfg[W] - margin and margin <= y <= cfg[H] - margin


@njit(cache=True)
def _clear(cfg: NDArray[np.float64], x: float, y: float, rad: float, margin: float,
           discs: NDArray[np.float64], nd: int, walls: NDArray[np.float64], nw: int) -> bool:
    """A disc of ``rad`` at (x, y) keeps ``margin`` from the room, the discs and the walls."""
    if not _inside(cfg, x, y, rad + margin):
        return False
    for k in range(nd):
        if math.hypot(x - discs[k, 0], y - discs[k, 1]) < rad + discs[k, 2] + margin:
            return False
    for k in range(nw):
        if seg_dist(x, y, walls[k, 0], walls[k, 1], walls[k, 2], walls[k, 3]) < rad + margin:
            return False
    return True


@njit(cache=True)
def _leg_clear(ax: float, ay: float, bx: float, by: float, rad: float,
               discs: NDArray[np.float64], nd: int, walls: NDArray[np.float64], nw: int) -> bool:
    for k in range(nd):
        if seg_dist(discs[k, 0], discs[k, 1], ax, ay, bx, by) < rad + discs[k, 2]:
            return False
    for k in range(nw):
        if segs_close(ax, ay, bx, by, walls[k, 0], walls[k, 1], walls[k, 2], walls[k, 3], rad):
            return False
    return True


@njit(cache=True)
def _reach(cfg: NDArray[np.float64], x: float, y: float, ux: float, uy: float,
           margin: float) -> float:
    best = math.inf
    if ux > 1e-12:
        best = min(best, (cfg[W] - margin - x) / ux)
    elif ux < -1e-12:
        best = min(best, (margin - x) / ux)
    if uy > 1e-12:
        best = min(best, (cfg[H] - margin - y) / uy)
    elif uy < -1e-12:
        best = min(best, (margin - y) / uy)
    return max(0.0, best)


@njit(cache=True)
def add_box(segs: NDArray[np.float64], ns: int, cx: float, cy: float, w: float, h: float,
            angle: float) -> int:
    """Append the 4 one-sided faces (outward normals) of a box; return the new count."""
    c = math.cos(angle)
    s = math.sin(angle)
    hw = w / 2.0
    hh = h / 2.0
    lx = (-hw, hw, hw, -hw)
    ly = (-hh, -hh, hh, hh)
    for k in range(4):
        j = (k + 1) % 4
        ax = cx + c * lx[k] - s * ly[k]
        ay = cy + s * lx[k] + c * ly[k]
        bx = cx + c * lx[j] - s * ly[j]
        by = cy + s * lx[j] + c * ly[j]
        ex = bx - ax
        ey = by - ay
        length = math.hypot(ex, ey)
        segs[ns, 0] = ax
        segs[ns, 1] = ay
        segs[ns, 2] = bx
        segs[ns, 3] = by
        segs[ns, 4] = ey / length
        segs[ns, 5] = -ex / length
        ns += 1
    return ns


@njit(cache=True)
def _near_path(u: NDArray[np.float64], st: NDArray[np.int64], sx: float, sy: float,
               gx: float, gy: float, spread: float) -> tuple[float, float]:
    f = _unif(u, st, 0.25, 0.75)
    off = _normal(u, st, spread)
    dx = gx - sx
    dy = gy - sy
    length = math.hypot(dx, dy)
    if length == 0.0:
        length = 1.0
    return sx + f * dx - off * dy / length, sy + f * dy + off * dx / length


@njit(cache=True)
def _generate(
    u: NDArray[np.float64], cfg: NDArray[np.float64], segs: NDArray[np.float64],
    circles: NDArray[np.float64], ped_pos: NDArray[np.float64], ped_vel: NDArray[np.float64],
    ped_r: NDArray[np.float64], ped_speed: NDArray[np.float64], ped_wp: NDArray[np.float64],
    ped_nwp: NDArray[np.int64], ped_target: NDArray[np.int64], robot: NDArray[np.float64],
    goal: NDArray[np.float64], counts: NDArray[np.int64],
) -> bool:
    """Fill the output arrays with one world; False when ``u`` ran out of numbers."""
    st = np.zeros(2, dtype=np.int64)
    width = cfg[W]
    height = cfg[H]
    r = cfg[R]
    margin = r + cfg[CLEAR]
    n_disc_max = circles.shape[0] + segs.shape[0] + ped_pos.shape[0] + 4
    discs = np.zeros((n_disc_max, 3))  # occupied discs used for clearance (obstacles, people)
    nd = 0
    walls = np.zeros((16, 4))          # occupied segments used for clearance (doorway, wall)
    nw = 0

    # room walls, inward normals
    ns = 0
    corners_x = (0.0, width, width, 0.0)
    corners_y = (0.0, 0.0, height, height)
    for k in range(4):
        j = (k + 1) % 4
        ex = corners_x[j] - corners_x[k]
        ey = corners_y[j] - corners_y[k]
        length = math.hypot(ex, ey)
        segs[ns, 0] = corners_x[k]
        segs[ns, 1] = corners_y[k]
        segs[ns, 2] = corners_x[j]
        segs[ns, 3] = corners_y[j]
        segs[ns, 4] = -ey / length
        segs[ns, 5] = ex / length
        ns += 1
    nc = 0

    # 1. doorway
    door = cfg[DOOR] > 0.0
    x0 = 0.0
    x1 = 0.0
    if door:
        x_wall = width * _unif(u, st, cfg[DOOR_POS_LO], cfg[DOOR_POS_HI])
        depth = _unif(u, st, cfg[DOOR_DEPTH_LO], cfg[DOOR_DEPTH_HI])
        opening = _unif(u, st, cfg[DOOR_W_LO], cfg[DOOR_W_HI])
        lo = cfg[DOOR_MARGIN] + opening / 2.0
        y_door = _unif(u, st, lo, height - lo) if height - lo > lo else height / 2.0
        x0 = x_wall - depth / 2.0
        x1 = x_wall + depth / 2.0
        y_lo = y_door - opening / 2.0
        y_hi = y_door + opening / 2.0
        ns = add_box(segs, ns, x_wall, y_lo / 2.0, depth, y_lo, 0.0)
        ns = add_box(segs, ns, x_wall, (y_hi + height) / 2.0, depth, height - y_hi, 0.0)
        for ya, yb in ((0.0, y_lo), (y_hi, height)):
            walls[nw, 0] = x0
            walls[nw, 1] = ya
            walls[nw, 2] = x0
            walls[nw, 3] = yb
            walls[nw + 1, 0] = x1
            walls[nw + 1, 1] = ya
            walls[nw + 1, 2] = x1
            walls[nw + 1, 3] = yb
            walls[nw + 2, 0] = x0
            walls[nw + 2, 1] = yb
            walls[nw + 2, 2] = x1
            walls[nw + 2, 3] = yb
            walls[nw + 3, 0] = x0
            walls[nw + 3, 1] = ya
            walls[nw + 3, 2] = x1
            walls[nw + 3, 3] = ya
            nw += 4

    # 2. start and goal (3. with the blockade row)
    sx = sy = gx = gy = 0.0
    row_ok = False
    rax = ray = rbx = rby = 0.0
    kind = int(cfg[BLOCK])
    for _ in range(100):
        found = False
        have_start = False
        for _ in range(200):
            cx = _unif(u, st, margin, (x0 if door else width) - margin)
            cy = _unif(u, st, margin, height - margin)
            dist = _unif(u, st, cfg[GD_LO], cfg[GD_HI])
            bearing = _unif(u, st, -math.pi, math.pi)
            tx = cx + dist * math.cos(bearing)
            ty = cy + dist * math.sin(bearing)
            if door and tx < x1 + margin:
                continue
            start_free = _clear(cfg, cx, cy, margin, 0.0, discs, 0, walls, nw)
            if start_free and _clear(cfg, tx, ty, margin, 0.0, discs, 0, walls, nw):
                sx, sy, gx, gy = cx, cy, tx, ty
                found = True
                break
            if start_free and not have_start:
                sx, sy = cx, cy
                have_start = True
        if not found:
            # fallback (a goal range too long for the free space): any free goal beyond
            if not have_start:
                counts[3] = _NO_START  # no free spot for the robot in all the tries
                return st[1] == 0
            gx, gy = width - margin, height - margin
            lo = x1 + margin if door else margin
            goal_free = False
            for _ in range(1000):
                tx = _unif(u, st, lo, width - margin)
                ty = _unif(u, st, margin, height - margin)
                if _clear(cfg, tx, ty, margin, 0.0, discs, 0, walls, nw):
                    gx, gy = tx, ty
                    goal_free = True
                    break
            if not goal_free:
                counts[3] = _NO_GOAL
                return st[1] == 0
        if kind == 0:
            break
        mx = (sx + gx) / 2.0
        my = (sy + gy) / 2.0
        dx = gx - sx
        dy = gy - sy
        length = math.hypot(dx, dy)
        if length == 0.0:
            length = 1.0
        nx = -dy / length
        ny = dx / length
        extent = _unif(u, st, cfg[BL_LEN_LO], cfg[BL_LEN_HI])
        shift = _unif(u, st, -cfg[BL_OFFSET], cfg[BL_OFFSET])
        rax = mx + (shift - extent / 2.0) * nx
        ray = my + (shift - extent / 2.0) * ny
        rbx = mx + (shift + extent / 2.0) * nx
        rby = my + (shift + extent / 2.0) * ny
        edge = cfg[BL_GAP] + cfg[BL_R_HI]
        if _inside(cfg, rax, ray, edge) and _inside(cfg, rbx, rby, edge):
            row_ok = True
            break
    if door and _rand(u, st) < 0.5:  # either direction through the door
        sx, sy, gx, gy = gx, gy, sx, sy

    n_people = 0
    if kind != 0 and row_ok:
        extent = math.hypot(rbx - rax, rby - ray)
        if kind == 3:
            ns = add_box(segs, ns, (rax + rbx) / 2.0, (ray + rby) / 2.0, extent, 0.2,
                         math.atan2(rby - ray, rbx - rax))
            walls[nw, 0] = rax
            walls[nw, 1] = ray
            walls[nw, 2] = rbx
            walls[nw, 3] = rby
            nw += 1
        else:
            count = math.floor(extent / cfg[BL_SPACING]) + 1
            first = (extent - (count - 1) * cfg[BL_SPACING]) / 2.0
            for k in range(count):
                f = (first + k * cfg[BL_SPACING]) / extent
                x = rax + f * (rbx - rax)
                y = ray + f * (rby - ray)
                rad = _unif(u, st, cfg[BL_R_LO], cfg[BL_R_HI])
                if kind == 2:
                    circles[nc, 0] = x
                    circles[nc, 1] = y
                    circles[nc, 2] = rad
                    nc += 1
                    discs[nd, 0] = x
                    discs[nd, 1] = y
                    discs[nd, 2] = rad
                    nd += 1
                else:
                    ped_pos[n_people, 0] = x
                    ped_pos[n_people, 1] = y
                    ped_r[n_people] = rad
                    ped_wp[n_people, 0, 0] = x
                    ped_wp[n_people, 0, 1] = y
                    ped_nwp[n_people] = 1
                    n_people += 1

    # 4. static obstacles
    keep = r + cfg[CLEAR]
    n_boxes = _int(u, st, cfg[BOX_LO], cfg[BOX_HI])
    n_pillars = _int(u, st, cfg[PIL_LO], cfg[PIL_HI])
    for k in range(n_boxes + n_pillars):
        is_box = k < n_boxes
        for _ in range(_TRIES):
            w = h = angle = 0.0
            if is_box:
                w = _unif(u, st, cfg[BOX_S_LO], cfg[BOX_S_HI])
                h = _unif(u, st, cfg[BOX_S_LO], cfg[BOX_S_HI])
                if cfg[BOX_ROT] > 0.0:
                    angle = _unif(u, st, 0.0, math.pi)
                extent = math.hypot(w, h) / 2.0
            else:
                extent = _unif(u, st, cfg[PIL_R_LO], cfg[PIL_R_HI])
            if cfg[ON_PATH] > 0.0 and _rand(u, st) < cfg[ON_PATH]:
                x, y = _near_path(u, st, sx, sy, gx, gy, 0.4)
            else:
                x = _unif(u, st, extent, width - extent)
                y = _unif(u, st, extent, height - extent)
            if not _clear(cfg, x, y, extent, 0.05, discs, nd, walls, nw):
                continue
            if math.hypot(x - sx, y - sy) < extent + keep or math.hypot(x - gx, y - gy) < extent + keep:
                continue
            if is_box:
                ns = add_box(segs, ns, x, y, w, h, angle)
            else:
                circles[nc, 0] = x
                circles[nc, 1] = y
                circles[nc, 2] = extent
                nc += 1
            discs[nd, 0] = x
            discs[nd, 1] = y
            discs[nd, 2] = extent
            nd += 1
            break

    # 5. pedestrians; ``occ`` are placed people (for start positions), ``route_discs`` what
    # walkers' routes avoid (obstacles, standing people)
    n_static_discs = nd
    for k in range(n_people):
        discs[nd, 0] = ped_pos[k, 0]
        discs[nd, 1] = ped_pos[k, 1]
        discs[nd, 2] = ped_r[k]
        nd += 1
    n_ped = n_people
    keep_r = r + _KEEPOUT
    n_stand = _int(u, st, cfg[STAND_LO], cfg[STAND_HI])
    for _ in range(n_stand):
        rad = _unif(u, st, cfg[PED_R_LO], cfg[PED_R_HI])
        for _ in range(_TRIES):
            if cfg[STAND_ON_PATH] > 0.0 and _rand(u, st) < cfg[STAND_ON_PATH]:
                x, y = _near_path(u, st, sx, sy, gx, gy, 0.6)
            else:
                x = _unif(u, st, rad, width - rad)
                y = _unif(u, st, rad, height - rad)
            if not _clear(cfg, x, y, rad, 0.05, discs, nd, walls, nw):
                continue
            if math.hypot(x - sx, y - sy) < rad + keep_r:
                continue
            if math.hypot(x - gx, y - gy) < rad + keep + cfg[GOAL_R]:
                continue
            ped_pos[n_ped, 0] = x
            ped_pos[n_ped, 1] = y
            ped_r[n_ped] = rad
            ped_wp[n_ped, 0, 0] = x
            ped_wp[n_ped, 0, 1] = y
            ped_nwp[n_ped] = 1
            n_ped += 1
            discs[nd, 0] = x
            discs[nd, 1] = y
            discs[nd, 2] = rad
            nd += 1
            break
    n_route_discs = nd
    n_walk = _int(u, st, cfg[WALK_LO], cfg[WALK_HI])
    route = np.zeros((_MAX_WAYPOINTS, 2))
    for _ in range(n_walk):
        rad = _unif(u, st, cfg[PED_R_LO], cfg[PED_R_HI])
        speed = _unif(u, st, cfg[SPEED_LO], cfg[SPEED_HI])
        n_wp = _int(u, st, cfg[WP_LO], cfg[WP_HI])
        crossing = _rand(u, st) < cfg[CROSSING]
        for attempt in range(2 * _TRIES):
            m = 0
            if crossing:
                cx, cy = _near_path(u, st, sx, sy, gx, gy, 0.0)
                across = (math.atan2(gy - sy, gx - sx) + math.pi / 2.0
                          + _unif(u, st, -math.pi / 4.0, math.pi / 4.0))
                ux = math.cos(across)
                uy = math.sin(across)
                edge = rad + 0.11  # a little more than the waypoint margin below
                half = min(_unif(u, st, 1.5, 3.5), _reach(cfg, cx, cy, ux, uy, edge))
                half = min(half, _reach(cfg, cx, cy, -ux, -uy, edge))
                route[0, 0] = cx - half * ux
                route[0, 1] = cy - half * uy
                route[1, 0] = cx + half * ux
                route[1, 1] = cy + half * uy
                m = 2
            while m < n_wp:
                route[m, 0] = _unif(u, st, rad, width - rad)
                route[m, 1] = _unif(u, st, rad, height - rad)
                m += 1
            ok = True
            for j in range(n_wp):
                if not _clear(cfg, route[j, 0], route[j, 1], rad, 0.1, discs, n_route_discs, walls, nw):
                    ok = False
                    break
            if not ok:
                continue
            # legs clear of obstacles if possible; after _ROUTE_TRIES failures accept a route
            # that needs the social force to get round an obstacle
            if attempt < _ROUTE_TRIES:
                legs = n_wp if n_wp > 2 else 1
                for j in range(legs):
                    jn = (j + 1) % n_wp
                    if not _leg_clear(route[j, 0], route[j, 1], route[jn, 0], route[jn, 1], rad,
                                      discs, n_route_discs, walls, nw):
                        ok = False
                        break
                if not ok:
                    continue
            placed = False
            x = y = 0.0
            nxt = 0
            for _ in range(4):  # where along its route the walker starts
                leg = _int(u, st, 0.0, n_wp - 1.0)
                nxt = (leg + 1) % n_wp
                f = _rand(u, st)
                x = route[leg, 0] + f * (route[nxt, 0] - route[leg, 0])
                y = route[leg, 1] + f * (route[nxt, 1] - route[leg, 1])
                if not _clear(cfg, x, y, rad, 0.05, discs, n_static_discs, walls, nw):
                    continue
                if math.hypot(x - sx, y - sy) < rad + keep_r:
                    continue
                free = True
                for q in range(n_ped):
                    if math.hypot(x - ped_pos[q, 0], y - ped_pos[q, 1]) < rad + ped_r[q]:
                        free = False
                        break
                if free:
                    placed = True
                    break
            if not placed:
                continue
            dx = route[nxt, 0] - x
            dy = route[nxt, 1] - y
            dist = math.hypot(dx, dy)
            if dist == 0.0:
                dist = 1.0
            ped_pos[n_ped, 0] = x
            ped_pos[n_ped, 1] = y
            ped_vel[n_ped, 0] = speed * dx / dist
            ped_vel[n_ped, 1] = speed * dy / dist
            ped_r[n_ped] = rad
            ped_speed[n_ped] = speed
            ped_wp[n_ped, :n_wp] = route[:n_wp]
            ped_nwp[n_ped] = n_wp
            ped_target[n_ped] = nxt
            n_ped += 1
            break

    # 6. robot heading
    heading = math.atan2(gy - sy, gx - sx)
    if cfg[HEAD_NOISE] > 0.0:
        heading += _unif(u, st, -cfg[HEAD_NOISE], cfg[HEAD_NOISE])
    heading = (heading + math.pi) % (2.0 * math.pi) - math.pi
    robot[0] = sx
    robot[1] = sy
    robot[2] = heading
    goal[0] = gx
    goal[1] = gy
    counts[0] = ns
    counts[1] = nc
    counts[2] = n_ped
    return st[1] == 0


def sample_layout(
    scenario: Scenario, robot: RobotConfig, generator: np.random.Generator
) -> WorldLayout:
    """Draw one world of ``scenario`` for a robot of ``robot.radius`` using ``generator``."""
    cfg = _config(scenario, robot)
    n_seg, n_circ, n_ped = scenario.capacity()
    k = int(cfg[WP_HI])
    segs = np.zeros((n_seg, 6))
    circles = np.zeros((n_circ, 3))
    ped_pos = np.zeros((n_ped, 2))
    ped_vel = np.zeros((n_ped, 2))
    ped_r = np.zeros(n_ped)
    ped_speed = np.zeros(n_ped)
    ped_wp = np.zeros((n_ped, k, 2))
    ped_nwp = np.ones(n_ped, dtype=np.int64)
    ped_target = np.zeros(n_ped, dtype=np.int64)
    pose = np.zeros(3)
    goal = np.zeros(2)
    counts = np.zeros(4, dtype=np.int64)
    u = generator.random(512 + 96 * (n_circ + n_ped) + 24 * n_seg)
    while not _generate(u, cfg, segs, circles, ped_pos, ped_vel, ped_r, ped_speed, ped_wp,
                        ped_nwp, ped_target, pose, goal, counts):
        u = np.concatenate([u, generator.random(2 * u.shape[0])])
        ped_vel[:] = 0.0
        ped_speed[:] = 0.0
        ped_wp[:] = 0.0
        ped_nwp[:] = 1
        ped_target[:] = 0
        counts[3] = 0
    if counts[3]:
        what = "the robot" if counts[3] == _NO_START else "the goal"
        raise PlacementError(
            f"scenario {scenario.name!r}: found no free spot for {what} in {START_TRIES:,} tries "
            f"({scenario.room[0]:g} x {scenario.room[1]:g} m room, {scenario.clearance:g} m "
            f"clearance, goal {scenario.goal_distance[0]:g}-{scenario.goal_distance[1]:g} m "
            "away); the scenario's obstacles, doorway or clearance leave no room"
        )
    ns, nc, npd = (int(c) for c in counts[:3])
    return WorldLayout(
        room=(float(cfg[W]), float(cfg[H])),
        segments=segs[:ns],
        circles=circles[:nc],
        ped_pos=ped_pos[:npd],
        ped_vel=ped_vel[:npd],
        ped_radius=ped_r[:npd],
        ped_speed=ped_speed[:npd],
        ped_waypoints=ped_wp[:npd],
        ped_n_waypoints=ped_nwp[:npd],
        ped_wp_index=ped_target[:npd],
        robot=pose,
        goal=goal,
        meta={"scenario": scenario.name},
    )
