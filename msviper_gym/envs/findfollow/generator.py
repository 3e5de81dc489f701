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
   radius from every segment) from the robot's start must reach every door and every waypoint
   of the person's route.

An attempt that fails (a route with no clear legs, a disconnected grid) is redrawn from the
same generator; after ``warehouse.tries`` attempts :class:`GenerationError` is raised, never a
hang.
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


@njit(cache=True)
def reachable_cells(segs: NDArray[np.float64], n: int, width: float, height: float,
                    radius: float, cell: float, start: NDArray[np.float64],
                    targets: NDArray[np.float64]) -> NDArray[np.bool_]:
    """Which ``targets`` a disc of ``radius`` can reach from ``start`` (grid flood fill).

    Cells are ``cell`` wide; a cell is free when its centre keeps ``radius`` from every
    segment, and the disc moves between 4-connected free cells.
    """
    nx = int(np.ceil(width / cell))
    ny = int(np.ceil(height / cell))
    # 0 free, 1 blocked, 2 reached
    state = np.zeros(ny * nx, dtype=np.uint8)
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
            cy = (j + 0.5) * cell - ay
            row = j * nx
            for i in range(i0, i1 + 1):
                if state[row + i]:
                    continue
                cx = (i + 0.5) * cell - ax
                f = 0.0
                if len2 > 0.0:
                    f = min(1.0, max(0.0, (cx * ex + cy * ey) / len2))
                dx = cx - f * ex
                dy = cy - f * ey
                if dx * dx + dy * dy < r2:
                    state[row + i] = 1
    out = np.zeros(targets.shape[0], dtype=np.bool_)
    si = min(nx - 1, max(0, int(start[0] / cell)))
    sj = min(ny - 1, max(0, int(start[1] / cell)))
    q0 = sj * nx + si
    if state[q0]:
        return out
    queue = np.empty(nx * ny, dtype=np.int32)
    queue[0] = q0
    state[q0] = 2
    head = 0
    tail = 1
    while head < tail:
        q = queue[head]
        head += 1
        i = q % nx
        if i + 1 < nx and state[q + 1] == 0:
            state[q + 1] = 2
            queue[tail] = q + 1
            tail += 1
        if i > 0 and state[q - 1] == 0:
            state[q - 1] = 2
            queue[tail] = q - 1
            tail += 1
        if q + nx < nx * ny and state[q + nx] == 0:
            state[q + nx] = 2
            queue[tail] = q + nx
            tail += 1
        if q >= nx and state[q - nx] == 0:
            state[q - nx] = 2
            queue[tail] = q - nx
            tail += 1
    for t in range(targets.shape[0]):
        ti = min(nx - 1, max(0, int(targets[t, 0] / cell)))
        tj = min(ny - 1, max(0, int(targets[t, 1] / cell)))
        out[t] = state[tj * nx + ti] == 2
    return out


# ---------------------------------------------------------------------------------------------
# The attempt.


@lru_cache(maxsize=8)
def _outer_walls(width: float, height: float) -> NDArray[np.float64]:
    """The warehouse's outer walls (inward normals), built once per size."""
    walls = room_segments(width, height)
    walls.flags.writeable = False
    return walls


class _Segments:
    """A growing segment table (rows ``ax, ay, bx, by, nx, ny``)."""

    def __init__(self, capacity: int) -> None:
        self.rows = np.zeros((capacity, 6))
        self.n = 0

    def add(self, rows: NDArray[np.float64]) -> None:
        m = rows.shape[0]
        self.reserve(m)
        self.rows[self.n : self.n + m] = rows
        self.n += m

    def reserve(self, m: int) -> None:
        if self.n + m > self.rows.shape[0]:
            self.rows = np.concatenate([self.rows, np.zeros((self.n + m, 6))])

    def box(self, cx: float, cy: float, w: float, h: float, angle: float = 0.0) -> None:
        """Append the 4 one-sided faces of a box (the indoor generator's kernel)."""
        self.reserve(4)
        self.n = add_box(self.rows, self.n, cx, cy, w, h, angle)


class _Attempt:
    """One try at a warehouse (see the module docstring); ``build`` returns None on failure."""

    def __init__(self, scenario: Scenario, robot: RobotConfig, rng: np.random.Generator) -> None:
        self.s = scenario
        self.w = scenario.warehouse
        self.robot = robot
        self.rng = rng
        self.segs = _Segments(256)

    # -- rooms, doors, walls -----------------------------------------------------------------
    def _splits(self, total: float, count: int) -> NDArray[np.float64]:
        side = total / count
        cuts = [0.0]
        for j in range(1, count):
            cuts.append(j * side + self.rng.uniform(-1.0, 1.0) * self.w.split_jitter * side / 2.0)
        cuts.append(total)
        return np.array(cuts)

    def _rooms_and_doors(self) -> None:
        w = self.w
        rng = self.rng
        width, height = w.size
        rows, cols = w.grid
        xs = self._splits(width, cols)
        ys = self._splits(height, rows)
        self.rooms = np.array(
            [[xs[j], ys[i], xs[j + 1], ys[i + 1]] for i in range(rows) for j in range(cols)]
        )
        edges = []  # (room a, room b, vertical wall?, wall coordinate, lo, hi)
        for i in range(rows):
            for j in range(cols):
                r = i * cols + j
                if j + 1 < cols:
                    edges.append((r, r + 1, True, xs[j + 1], ys[i], ys[i + 1]))
                if i + 1 < rows:
                    edges.append((r, r + cols, False, ys[i + 1], xs[j], xs[j + 1]))
        parent = list(range(rows * cols))

        def find(a: int) -> int:
            while parent[a] != a:
                parent[a] = parent[parent[a]]
                a = parent[a]
            return a

        self.segs.add(_outer_walls(width, height))
        t = w.wall_thickness
        doors, door_rooms = [], []
        for k in rng.permutation(len(edges)):
            a, b, vertical, at, lo, hi = edges[int(k)]
            ra, rb = find(a), find(b)
            tree = ra != rb
            if tree:
                parent[ra] = rb
            has_door = tree or rng.random() < w.extra_doors
            pieces = [(lo, hi)]
            if has_door:
                dw = rng.uniform(*w.door_width)
                m = w.door_margin + t / 2.0 + dw / 2.0
                c = rng.uniform(lo + m, hi - m)
                pieces = [(lo, c - dw / 2.0), (c + dw / 2.0, hi)]
                cx, cy = (at, c) if vertical else (c, at)
                normal = (1.0, 0.0) if vertical else (0.0, 1.0)
                doors.append([cx, cy, dw, *normal])
                door_rooms.append([a, b])
            for p0, p1 in pieces:  # two-sided segments: thin walls, seen from both rooms
                self.segs.add(np.array([[at, p0, at, p1, 0.0, 0.0] if vertical
                                        else [p0, at, p1, at, 0.0, 0.0]]))
        self.doors = np.array(doors, dtype=np.float64).reshape(-1, 5)
        self.door_rooms = np.array(door_rooms, dtype=np.int64).reshape(-1, 2)
        self.adjacent: list[list[tuple[int, int]]] = [[] for _ in range(rows * cols)]
        for k, (a, b) in enumerate(door_rooms):
            self.adjacent[a].append((k, b))
            self.adjacent[b].append((k, a))
        self.n_walls = self.segs.n

    def _shelves(self, start_room: int) -> int:
        w = self.w
        rng = self.rng
        half_t = w.wall_thickness / 2.0
        count = 0
        for r, (x0, y0, x1, y1) in enumerate(self.rooms):
            if r == start_room or rng.random() >= w.shelf_rooms:
                continue
            depth = rng.uniform(*w.shelf_depth)
            aisle = rng.uniform(*w.aisle_width)
            along_x = (x1 - x0) >= (y1 - y0)
            inset = half_t + w.shelf_margin
            length = (x1 - x0 if along_x else y1 - y0) - 2.0 * inset
            across = (y1 - y0 if along_x else x1 - x0) - 2.0 * inset
            n = math.floor((across + aisle) / (depth + aisle))
            if n < 1 or length < 1.0:
                continue
            first = (across - (n * depth + (n - 1) * aisle)) / 2.0 + inset + depth / 2.0
            for k in range(n):
                off = first + k * (depth + aisle)
                if along_x:
                    self.segs.box((x0 + x1) / 2.0, y0 + off, length, depth)
                else:
                    self.segs.box(x0 + off, (y0 + y1) / 2.0, depth, length)
                count += 1
        return count

    # -- routes ------------------------------------------------------------------------------
    def _neighbours(self, room: int) -> list[tuple[int, int]]:
        """``(door, other room)`` of every door of ``room``."""
        return self.adjacent[room]

    def _door_point(self, door: int, room: int) -> tuple[float, float]:
        cx, cy, _, nx, ny = self.doors[door]
        sign = -1.0 if self.door_rooms[door, 0] == room else 1.0
        off = self.s.target.door_offset
        return cx + sign * off * nx, cy + sign * off * ny

    def _room_point(self, room: int, rad: float, ends: list[tuple[float, float]]) -> tuple[float, float] | None:
        x0, y0, x1, y1 = self.rooms[room]
        m = self.w.wall_thickness / 2.0 + rad + 0.3
        u = self.rng.random((_POINT_TRIES, 2))
        xa, ya, xb, yb = x0 + m, y0 + m, x1 - m, y1 - m
        k = _free_point(u, xa, ya, xb, yb, rad, np.array(ends, dtype=np.float64).reshape(-1, 2),
                        self.segs.rows, self.segs.n)
        if k < 0:
            return None
        return xa + u[k, 0] * (xb - xa), ya + u[k, 1] * (yb - ya)

    def _route(self, avoid: int, rad: float) -> NDArray[np.float64] | None:
        rng = self.rng
        n_rooms = len(self.rooms)
        lo, hi = self.s.target.rooms
        for _ in range(_ROUTE_TRIES):
            k = int(rng.integers(lo, hi + 1))
            choices = [r for r in range(n_rooms) if r != avoid] or list(range(n_rooms))
            seq = [choices[int(rng.integers(len(choices)))]]
            via: list[int] = []
            for _ in range(k - 1):
                options = self._neighbours(seq[-1])
                if len(seq) > 1 and len(options) > 1:
                    options = [o for o in options if o[1] != seq[-2]]
                door, nxt = options[int(rng.integers(len(options)))]
                via.append(door)
                seq.append(nxt)
            points: list[tuple[float, float]] = []
            ok = True
            for i, room in enumerate(seq):
                ends = []
                if i > 0:
                    ends.append(self._door_point(via[i - 1], room))
                if i + 1 < len(seq):
                    ends.append(self._door_point(via[i], room))
                if len(seq) == 1:
                    first = self._room_point(room, rad, [])
                    if first is None:
                        ok = False
                        break
                    ends = [first]
                    points.append(first)
                p = self._room_point(room, rad, ends)
                if p is None:
                    ok = False
                    break
                if i > 0:
                    points.append(ends[0])
                points.append(p)
                if i + 1 < len(seq):
                    points.append(ends[-1])
            if not ok:
                continue
            fwd = points
            loop = fwd + fwd[-2:0:-1] if len(seq) > 1 else fwd
            route = np.array(loop, dtype=np.float64)
            if _route_clear(route, rad, self.segs.rows, self.segs.n):
                return route
        return None

    @staticmethod
    def _legs(route: NDArray[np.float64]) -> NDArray[np.float64]:
        return np.hstack((route, np.vstack((route[1:], route[:1]))))

    def _behind(self, route: NDArray[np.float64], prad: float) -> tuple | None:
        """The follow stage's start: the person on a leg, the robot ``start_gap`` behind."""
        rng = self.rng
        r = self.robot.radius
        segs, n = self.segs.rows, self.segs.n
        m = len(route)
        for _ in range(20):
            leg = int(rng.integers(m))
            nxt = (leg + 1) % m
            f = rng.random()
            px, py = route[leg] + f * (route[nxt] - route[leg])
            gap = rng.uniform(*self.s.following.start_gap)
            # walk back along the route from the person
            x, y, j, left = px, py, leg, gap
            while left > 1e-9:
                bx, by = route[j]
                d = math.hypot(x - bx, y - by)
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
            ux, uy = route[nxt] - route[leg]
            dist = math.hypot(px - x, py - y)
            band = self.s.following.band
            if not band[0] <= dist <= band[1] or (px - x) * ux + (py - y) * uy < 0.5 * dist * math.hypot(ux, uy):
                continue
            if not _leg_clear(x, y, px, py, 0.0, segs, n):
                continue
            heading = math.atan2(py - y, px - x)
            return (px, py, nxt), (x, y, heading)
        return None

    # -- boxes -------------------------------------------------------------------------------
    def _boxes(self, legs: NDArray[np.float64], route_r: float, start: tuple[float, float]) -> None:
        w = self.w
        counts = self.rng.integers(w.boxes[0], w.boxes[1] + 1, size=len(self.rooms))
        u = self.rng.random((len(self.rooms), max(1, w.boxes[1]), _BOX_TRIES, 5))
        cfg = np.array([w.wall_thickness / 2.0, *w.box_size, w.door_keepout, route_r + 0.15,
                        start[0], start[1], self.robot.radius + w.clearance])
        self.segs.reserve(4 * int(counts.sum()))
        self.segs.n = _place_boxes(u, counts.astype(np.int64), self.rooms, cfg, self.doors, legs,
                                   self.segs.rows, self.segs.n, self.n_walls)

    # -- the whole attempt -------------------------------------------------------------------
    def build(self) -> WarehouseLayout | None:
        rng = self.rng
        s = self.s
        r = self.robot.radius
        self._rooms_and_doors()
        follow = s.stage == "follow"
        start_room = int(rng.integers(len(self.rooms)))
        n_shelves = self._shelves(-1 if follow else start_room)
        t = s.target
        prad = rng.uniform(*t.radius)
        pspeed = rng.uniform(*t.speed)
        robot = None
        if not follow:
            x0, y0, x1, y1 = self.rooms[start_room]
            m = self.w.wall_thickness / 2.0 + r + self.w.clearance
            robot = (rng.uniform(x0 + m, x1 - m), rng.uniform(y0 + m, y1 - m),
                     rng.uniform(-math.pi, math.pi))
        route = self._route(-1 if follow else start_room, prad)
        if route is None:
            return None
        if follow:
            placed = self._behind(route, prad)
            if placed is None:
                return None
            (px, py, target_wp), robot = placed
            start_room = self._room_of(robot[0], robot[1])
        else:
            px, py = route[0]
            target_wp = 1 % len(route)
        people = [(px, py, prad, pspeed, route, target_wp)]
        all_legs = [self._legs(route)]
        n_workers = int(rng.integers(s.workers[0], s.workers[1] + 1))
        for _ in range(n_workers):
            wrad = rng.uniform(*t.radius)
            wspeed = rng.uniform(*t.speed)
            wroute = self._route(-1 if follow else start_room, wrad)
            if wroute is None:
                continue
            leg = int(rng.integers(len(wroute)))
            nxt = (leg + 1) % len(wroute)
            f = rng.random()
            wx, wy = wroute[leg] + f * (wroute[nxt] - wroute[leg])
            if math.hypot(wx - robot[0], wy - robot[1]) < r + wrad + t.start_keepout:
                continue
            if any(math.hypot(wx - q[0], wy - q[1]) < wrad + q[2] + 0.1 for q in people):
                continue
            people.append((wx, wy, wrad, wspeed, wroute, nxt))
            all_legs.append(self._legs(wroute))
        legs = np.concatenate(all_legs)
        self._boxes(legs, max(q[2] for q in people), (robot[0], robot[1]))

        # the exit goal: beyond the start room's door nearest the robot
        exit_goal = self._exit_goal(start_room, robot)
        targets = np.concatenate([self.doors[:, :2], route, [[px, py]]])
        ok = reachable_cells(self.segs.rows, self.segs.n, *self.w.size, r, GRID_CELL,
                             np.array(robot[:2]), targets)
        if not ok.all():
            return None
        return self._layout(people, robot, exit_goal, start_room, n_shelves)

    def _room_of(self, x: float, y: float) -> int:
        for k, (x0, y0, x1, y1) in enumerate(self.rooms.tolist()):
            if x0 <= x <= x1 and y0 <= y <= y1:
                return k
        return 0

    def _exit_goal(self, room: int, robot: tuple[float, float, float]) -> NDArray[np.float64]:
        mine = [k for k, (a, b) in enumerate(self.door_rooms) if room in (a, b)]
        k = min(mine, key=lambda d: math.hypot(self.doors[d, 0] - robot[0], self.doors[d, 1] - robot[1]))
        cx, cy, _, nx, ny = self.doors[k]
        sign = 1.0 if self.door_rooms[k, 0] == room else -1.0
        depth = self.s.following.exit_depth + 0.1
        return np.array([cx + sign * depth * nx, cy + sign * depth * ny])

    def _layout(self, people: list, robot: tuple, exit_goal: NDArray[np.float64],
                start_room: int, n_shelves: int) -> WarehouseLayout:
        n = len(people)
        k = max(len(q[4]) for q in people)
        wps = np.zeros((n, k, 2))
        n_wp = np.zeros(n, dtype=np.int64)
        vel = np.zeros((n, 2))
        for i, (x, y, _, speed, route, nxt) in enumerate(people):
            wps[i, : len(route)] = route
            n_wp[i] = len(route)
            dx, dy = route[nxt, 0] - x, route[nxt, 1] - y
            d = math.hypot(dx, dy) or 1.0
            vel[i] = speed * dx / d, speed * dy / d
        world = WorldLayout(
            room=(float(self.w.size[0]), float(self.w.size[1])),
            segments=self.segs.rows[: self.segs.n].copy(),
            circles=np.zeros((0, 3)),
            ped_pos=np.array([[q[0], q[1]] for q in people], dtype=np.float64),
            ped_vel=vel,
            ped_radius=np.array([q[2] for q in people], dtype=np.float64),
            ped_speed=np.array([q[3] for q in people], dtype=np.float64),
            ped_waypoints=wps,
            ped_n_waypoints=n_wp,
            ped_wp_index=np.array([q[5] for q in people], dtype=np.int64),
            robot=np.array(robot, dtype=np.float64),
            goal=exit_goal.copy(),
            meta={"scenario": self.s.name},
        )
        return WarehouseLayout(
            world=world,
            rooms=self.rooms,
            doors=self.doors,
            door_rooms=self.door_rooms,
            start_room=start_room,
            exit_goal=exit_goal,
            n_walls=self.n_walls,
            n_shelves=n_shelves,
            meta={"scenario": self.s.name},
        )


def sample_layout(scenario: Scenario, robot: RobotConfig, generator: np.random.Generator) -> WarehouseLayout:
    """Draw one warehouse of ``scenario`` for a robot of ``robot.radius`` using ``generator``.

    Raises :class:`GenerationError` when ``warehouse.tries`` attempts all fail.
    """
    for _ in range(scenario.warehouse.tries):
        layout = _Attempt(scenario, robot, generator).build()
        if layout is not None:
            return layout
    raise GenerationError(
        f"scenario {scenario.name!r}: no connected warehouse within warehouse.tries = "
        f"{scenario.warehouse.tries} attempts; expected looser settings (fewer or smaller "
        f"warehouse.boxes, a smaller door_keepout, wider doors or fewer target.rooms)"
    )
