"""Draw a random warehouse (:class:`WarehouseLayout`) from a find-and-follow :class:`Scenario`.

All randomness comes from the ``numpy.random.Generator`` handed in (the env's ``np_random``),
so a seed fixes the warehouse. One attempt builds, in order:

1. **rooms**: a ``rows × columns`` grid over the warehouse, the inner walls shifted by up to
   ``split_jitter`` of a room side;
2. **doors**: a random spanning tree of the room grid gets one door per tree edge (so every
   room is reachable), every other shared wall a door with probability ``extra_doors``; an inner
   wall is one or two two-sided segments (the indoor env's thin walls, so lidar, detector and
   social force see them from both rooms; drawn ``wall_thickness`` thick), the door the gap
   between them, ``door_margin`` from the room corners;
3. **shelves**: each room but the start room holds, with probability ``shelf_rooms``, parallel
   shelves along its longer side with ``aisle_width`` between them and ``shelf_margin`` free
   around them;
4. **the robot**: in the start room, ``radius + clearance`` clear of the walls, any heading
   (the ``follow`` stage instead puts it ``start_gap`` behind the person along their route,
   within 60° of straight behind them, inside the following band, facing them, in view);
5. **the person's route**: a walk through ``target.rooms`` rooms from a room other than the
   start room, door to door, and back the same way (a loop the social-force walker repeats):
   per room one waypoint whose legs to its doors miss every wall and shelf, per door one
   waypoint on each side; **workers** (``workers``) get routes the same way;
6. **boxes**: ``boxes`` per room, randomly rotated, never within ``door_keepout`` of a door,
   on a route or near the robot's start;
7. **the connectivity check**: a grid flood fill (0.1 m cells whose centres keep the robot's
   radius from every segment, 4-connected; computed as connected runs of free cells) from the
   robot's start must reach every door and every waypoint of the person's route.

An attempt that fails (a route with no clear legs, a disconnected grid) is redrawn from the
same generator; after ``warehouse.tries`` attempts :class:`GenerationError` is raised, never a
hang.

Steps 1-6 run as one numba kernel (:func:`_attempt`) that draws from the generator itself
(numba's ``Generator`` methods reproduce NumPy's draws bit for bit, and :func:`py_hypot` is
CPython's ``math.hypot``), so a seed gives the same warehouse as the pure-Python generator
this replaced; the flood fill (:func:`reachable_cells`) and the :class:`WarehouseLayout` are
done by the caller.
"""

from __future__ import annotations

import math
from dataclasses import dataclass, field
from functools import lru_cache

import numpy as np
from numba import njit
from numpy.typing import NDArray

from msviper_gym.envs.findfollow.scenarios import RobotConfig, Scenario, ScenarioError
from msviper_gym.envs.indoor.generator import add_box, seg_dist, segs_close
from msviper_gym.envs.indoor.world import WorldLayout, room_segments

__all__ = ["GenerationError", "WarehouseLayout", "reachable_cells", "sample_layout"]

#: Side (m) of a flood-fill cell of the connectivity check.
GRID_CELL = 0.1
_POINT_TRIES = 30     # tries for one room waypoint with clear legs
_ROUTE_TRIES = 6      # tries for one route
_BOX_TRIES = 30       # tries per box


class GenerationError(ScenarioError):
    """No valid warehouse was found within the scenario's ``warehouse.tries`` attempts."""


@dataclass
class WarehouseLayout:
    """One warehouse world: the simulated :class:`WorldLayout` plus the rooms and doors.

    Attributes
    ----------
    world:
        The world the shared kernels run: segments (outer walls, inner wall boxes, shelves,
        boxes, in that order), the pedestrians (row 0 is the person to find and follow, the
        others are workers), the robot's pose and the goal (the exit point).
    rooms:
        ``(R, 4)`` room rectangles ``(x0, y0, x1, y1)`` between wall centre lines; room
        ``i * columns + j`` is row ``i``, column ``j``.
    doors:
        ``(D, 5)`` doors ``(cx, cy, width, nx, ny)``; ``(nx, ny)`` is the unit normal from
        ``door_rooms[k, 0]`` into ``door_rooms[k, 1]``.
    door_rooms:
        ``(D, 2)`` the two rooms each door joins.
    start_room:
        The room the robot starts in.
    exit_goal:
        ``(2,)`` the exit stage's goal: ``exit_depth + 0.1`` m beyond the start room's door
        nearest to the robot's start.
    n_walls, n_shelves:
        The first ``n_walls`` segment rows are walls, the next ``4 * n_shelves`` are shelves.
    """

    world: WorldLayout
    rooms: NDArray[np.float64]
    doors: NDArray[np.float64]
    door_rooms: NDArray[np.int64]
    start_room: int
    exit_goal: NDArray[np.float64]
    n_walls: int
    n_shelves: int
    meta: dict = field(default_factory=dict)

    @classmethod
    def build(
        cls,
        world: WorldLayout,
        *,
        rooms: NDArray[np.float64] | None = None,
        start_room: int = 0,
        exit_goal: tuple[float, float] | None = None,
    ) -> WarehouseLayout:
        """Wrap a hand-built :class:`WorldLayout` (``WorldLayout.build``; pedestrian 0 is the
        person) as a warehouse: ``rooms`` default to the one walled room, ``exit_goal`` to the
        world's goal; the world's segments count as walls (drawn dark)."""
        width, height = world.room
        room_rects = np.array([[0.0, 0.0, width, height]]) if rooms is None else np.asarray(rooms, float)
        goal = world.goal if exit_goal is None else np.asarray(exit_goal, dtype=np.float64)
        if world.n_pedestrians < 1:
            raise ValueError("a warehouse world needs pedestrian 0, the person to find and follow")
        return cls(
            world=world,
            rooms=room_rects.reshape(-1, 4),
            doors=np.zeros((0, 5)),
            door_rooms=np.zeros((0, 2), dtype=np.int64),
            start_room=int(start_room),
            exit_goal=np.array(goal, dtype=np.float64),
            n_walls=int(world.segments.shape[0]),
            n_shelves=0,
        )

    @property
    def route(self) -> NDArray[np.float64]:
        """The person's waypoints ``(K, 2)`` (a loop)."""
        return self.world.ped_waypoints[0, : self.world.ped_n_waypoints[0]]


# ---------------------------------------------------------------------------------------------
# Geometry kernels (numba; each loops over the segment table in compiled code).


@njit(cache=True)
def _near(x: float, y: float, tol: float, rows: NDArray[np.float64], n: int) -> bool:
    """(x, y) lies closer than ``tol`` to one of the first ``n`` rows ``(ax, ay, bx, by, ...)``
    (segments or route legs); rows whose bounding box is farther are skipped unmeasured."""
    for k in range(n):
        ax, ay, bx, by = rows[k, 0], rows[k, 1], rows[k, 2], rows[k, 3]
        if (x < min(ax, bx) - tol or x > max(ax, bx) + tol
                or y < min(ay, by) - tol or y > max(ay, by) + tol):
            continue
        if seg_dist(x, y, ax, ay, bx, by) < tol:
            return True
    return False


@njit(cache=True)
def _leg_clear(ax: float, ay: float, bx: float, by: float, tol: float,
               segs: NDArray[np.float64], n: int) -> bool:
    """The segment a-b keeps ``tol`` from (and never crosses) the first ``n`` segments."""
    lo_x = min(ax, bx) - tol
    hi_x = max(ax, bx) + tol
    lo_y = min(ay, by) - tol
    hi_y = max(ay, by) + tol
    for k in range(n):
        cx, cy, dx, dy = segs[k, 0], segs[k, 1], segs[k, 2], segs[k, 3]
        if max(cx, dx) < lo_x or min(cx, dx) > hi_x or max(cy, dy) < lo_y or min(cy, dy) > hi_y:
            continue  # bounding boxes farther apart than tol: neither crossing nor close
        if segs_close(ax, ay, bx, by, cx, cy, dx, dy, tol):
            return False
    return True


@njit(cache=True)
def _route_clear(route: NDArray[np.float64], tol: float, segs: NDArray[np.float64], n: int) -> bool:
    """Every leg of the looping ``route`` keeps ``tol`` from the first ``n`` segments."""
    m = route.shape[0]
    for j in range(m):
        k = (j + 1) % m
        if not _leg_clear(route[j, 0], route[j, 1], route[k, 0], route[k, 1], tol, segs, n):
            return False
    return True


@njit(cache=True)
def _free_point(u: NDArray[np.float64], x0: float, y0: float, x1: float, y1: float,
                rad: float, ends: NDArray[np.float64], segs: NDArray[np.float64],
                n: int) -> int:
    """The first try ``u[k]`` (a point of the rectangle) that keeps ``rad + 0.2`` from every
    segment and whose legs to ``ends`` keep ``rad + 0.1``; -1 when none does."""
    for k in range(u.shape[0]):
        x = x0 + u[k, 0] * (x1 - x0)
        y = y0 + u[k, 1] * (y1 - y0)
        if _near(x, y, rad + 0.2, segs, n):
            continue
        ok = True
        for e in range(ends.shape[0]):
            if not _leg_clear(x, y, ends[e, 0], ends[e, 1], rad + 0.1, segs, n):
                ok = False
                break
        if ok:
            return k
    return -1


@njit(cache=True)
def _place_boxes(u: NDArray[np.float64], counts: NDArray[np.int64], rooms: NDArray[np.float64],
                 cfg: NDArray[np.float64], doors: NDArray[np.float64],
                 legs: NDArray[np.float64], segs: NDArray[np.float64], ns: int,
                 n_fixed: int) -> int:
    """Place ``counts[r]`` rotated boxes in each room from the uniforms ``u[r, box, try]``.

    ``cfg`` = (half wall thickness, box side low, high, door keepout, route clearance,
    start x, start y, start clearance). A try is refused within ``door_keepout`` of a door,
    near a route leg, near the start, overlapping a shelf or another box (rows from
    ``n_fixed`` on); returns the new segment count.
    """
    half_t = cfg[0]
    disc = np.zeros((counts.sum() + 1, 3))
    nd = 0
    for r in range(rooms.shape[0]):
        x0 = rooms[r, 0]
        y0 = rooms[r, 1]
        x1 = rooms[r, 2]
        y1 = rooms[r, 3]
        for b in range(counts[r]):
            for t in range(u.shape[2]):
                bw = cfg[1] + (cfg[2] - cfg[1]) * u[r, b, t, 0]
                bh = cfg[1] + (cfg[2] - cfg[1]) * u[r, b, t, 1]
                angle = math.pi * u[r, b, t, 2]
                ext = 0.5 * math.sqrt(bw * bw + bh * bh)
                m = half_t + ext
                if x1 - x0 <= 2.0 * m or y1 - y0 <= 2.0 * m:
                    break
                x = x0 + m + (x1 - x0 - 2.0 * m) * u[r, b, t, 3]
                y = y0 + m + (y1 - y0 - 2.0 * m) * u[r, b, t, 4]
                ok = True
                for d in range(doors.shape[0]):
                    if math.hypot(doors[d, 0] - x, doors[d, 1] - y) < cfg[3] + ext:
                        ok = False
                        break
                if not ok:
                    continue
                if _near(x, y, ext + cfg[4], legs, legs.shape[0]):
                    continue
                if math.hypot(x - cfg[5], y - cfg[6]) < ext + cfg[7]:
                    continue
                if _near(x, y, ext + 0.05, segs[n_fixed:], ns - n_fixed):
                    continue
                for d in range(nd):
                    if math.hypot(x - disc[d, 0], y - disc[d, 1]) < ext + disc[d, 2] + 0.05:
                        ok = False
                        break
                if not ok:
                    continue
                ns = add_box(segs, ns, x, y, bw, bh, angle)
                disc[nd, 0] = x
                disc[nd, 1] = y
                disc[nd, 2] = ext
                nd += 1
                break
    return ns


@njit(cache=True, error_model="numpy", inline="always")
def _raster_row(dst: NDArray[np.uint8], i0: int, cell: float, ax: float, cy: float, ex: float,
                ey: float, len2: float, r2: float) -> None:
    """Mark the cells ``i0, i0 + 1, …`` of one row (``dst``, a view from ``i0``) whose centres
    lie within ``sqrt(r2)`` of the segment from ``(ax, ·)`` along ``(ex, ey)``; ``cy`` is the
    row centre's offset from the segment's start. Branch-free, so that it vectorises."""
    if len2 > 0.0:
        for m in range(dst.shape[0]):
            cx = (i0 + m + 0.5) * cell - ax
            f = min(1.0, max(0.0, (cx * ex + cy * ey) / len2))
            dx = cx - f * ex
            dy = cy - f * ey
            dst[m] |= dx * dx + dy * dy < r2
    else:  # a zero-length segment: the distance to its point
        for m in range(dst.shape[0]):
            cx = (i0 + m + 0.5) * cell - ax
            dx = cx - 0.0 * ex
            dy = cy - 0.0 * ey
            dst[m] |= dx * dx + dy * dy < r2


@njit(cache=True, inline="always")
def _find_root(parent: NDArray[np.integer], x: int) -> int:
    """The root of ``x`` in the union-find forest ``parent``, halving the path on the way."""
    while parent[x] != x:
        parent[x] = parent[parent[x]]
        x = parent[x]
    return x


@njit(cache=True, inline="always")
def _run_root(i: int, j: int, first: NDArray[np.int32], run_lo: NDArray[np.int32],
              run_hi: NDArray[np.int32], parent: NDArray[np.int32]) -> int:
    """The component of the run holding cell ``(i, j)``, or -1 for a blocked cell."""
    for r in range(first[j], first[j + 1]):
        if run_lo[r] <= i <= run_hi[r]:
            return _find_root(parent, r)
    return -1


@njit(cache=True)
def reachable_cells(segs: NDArray[np.float64], n: int, width: float, height: float,
                    radius: float, cell: float, start: NDArray[np.float64],
                    targets: NDArray[np.float64]) -> NDArray[np.bool_]:
    """Which ``targets`` a disc of ``radius`` can reach from ``start`` (a grid flood fill).

    Cells are ``cell`` wide; a cell is free when its centre keeps ``radius`` from every
    segment, and the disc moves between 4-connected free cells. The fill is computed as
    connected runs: each maximal run of free cells in a row is joined (union-find) to the runs
    of the row below that share a column with it, and a target is reached when its run is in
    the start's component - the same cells a breadth-first fill reaches, at a cost that grows
    with the rows' runs rather than the cells.
    """
    nx = int(np.ceil(width / cell))
    ny = int(np.ceil(height / cell))
    state = np.zeros(ny * nx, dtype=np.uint8)  # 0 free, 1 blocked
    r2 = radius * radius
    for k in range(n):
        ax, ay, bx, by = segs[k, 0], segs[k, 1], segs[k, 2], segs[k, 3]
        ex = bx - ax
        ey = by - ay
        len2 = ex * ex + ey * ey
        i0 = max(0, int((min(ax, bx) - radius) / cell))
        i1 = min(nx - 1, int((max(ax, bx) + radius) / cell) + 1)
        j0 = max(0, int((min(ay, by) - radius) / cell))
        j1 = min(ny - 1, int((max(ay, by) + radius) / cell) + 1)
        for j in range(j0, j1 + 1):
            _raster_row(state[j * nx + i0 : j * nx + i1 + 1], i0, cell, ax, (j + 0.5) * cell - ay,
                        ex, ey, len2, r2)
    max_runs = ny * ((nx + 1) // 2)
    run_lo = np.empty(max_runs, dtype=np.int32)
    run_hi = np.empty(max_runs, dtype=np.int32)
    parent = np.empty(max_runs, dtype=np.int32)
    first = np.empty(ny + 1, dtype=np.int32)  # the runs of row j are first[j] .. first[j + 1] - 1
    edges = np.empty(nx + 2, dtype=np.int32)
    nr = 0
    for j in range(ny):
        first[j] = nr
        row = j * nx
        # the run edges, branch-free: a run starts where a free cell follows a blocked one (or
        # the row's start) and ends before the next blocked cell (or the row's end)
        m = 0
        prev = 1
        for i in range(nx):
            cur = state[row + i]
            edges[m] = i
            m += cur != prev
            prev = cur
        edges[m] = nx
        for e in range(0, m, 2):
            run_lo[nr] = edges[e]
            run_hi[nr] = edges[e + 1] - 1
            parent[nr] = nr
            nr += 1
        if j > 0:  # join the runs of row j - 1 that share a column (two pointers)
            a = first[j - 1]
            a_end = first[j]
            b = first[j]
            while a < a_end and b < nr:
                if run_hi[a] < run_lo[b]:
                    a += 1
                elif run_hi[b] < run_lo[a]:
                    b += 1
                else:
                    ra = _find_root(parent, a)
                    rb = _find_root(parent, b)
                    if ra != rb:
                        parent[max(ra, rb)] = min(ra, rb)
                    if run_hi[a] < run_hi[b]:
                        a += 1
                    else:
                        b += 1
    first[ny] = nr
    out = np.zeros(targets.shape[0], dtype=np.bool_)
    si = min(nx - 1, max(0, int(start[0] / cell)))
    sj = min(ny - 1, max(0, int(start[1] / cell)))
    root = _run_root(si, sj, first, run_lo, run_hi, parent)
    if root < 0:
        return out
    for t in range(targets.shape[0]):
        ti = min(nx - 1, max(0, int(targets[t, 0] / cell)))
        tj = min(ny - 1, max(0, int(targets[t, 1] / cell)))
        out[t] = _run_root(ti, tj, first, run_lo, run_hi, parent) == root
    return out


# ---------------------------------------------------------------------------------------------
# The attempt: one numba kernel that draws from the env's generator (numba's Generator support
# reproduces NumPy's draws bit for bit), then the connectivity check and the layout in Python.

# float parameters of an attempt
(P_W, P_H, P_JITTER, P_T, P_DW_LO, P_DW_HI, P_DOOR_MARGIN, P_EXTRA, P_SHELF_ROOMS, P_SD_LO,
 P_SD_HI, P_AW_LO, P_AW_HI, P_SHELF_MARGIN, P_BS_LO, P_BS_HI, P_KEEPOUT, P_CLEARANCE, P_TR_LO,
 P_TR_HI, P_TS_LO, P_TS_HI, P_DOOR_OFFSET, P_START_KEEPOUT, P_GAP_LO, P_GAP_HI, P_BAND_LO,
 P_BAND_HI, P_EXIT_DEPTH, P_ROBOT_R, N_P) = range(31)
# integer parameters
(Q_ROWS, Q_COLS, Q_BOX_LO, Q_BOX_HI, Q_ROOMS_LO, Q_ROOMS_HI, Q_WORK_LO, Q_WORK_HI, Q_FOLLOW,
 N_Q) = range(10)
_DBL_MIN = 2.2250738585072014e-308


@njit(cache=True, inline="always")
def _split(x: float) -> tuple[float, float]:
    t = x * 134217729.0  # Veltkamp's constant, 2**27 + 1
    hi = t - (t - x)
    return hi, x - hi


@njit(cache=True, inline="always")
def _mul(x: float, y: float) -> tuple[float, float]:
    xh, xl = _split(x)
    yh, yl = _split(y)
    p = xh * yh
    q = xh * yl + xl * yh
    z = p + q
    return z, p - z + q + xl * yl


@njit(cache=True)
def py_hypot(a: float, b: float) -> float:
    """``math.hypot(a, b)`` exactly as CPython computes it (its ``vector_norm``: lossless
    scaling, squaring and summing, then one correction step), which differs from the C
    library's ``hypot`` in the last bit for about 0.6% of inputs; the warehouse generator
    ran in Python, so its compiled form uses this to draw the same warehouses."""
    a = abs(a)
    b = abs(b)
    if math.isinf(a) or math.isinf(b):
        return math.inf
    if math.isnan(a) or math.isnan(b):
        return math.nan
    mx = a if a > b else b
    if mx == 0.0:
        return mx
    post = 1.0
    e = math.frexp(mx)[1]
    if e < -1023:  # subnormal: make it normal first
        a /= _DBL_MIN
        b /= _DBL_MIN
        post = _DBL_MIN
        e = math.frexp(mx / _DBL_MIN)[1]
    scale = math.ldexp(1.0, -e)
    csum = 1.0
    frac1 = 0.0
    frac2 = 0.0
    for x in (a, b):
        x *= scale
        hi, lo = _mul(x, x)
        s = csum + hi
        frac2 += hi - (s - csum)
        csum = s
        frac1 += lo
    h = math.sqrt(csum - 1.0 + (frac1 + frac2))
    hi, lo = _mul(-h, h)
    s = csum + hi
    frac2 += hi - (s - csum)
    csum = s
    frac1 += lo
    x = csum - 1.0 + (frac1 + frac2)
    h += x / (2.0 * h)
    return post * (h / scale)


@njit(cache=True)
def _reserve(segs: NDArray[np.float64], n: int, m: int) -> NDArray[np.float64]:
    """``segs`` with room for ``m`` more rows after the first ``n`` (grown by a copy)."""
    if n + m <= segs.shape[0]:
        return segs
    grown = np.zeros((segs.shape[0] + n + m, 6))
    grown[: segs.shape[0]] = segs
    return grown


@njit(cache=True)
def _door_point(doors: NDArray[np.float64], door_rooms: NDArray[np.int64], door: int, room: int,
                off: float) -> tuple[float, float]:
    """The route point ``off`` from ``door`` on the side of ``room``."""
    sign = -1.0 if door_rooms[door, 0] == room else 1.0
    return doors[door, 0] + sign * off * doors[door, 3], doors[door, 1] + sign * off * doors[door, 4]


@njit(cache=True)
def _room_point(rng: np.random.Generator, rooms: NDArray[np.float64], room: int, rad: float,
                half_t: float, ends: NDArray[np.float64], segs: NDArray[np.float64],
                n: int) -> tuple[bool, float, float]:
    """A waypoint of ``room`` clear of the segments whose legs to ``ends`` are clear."""
    x0, y0, x1, y1 = rooms[room, 0], rooms[room, 1], rooms[room, 2], rooms[room, 3]
    m = half_t + rad + 0.3
    u = rng.random((_POINT_TRIES, 2))
    xa, ya, xb, yb = x0 + m, y0 + m, x1 - m, y1 - m
    k = _free_point(u, xa, ya, xb, yb, rad, ends, segs, n)
    if k < 0:
        return False, 0.0, 0.0
    return True, xa + u[k, 0] * (xb - xa), ya + u[k, 1] * (yb - ya)


@njit(cache=True)
def _route(rng: np.random.Generator, avoid: int, rad: float, rooms: NDArray[np.float64],
           doors: NDArray[np.float64], door_rooms: NDArray[np.int64], adj: NDArray[np.int64],
           n_adj: NDArray[np.int64], p: NDArray[np.float64], q: NDArray[np.int64],
           segs: NDArray[np.float64], n: int) -> NDArray[np.float64]:
    """A looping route through ``target.rooms`` rooms (not starting in ``avoid``), door to
    door and back; ``(0, 2)`` when none of ``_ROUTE_TRIES`` tries has clear legs."""
    n_rooms = rooms.shape[0]
    half_t = p[P_T] / 2.0
    off = p[P_DOOR_OFFSET]
    kmax = q[Q_ROOMS_HI]
    seq = np.zeros(max(kmax, 1), dtype=np.int64)
    via = np.zeros(max(kmax, 1), dtype=np.int64)
    choices = np.zeros(n_rooms, dtype=np.int64)
    options = np.zeros((adj.shape[1], 2), dtype=np.int64)
    points = np.zeros((3 * max(kmax, 1) + 1, 2))
    ends = np.zeros((2, 2))
    for _ in range(_ROUTE_TRIES):
        k = rng.integers(q[Q_ROOMS_LO], q[Q_ROOMS_HI] + 1)
        nc = 0
        for r in range(n_rooms):
            if r != avoid:
                choices[nc] = r
                nc += 1
        if nc == 0:
            for r in range(n_rooms):
                choices[r] = r
            nc = n_rooms
        seq[0] = choices[rng.integers(0, nc)]
        ns = 1
        for _j in range(k - 1):
            room = seq[ns - 1]
            no = 0
            for o in range(n_adj[room]):
                options[no, 0] = adj[room, o, 0]
                options[no, 1] = adj[room, o, 1]
                no += 1
            if ns > 1 and no > 1:
                kept = 0
                for o in range(no):
                    if options[o, 1] != seq[ns - 2]:
                        options[kept, 0] = options[o, 0]
                        options[kept, 1] = options[o, 1]
                        kept += 1
                no = kept
            if no <= 0:
                raise ValueError("high <= 0")  # what the Python generator's draw raised
            pick = rng.integers(0, no)
            via[ns - 1] = options[pick, 0]
            seq[ns] = options[pick, 1]
            ns += 1
        npts = 0
        ok = True
        for i in range(ns):
            room = seq[i]
            ne = 0
            if i > 0:
                ends[ne, 0], ends[ne, 1] = _door_point(doors, door_rooms, via[i - 1], room, off)
                ne += 1
            if i + 1 < ns:
                ends[ne, 0], ends[ne, 1] = _door_point(doors, door_rooms, via[i], room, off)
                ne += 1
            if ns == 1:
                found, fx, fy = _room_point(rng, rooms, room, rad, half_t, ends[:0], segs, n)
                if not found:
                    ok = False
                    break
                ends[0, 0] = fx
                ends[0, 1] = fy
                ne = 1
                points[npts, 0] = fx
                points[npts, 1] = fy
                npts += 1
            found, x, y = _room_point(rng, rooms, room, rad, half_t, ends[:ne], segs, n)
            if not found:
                ok = False
                break
            if i > 0:
                points[npts, 0] = ends[0, 0]
                points[npts, 1] = ends[0, 1]
                npts += 1
            points[npts, 0] = x
            points[npts, 1] = y
            npts += 1
            if i + 1 < ns:
                points[npts, 0] = ends[ne - 1, 0]
                points[npts, 1] = ends[ne - 1, 1]
                npts += 1
        if not ok:
            continue
        # the loop: forward, then back the same way (without repeating the two ends)
        m = npts + max(0, npts - 2) if ns > 1 else npts
        route = np.zeros((m, 2))
        route[:npts] = points[:npts]
        if ns > 1:
            for j in range(npts - 2):
                route[npts + j] = points[npts - 2 - j]
        if _route_clear(route, rad, segs, n):
            return route
    return np.zeros((0, 2))


@njit(cache=True)
def _behind(rng: np.random.Generator, route: NDArray[np.float64], p: NDArray[np.float64],
            segs: NDArray[np.float64], n: int) -> tuple[bool, float, float, int, float, float, float]:
    """The follow stage's start: the person on a leg, the robot ``start_gap`` behind."""
    r = p[P_ROBOT_R]
    m = route.shape[0]
    for _ in range(20):
        leg = rng.integers(0, m)
        nxt = (leg + 1) % m
        f = rng.random()
        px = route[leg, 0] + f * (route[nxt, 0] - route[leg, 0])
        py = route[leg, 1] + f * (route[nxt, 1] - route[leg, 1])
        gap = rng.uniform(p[P_GAP_LO], p[P_GAP_HI])
        # walk back along the route from the person
        x, y, j, left = px, py, leg, gap
        while left > 1e-9:
            bx, by = route[j, 0], route[j, 1]
            d = py_hypot(x - bx, y - by)
            if d >= left:
                x += (bx - x) * left / d
                y += (by - y) * left / d
                left = 0.0
            else:
                x, y, left = bx, by, left - d
                j = (j - 1) % m
        if _near(x, y, r + 0.1, segs, n):
            continue
        # straight-line distance in the band, and behind the walking direction (a route
        # walks back the way it came, so walking back from the person can overtake them)
        ux = route[nxt, 0] - route[leg, 0]
        uy = route[nxt, 1] - route[leg, 1]
        dist = py_hypot(px - x, py - y)
        if (not p[P_BAND_LO] <= dist <= p[P_BAND_HI]
                or (px - x) * ux + (py - y) * uy < 0.5 * dist * py_hypot(ux, uy)):
            continue
        if not _leg_clear(x, y, px, py, 0.0, segs, n):
            continue
        return True, px, py, nxt, x, y, math.atan2(py - y, px - x)
    return False, 0.0, 0.0, 0, 0.0, 0.0, 0.0


@njit(cache=True)
def _attempt(rng: np.random.Generator, p: NDArray[np.float64], q: NDArray[np.int64],
             outer: NDArray[np.float64]) -> tuple:
    """One try at a warehouse (steps 1-6 of the module docstring; the flood fill is left to
    the caller). Returns ``(ok, segs, n_segs, n_walls, n_shelves, rooms, doors, door_rooms,
    start_room, people, routes, n_route, robot, exit_goal, targets)``; ``people`` rows are
    ``(x, y, radius, speed, next waypoint)``."""
    rows = q[Q_ROWS]
    cols = q[Q_COLS]
    n_rooms = rows * cols
    width = p[P_W]
    height = p[P_H]
    t = p[P_T]
    follow = q[Q_FOLLOW] == 1
    r = p[P_ROBOT_R]

    # 1. rooms: the splits of the grid, jittered
    xs = np.zeros(cols + 1)
    side = width / cols
    for j in range(1, cols):
        xs[j] = j * side + rng.uniform(-1.0, 1.0) * p[P_JITTER] * side / 2.0
    xs[cols] = width
    ys = np.zeros(rows + 1)
    side = height / rows
    for j in range(1, rows):
        ys[j] = j * side + rng.uniform(-1.0, 1.0) * p[P_JITTER] * side / 2.0
    ys[rows] = height
    rooms = np.zeros((n_rooms, 4))
    for i in range(rows):
        for j in range(cols):
            k = i * cols + j
            rooms[k, 0] = xs[j]
            rooms[k, 1] = ys[i]
            rooms[k, 2] = xs[j + 1]
            rooms[k, 3] = ys[i + 1]
    # 2. doors: a random spanning tree of the shared walls plus extra doors
    n_edges = rows * (cols - 1) + cols * (rows - 1)
    e_int = np.zeros((n_edges, 3), dtype=np.int64)  # room a, room b, vertical
    e_f = np.zeros((n_edges, 3))  # wall coordinate, lo, hi
    ne = 0
    for i in range(rows):
        for j in range(cols):
            k = i * cols + j
            if j + 1 < cols:
                e_int[ne, 0], e_int[ne, 1], e_int[ne, 2] = k, k + 1, 1
                e_f[ne, 0], e_f[ne, 1], e_f[ne, 2] = xs[j + 1], ys[i], ys[i + 1]
                ne += 1
            if i + 1 < rows:
                e_int[ne, 0], e_int[ne, 1], e_int[ne, 2] = k, k + cols, 0
                e_f[ne, 0], e_f[ne, 1], e_f[ne, 2] = ys[i + 1], xs[j], xs[j + 1]
                ne += 1
    parent = np.arange(n_rooms)
    segs = np.zeros((256, 6))
    segs[: outer.shape[0]] = outer
    ns = outer.shape[0]
    doors = np.zeros((n_edges, 5))
    door_rooms = np.zeros((n_edges, 2), dtype=np.int64)
    nd = 0
    for e in rng.permutation(n_edges):
        a, b, vertical = e_int[e, 0], e_int[e, 1], e_int[e, 2] == 1
        at, lo, hi = e_f[e, 0], e_f[e, 1], e_f[e, 2]
        ra = _find_root(parent, a)
        rb = _find_root(parent, b)
        tree = ra != rb
        if tree:
            parent[ra] = rb
        segs = _reserve(segs, ns, 2)
        if tree or rng.random() < p[P_EXTRA]:
            dw = rng.uniform(p[P_DW_LO], p[P_DW_HI])
            m = p[P_DOOR_MARGIN] + t / 2.0 + dw / 2.0
            c = rng.uniform(lo + m, hi - m)
            if vertical:
                doors[nd, 0], doors[nd, 1], doors[nd, 3], doors[nd, 4] = at, c, 1.0, 0.0
            else:
                doors[nd, 0], doors[nd, 1], doors[nd, 3], doors[nd, 4] = c, at, 0.0, 1.0
            doors[nd, 2] = dw
            door_rooms[nd, 0] = a
            door_rooms[nd, 1] = b
            nd += 1
            pieces = ((lo, c - dw / 2.0), (c + dw / 2.0, hi))
            n_pieces = 2
        else:
            pieces = ((lo, hi), (0.0, 0.0))
            n_pieces = 1
        for k in range(n_pieces):  # two-sided segments: thin walls, seen from both rooms
            p0, p1 = pieces[k]
            if vertical:
                segs[ns, 0], segs[ns, 1], segs[ns, 2], segs[ns, 3] = at, p0, at, p1
            else:
                segs[ns, 0], segs[ns, 1], segs[ns, 2], segs[ns, 3] = p0, at, p1, at
            segs[ns, 4] = 0.0
            segs[ns, 5] = 0.0
            ns += 1
    doors = doors[:nd].copy()
    door_rooms = door_rooms[:nd].copy()
    adj = np.zeros((n_rooms, max(nd, 1), 2), dtype=np.int64)  # (door, other room) per room
    n_adj = np.zeros(n_rooms, dtype=np.int64)
    for k in range(nd):
        a, b = door_rooms[k, 0], door_rooms[k, 1]
        adj[a, n_adj[a], 0], adj[a, n_adj[a], 1] = k, b
        n_adj[a] += 1
        adj[b, n_adj[b], 0], adj[b, n_adj[b], 1] = k, a
        n_adj[b] += 1
    n_walls = ns

    start_room = rng.integers(0, n_rooms)
    # 3. shelves
    half_t = t / 2.0
    n_shelves = 0
    no_shelves = -1 if follow else start_room
    for k in range(n_rooms):
        if k == no_shelves or rng.random() >= p[P_SHELF_ROOMS]:
            continue
        x0, y0, x1, y1 = rooms[k, 0], rooms[k, 1], rooms[k, 2], rooms[k, 3]
        depth = rng.uniform(p[P_SD_LO], p[P_SD_HI])
        aisle = rng.uniform(p[P_AW_LO], p[P_AW_HI])
        along_x = (x1 - x0) >= (y1 - y0)
        inset = half_t + p[P_SHELF_MARGIN]
        length = (x1 - x0 if along_x else y1 - y0) - 2.0 * inset
        across = (y1 - y0 if along_x else x1 - x0) - 2.0 * inset
        count = math.floor((across + aisle) / (depth + aisle))
        if count < 1 or length < 1.0:
            continue
        first = (across - (count * depth + (count - 1) * aisle)) / 2.0 + inset + depth / 2.0
        segs = _reserve(segs, ns, 4 * count)
        for i in range(count):
            off = first + i * (depth + aisle)
            if along_x:
                ns = add_box(segs, ns, (x0 + x1) / 2.0, y0 + off, length, depth, 0.0)
            else:
                ns = add_box(segs, ns, x0 + off, (y0 + y1) / 2.0, depth, length, 0.0)
            n_shelves += 1

    # 4-5. the person, the robot, the route
    fail = (False, segs, ns, n_walls, n_shelves, rooms, doors, door_rooms, start_room,
            np.zeros((0, 5)), np.zeros((0, 0, 2)), np.zeros(0, dtype=np.int64), np.zeros(3),
            np.zeros(2), np.zeros((0, 2)))
    prad = rng.uniform(p[P_TR_LO], p[P_TR_HI])
    pspeed = rng.uniform(p[P_TS_LO], p[P_TS_HI])
    robot = np.zeros(3)
    if not follow:
        x0, y0, x1, y1 = rooms[start_room, 0], rooms[start_room, 1], rooms[start_room, 2], rooms[start_room, 3]
        m = t / 2.0 + r + p[P_CLEARANCE]
        robot[0] = rng.uniform(x0 + m, x1 - m)
        robot[1] = rng.uniform(y0 + m, y1 - m)
        robot[2] = rng.uniform(-math.pi, math.pi)
    avoid = -1 if follow else start_room
    route = _route(rng, avoid, prad, rooms, doors, door_rooms, adj, n_adj, p, q, segs, ns)
    if route.shape[0] == 0:
        return fail
    if follow:
        found, px, py, target_wp, rx, ry, heading = _behind(rng, route, p, segs, ns)
        if not found:
            return fail
        robot[0], robot[1], robot[2] = rx, ry, heading
        start_room = 0
        for k in range(n_rooms):
            if rooms[k, 0] <= rx <= rooms[k, 2] and rooms[k, 1] <= ry <= rooms[k, 3]:
                start_room = k
                break
    else:
        px, py = route[0, 0], route[0, 1]
        target_wp = 1 % route.shape[0]
    max_people = 1 + max(q[Q_WORK_HI], 0)
    people = np.zeros((max_people, 5))
    routes = np.zeros((max_people, route.shape[0], 2))
    n_route = np.zeros(max_people, dtype=np.int64)
    people[0, 0], people[0, 1], people[0, 2], people[0, 3], people[0, 4] = px, py, prad, pspeed, target_wp
    routes[0, : route.shape[0]] = route
    n_route[0] = route.shape[0]
    n_people = 1
    n_workers = rng.integers(q[Q_WORK_LO], q[Q_WORK_HI] + 1)
    for _ in range(n_workers):
        wrad = rng.uniform(p[P_TR_LO], p[P_TR_HI])
        wspeed = rng.uniform(p[P_TS_LO], p[P_TS_HI])
        wroute = _route(rng, avoid, wrad, rooms, doors, door_rooms, adj, n_adj, p, q, segs, ns)
        m = wroute.shape[0]
        if m == 0:
            continue
        leg = rng.integers(0, m)
        nxt = (leg + 1) % m
        f = rng.random()
        wx = wroute[leg, 0] + f * (wroute[nxt, 0] - wroute[leg, 0])
        wy = wroute[leg, 1] + f * (wroute[nxt, 1] - wroute[leg, 1])
        if py_hypot(wx - robot[0], wy - robot[1]) < r + wrad + p[P_START_KEEPOUT]:
            continue
        clash = False
        for i in range(n_people):
            if py_hypot(wx - people[i, 0], wy - people[i, 1]) < wrad + people[i, 2] + 0.1:
                clash = True
                break
        if clash:
            continue
        if m > routes.shape[1]:
            grown = np.zeros((max_people, m, 2))
            grown[:, : routes.shape[1]] = routes
            routes = grown
        people[n_people, 0], people[n_people, 1], people[n_people, 2] = wx, wy, wrad
        people[n_people, 3], people[n_people, 4] = wspeed, nxt
        routes[n_people, :m] = wroute
        n_route[n_people] = m
        n_people += 1
    # every route leg, person first
    n_legs = 0
    for i in range(n_people):
        n_legs += n_route[i]
    legs = np.zeros((n_legs, 4))
    k = 0
    route_r = people[0, 2]
    for i in range(n_people):
        m = n_route[i]
        for j in range(m):
            nj = (j + 1) % m
            legs[k, 0], legs[k, 1] = routes[i, j, 0], routes[i, j, 1]
            legs[k, 2], legs[k, 3] = routes[i, nj, 0], routes[i, nj, 1]
            k += 1
        route_r = max(route_r, people[i, 2])

    # 6. boxes
    counts = rng.integers(q[Q_BOX_LO], q[Q_BOX_HI] + 1, size=n_rooms)
    u = rng.random((n_rooms, max(1, q[Q_BOX_HI]), _BOX_TRIES, 5))
    cfg = np.array([t / 2.0, p[P_BS_LO], p[P_BS_HI], p[P_KEEPOUT], route_r + 0.15, robot[0],
                    robot[1], r + p[P_CLEARANCE]])
    segs = _reserve(segs, ns, 4 * counts.sum())
    ns = _place_boxes(u, counts, rooms, cfg, doors, legs, segs, ns, n_walls)

    # the exit goal: beyond the start room's door nearest the robot
    best = -1
    best_d = 0.0
    for k in range(nd):
        if door_rooms[k, 0] == start_room or door_rooms[k, 1] == start_room:
            d = py_hypot(doors[k, 0] - robot[0], doors[k, 1] - robot[1])
            if best < 0 or d < best_d:
                best = k
                best_d = d
    if best < 0:
        raise ValueError("min() arg is an empty sequence")  # what the Python generator raised
    sign = 1.0 if door_rooms[best, 0] == start_room else -1.0
    depth = p[P_EXIT_DEPTH] + 0.1
    exit_goal = np.array([doors[best, 0] + sign * depth * doors[best, 3],
                          doors[best, 1] + sign * depth * doors[best, 4]])
    targets = np.zeros((nd + route.shape[0] + 1, 2))
    targets[:nd] = doors[:, :2]
    targets[nd : nd + route.shape[0]] = route
    targets[-1, 0] = px
    targets[-1, 1] = py
    # each person's initial velocity: their speed toward their next waypoint
    return (True, segs, ns, n_walls, n_shelves, rooms, doors, door_rooms, start_room,
            people[:n_people].copy(), routes[:n_people].copy(), n_route[:n_people].copy(),
            robot, exit_goal, targets)


@njit(cache=True)
def _velocities(people: NDArray[np.float64], routes: NDArray[np.float64]) -> NDArray[np.float64]:
    """Each person's start velocity: their speed toward their next waypoint."""
    vel = np.zeros((people.shape[0], 2))
    for i in range(people.shape[0]):
        nxt = int(people[i, 4])
        dx = routes[i, nxt, 0] - people[i, 0]
        dy = routes[i, nxt, 1] - people[i, 1]
        d = py_hypot(dx, dy)
        if d == 0.0:
            d = 1.0
        vel[i, 0] = people[i, 3] * dx / d
        vel[i, 1] = people[i, 3] * dy / d
    return vel


@lru_cache(maxsize=8)
def _outer_walls(width: float, height: float) -> NDArray[np.float64]:
    """The warehouse's outer walls (inward normals), built once per size."""
    walls = room_segments(width, height)
    walls.flags.writeable = False
    return walls


@lru_cache(maxsize=64)
def _parameters(scenario: Scenario, robot_radius: float) -> tuple[NDArray[np.float64], NDArray[np.int64]]:
    """The attempt kernel's float and integer parameters of ``scenario`` (built once)."""
    w, t, f = scenario.warehouse, scenario.target, scenario.following
    p = np.zeros(N_P)
    p[P_W], p[P_H] = w.size
    p[P_JITTER], p[P_T] = w.split_jitter, w.wall_thickness
    p[P_DW_LO], p[P_DW_HI] = w.door_width
    p[P_DOOR_MARGIN], p[P_EXTRA], p[P_SHELF_ROOMS] = w.door_margin, w.extra_doors, w.shelf_rooms
    p[P_SD_LO], p[P_SD_HI] = w.shelf_depth
    p[P_AW_LO], p[P_AW_HI] = w.aisle_width
    p[P_SHELF_MARGIN] = w.shelf_margin
    p[P_BS_LO], p[P_BS_HI] = w.box_size
    p[P_KEEPOUT], p[P_CLEARANCE] = w.door_keepout, w.clearance
    p[P_TR_LO], p[P_TR_HI] = t.radius
    p[P_TS_LO], p[P_TS_HI] = t.speed
    p[P_DOOR_OFFSET], p[P_START_KEEPOUT] = t.door_offset, t.start_keepout
    p[P_GAP_LO], p[P_GAP_HI] = f.start_gap
    p[P_BAND_LO], p[P_BAND_HI] = f.band
    p[P_EXIT_DEPTH], p[P_ROBOT_R] = f.exit_depth, robot_radius
    q = np.zeros(N_Q, dtype=np.int64)
    q[Q_ROWS], q[Q_COLS] = w.grid
    q[Q_BOX_LO], q[Q_BOX_HI] = w.boxes
    q[Q_ROOMS_LO], q[Q_ROOMS_HI] = t.rooms
    q[Q_WORK_LO], q[Q_WORK_HI] = scenario.workers
    q[Q_FOLLOW] = 1 if scenario.stage == "follow" else 0
    p.flags.writeable = False
    q.flags.writeable = False
    return p, q


def _build(scenario: Scenario, robot: RobotConfig, rng: np.random.Generator) -> WarehouseLayout | None:
    """One attempt: the kernel's draw, the connectivity check, the layout (None on failure)."""
    p, q = _parameters(scenario, float(robot.radius))
    (ok, segs, ns, n_walls, n_shelves, rooms, doors, door_rooms, start_room, people, routes,
     n_route, pose, exit_goal, targets) = _attempt(rng, p, q, _outer_walls(*scenario.warehouse.size))
    if not ok:
        return None
    reached = reachable_cells(segs, ns, p[P_W], p[P_H], robot.radius, GRID_CELL, pose[:2], targets)
    if not reached.all():
        return None
    n = people.shape[0]
    k = int(n_route.max())
    wps = np.zeros((n, k, 2))
    for i in range(n):
        wps[i, : n_route[i]] = routes[i, : n_route[i]]
    world = WorldLayout(
        room=(float(p[P_W]), float(p[P_H])),
        segments=segs[:ns].copy(),
        circles=np.zeros((0, 3)),
        ped_pos=people[:, :2].copy(),
        ped_vel=_velocities(people, routes),
        ped_radius=people[:, 2].copy(),
        ped_speed=people[:, 3].copy(),
        ped_waypoints=wps,
        ped_n_waypoints=n_route,
        ped_wp_index=people[:, 4].astype(np.int64),
        robot=pose,
        goal=exit_goal.copy(),
        meta={"scenario": scenario.name},
    )
    return WarehouseLayout(
        world=world,
        rooms=rooms,
        doors=doors,
        door_rooms=door_rooms,
        start_room=int(start_room),
        exit_goal=exit_goal,
        n_walls=int(n_walls),
        n_shelves=int(n_shelves),
        meta={"scenario": scenario.name},
    )


def sample_layout(scenario: Scenario, robot: RobotConfig, generator: np.random.Generator) -> WarehouseLayout:
    """Draw one warehouse of ``scenario`` for a robot of ``robot.radius`` using ``generator``.

    Raises :class:`GenerationError` when ``warehouse.tries`` attempts all fail.
    """
    for _ in range(scenario.warehouse.tries):
        layout = _build(scenario, robot, generator)
        if layout is not None:
            return layout
    raise GenerationError(
        f"scenario {scenario.name!r}: no connected warehouse within warehouse.tries = "
        f"{scenario.warehouse.tries} attempts; expected looser settings (fewer or smaller "
        f"warehouse.boxes, a smaller door_keepout, wider doors or fewer target.rooms)"
    )
