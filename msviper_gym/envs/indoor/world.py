"""Geometry and state of indoor worlds, stored struct-of-arrays with a leading batch dimension.

One world is a walled room with static obstacles, pedestrians, a robot and a goal. A
:class:`WorldLayout` describes one world in plain arrays (what a scenario generator produces, or
what a user builds by hand with :meth:`WorldLayout.build`). A :class:`WorldBatch` holds ``N``
worlds in padded arrays (``(N, capacity, ...)`` plus a count per world) and advances them all in
one call of the numba kernel :func:`step_worlds`. The single env is a batch of one, so the same
compiled code produces the single-env and the vector-env trajectories, bit for bit.

Physical model (units m, s, rad):

* The robot is a disc of radius ``robot.radius`` (0.2 m by default) driven as a unicycle: every
  step of ``dt`` (0.1 s) it executes a commanded (v, ω), optionally rate-limited by the
  acceleration limits, and moves along the exact circular arc. Heading 0 is +x, counter-
  clockwise positive.
* Static geometry is segments (room walls, box faces, doorway walls) and circles (pillars).
  A box is 4 one-sided segments whose normals point out of it.
* Pedestrians are discs moved by the social-force model of :mod:`.crowd`.
* A collision is geometric overlap: the robot disc intersects a segment, a pillar or a
  pedestrian disc (the authors' env instead thresholds the scan at 0.22 m; overlap is the exact
  version of that test for a 0.2 m robot and is independent of the lidar's field of view).

The kernels are compiled once and cached on disk (``cache=True``). Numba checks a cached
kernel's own source file only: after editing ``crowd.py`` or ``lidar.py`` in place, delete
``msviper_gym/envs/indoor/__pycache__/*.nb[ic]`` so that the kernels here, which call them,
are rebuilt (an installed release is unaffected).
"""

from __future__ import annotations

import math
from collections.abc import Mapping, Sequence
from dataclasses import dataclass, field
from typing import Any

import numpy as np
from numba import njit
from numpy.typing import NDArray

from msviper_gym.envs.indoor.crowd import step_crowd
from msviper_gym.envs.indoor.lidar import cast_scan

__all__ = [
    "WorldBatch",
    "WorldLayout",
    "box_segments",
    "room_segments",
    "segment",
    "sense_worlds",
    "step_worlds",
]

_PI = math.pi
_TWO_PI = 2.0 * math.pi


# ---------------------------------------------------------------------------------------------
# Geometry builders (rows of the segment table: ax, ay, bx, by, nx, ny).


def segment(a: tuple[float, float], b: tuple[float, float]) -> NDArray[np.float64]:
    """A two-sided segment (a thin wall) from ``a`` to ``b``, shape ``(1, 6)``."""
    return np.array([[a[0], a[1], b[0], b[1], 0.0, 0.0]], dtype=np.float64)


def _polygon(points: NDArray[np.float64], outward: bool) -> NDArray[np.float64]:
    """One-sided segments of a counter-clockwise polygon, normals out of (or into) it."""
    a = points
    b = np.roll(points, -1, axis=0)
    e = b - a
    length = np.hypot(e[:, 0], e[:, 1])[:, None]
    normal = np.stack([e[:, 1], -e[:, 0]], axis=1) / length  # right of a->b: outward for CCW
    if not outward:
        normal = -normal
    return np.concatenate([a, b, normal], axis=1)


def box_segments(
    center: tuple[float, float], size: tuple[float, float], angle: float = 0.0
) -> NDArray[np.float64]:
    """The 4 one-sided faces of a ``size = (w, h)`` box rotated by ``angle``, shape ``(4, 6)``."""
    w, h = size[0] / 2.0, size[1] / 2.0
    corners = np.array([[-w, -h], [w, -h], [w, h], [-w, h]], dtype=np.float64)
    c, s = math.cos(angle), math.sin(angle)
    rot = np.array([[c, -s], [s, c]])
    return _polygon(corners @ rot.T + np.asarray(center, dtype=np.float64), outward=True)


def room_segments(width: float, height: float) -> NDArray[np.float64]:
    """The 4 walls of the room ``[0, width] × [0, height]``, normals pointing inside."""
    corners = np.array([[0.0, 0.0], [width, 0.0], [width, height], [0.0, height]])
    return _polygon(corners, outward=False)


@dataclass
class WorldLayout:
    """One world: static geometry, pedestrians, the robot's pose and the goal.

    Attributes
    ----------
    room:
        ``(width, height)`` of the walled room ``[0, width] × [0, height]`` (for rendering; the
        walls themselves are rows of ``segments``).
    segments:
        ``(S, 6)`` rows ``(ax, ay, bx, by, nx, ny)``; ``(nx, ny)`` is the outward normal of a
        one-sided segment or ``(0, 0)``.
    circles:
        ``(C, 3)`` pillars ``(x, y, radius)``.
    ped_pos, ped_vel:
        ``(P, 2)`` pedestrian positions and velocities.
    ped_radius, ped_speed:
        ``(P,)`` radii and preferred speeds (0 = standing).
    ped_waypoints:
        ``(P, K, 2)`` waypoints, padded; a standing pedestrian's spot is its waypoint 0.
    ped_n_waypoints, ped_wp_index:
        ``(P,)`` number of valid waypoints and the one currently headed for.
    robot:
        ``(3,)`` pose ``(x, y, heading)``.
    goal:
        ``(2,)`` goal position.
    """

    room: tuple[float, float]
    segments: NDArray[np.float64]
    circles: NDArray[np.float64]
    ped_pos: NDArray[np.float64]
    ped_vel: NDArray[np.float64]
    ped_radius: NDArray[np.float64]
    ped_speed: NDArray[np.float64]
    ped_waypoints: NDArray[np.float64]
    ped_n_waypoints: NDArray[np.int64]
    ped_wp_index: NDArray[np.int64]
    robot: NDArray[np.float64]
    goal: NDArray[np.float64]
    meta: dict = field(default_factory=dict)

    @property
    def n_pedestrians(self) -> int:
        """Number of pedestrians."""
        return int(self.ped_pos.shape[0])

    @classmethod
    def build(
        cls,
        *,
        room: tuple[float, float],
        robot: tuple[float, float, float],
        goal: tuple[float, float],
        walls: bool = True,
        segments: Sequence[tuple[tuple[float, float], tuple[float, float]]] = (),
        boxes: Sequence[tuple[tuple[float, float], tuple[float, float], float]] = (),
        pillars: Sequence[tuple[float, float, float]] = (),
        pedestrians: Sequence[Mapping[str, Any]] = (),
    ) -> WorldLayout:
        """Build a world by hand.

        ``segments`` are two-sided ``(a, b)`` walls, ``boxes`` are ``(center, size, angle)``,
        ``pillars`` are ``(x, y, radius)``. Each pedestrian is a dict with ``pos``, ``radius``
        (0.25), ``speed`` (0 = standing), ``waypoints`` (default: its position) and ``vel``
        (default 0).
        """
        parts = [room_segments(*room)] if walls else []
        parts += [segment(a, b) for a, b in segments]
        parts += [box_segments(c, s, ang) for c, s, ang in boxes]
        segs = np.concatenate(parts) if parts else np.zeros((0, 6))
        circles = np.asarray(pillars, dtype=np.float64).reshape(-1, 3)
        n = len(pedestrians)
        k = max([len(p.get("waypoints", [p["pos"]])) for p in pedestrians], default=1)
        wps = np.zeros((n, k, 2))
        n_wp = np.ones(n, dtype=np.int64)
        for i, p in enumerate(pedestrians):
            route = np.asarray(p.get("waypoints", [p["pos"]]), dtype=np.float64).reshape(-1, 2)
            wps[i, : len(route)] = route
            n_wp[i] = len(route)
        return cls(
            room=(float(room[0]), float(room[1])),
            segments=segs,
            circles=circles,
            ped_pos=np.array([p["pos"] for p in pedestrians], dtype=np.float64).reshape(n, 2),
            ped_vel=np.array([p.get("vel", (0.0, 0.0)) for p in pedestrians], dtype=np.float64).reshape(n, 2),
            ped_radius=np.array([p.get("radius", 0.25) for p in pedestrians], dtype=np.float64),
            ped_speed=np.array([p.get("speed", 0.0) for p in pedestrians], dtype=np.float64),
            ped_waypoints=wps,
            ped_n_waypoints=n_wp,
            ped_wp_index=np.zeros(n, dtype=np.int64),
            robot=np.asarray(robot, dtype=np.float64),
            goal=np.asarray(goal, dtype=np.float64),
        )


# ---------------------------------------------------------------------------------------------
# Kernels.


@njit(cache=True)
def _sense_one(
    b: int, pose: NDArray[np.float64], robot_params: NDArray[np.float64],
    goal: NDArray[np.float64], segs: NDArray[np.float64], n_segs: NDArray[np.int64],
    circles: NDArray[np.float64], n_circles: NDArray[np.int64], ped_pos: NDArray[np.float64],
    ped_radius: NDArray[np.float64], n_peds: NDArray[np.int64], beam_cos: NDArray[np.float64],
    beam_sin: NDArray[np.float64], lidar_params: NDArray[np.float64], scan: NDArray[np.float64],
    collided: NDArray[np.bool_], min_ped: NDArray[np.float64], goal_polar: NDArray[np.float64],
) -> None:
    px = pose[b, 0]
    py = pose[b, 1]
    r = robot_params[0]
    hit = False
    far = r + 1e-9  # a segment whose bounding box is this far away cannot touch the disc
    # the bounding-box cull, branch-free (the kept indices, in order), then the exact test
    n_s = n_segs[b]
    near = np.empty(n_s, dtype=np.int64)
    m = 0
    for k in range(n_s):
        out = ((px < min(segs[b, k, 0], segs[b, k, 2]) - far)
               | (px > max(segs[b, k, 0], segs[b, k, 2]) + far)
               | (py < min(segs[b, k, 1], segs[b, k, 3]) - far)
               | (py > max(segs[b, k, 1], segs[b, k, 3]) + far))
        near[m] = k
        m += not out
    for j in range(m):
        k = near[j]
        ax = segs[b, k, 0]
        ay = segs[b, k, 1]
        bx = segs[b, k, 2]
        by = segs[b, k, 3]
        sx = bx - ax
        sy = by - ay
        len2 = sx * sx + sy * sy
        f = 0.0
        if len2 > 0.0:
            f = ((px - ax) * sx + (py - ay) * sy) / len2
            f = min(1.0, max(0.0, f))
        dx = px - (ax + f * sx)
        dy = py - (ay + f * sy)
        if dx * dx + dy * dy < r * r:
            hit = True
    for k in range(n_circles[b]):
        dx = px - circles[b, k, 0]
        dy = py - circles[b, k, 1]
        rr = r + circles[b, k, 2]
        if dx * dx + dy * dy < rr * rr:
            hit = True
    closest = math.inf
    for k in range(n_peds[b]):
        dx = px - ped_pos[b, k, 0]
        dy = py - ped_pos[b, k, 1]
        gap = math.sqrt(dx * dx + dy * dy) - r - ped_radius[b, k]
        if gap < closest:
            closest = gap
    if closest < 0.0:
        hit = True
    collided[b] = hit
    min_ped[b] = closest
    gx = goal[b, 0] - px
    gy = goal[b, 1] - py
    goal_polar[b, 0] = math.sqrt(gx * gx + gy * gy)
    angle = math.atan2(gy, gx) - pose[b, 2]
    if angle > _PI:
        angle -= _TWO_PI
    elif angle < -_PI:
        angle += _TWO_PI
    goal_polar[b, 1] = angle
    cast_scan(pose[b], segs[b], n_segs[b], circles[b], n_circles[b], ped_pos[b], ped_radius[b],
              n_peds[b], beam_cos, beam_sin, lidar_params, scan[b])


@njit(cache=True)
def sense_worlds(
    mask: NDArray[np.bool_], pose: NDArray[np.float64], robot_params: NDArray[np.float64],
    goal: NDArray[np.float64], segs: NDArray[np.float64], n_segs: NDArray[np.int64],
    circles: NDArray[np.float64], n_circles: NDArray[np.int64], ped_pos: NDArray[np.float64],
    ped_radius: NDArray[np.float64], n_peds: NDArray[np.int64], beam_cos: NDArray[np.float64],
    beam_sin: NDArray[np.float64], lidar_params: NDArray[np.float64], scan: NDArray[np.float64],
    collided: NDArray[np.bool_], min_ped: NDArray[np.float64], goal_polar: NDArray[np.float64],
) -> None:
    """Scan, collision flag, nearest-pedestrian gap and goal (distance, angle) of ``mask`` rows."""
    for b in range(pose.shape[0]):
        if mask[b]:
            _sense_one(b, pose, robot_params, goal, segs, n_segs, circles, n_circles, ped_pos,
                       ped_radius, n_peds, beam_cos, beam_sin, lidar_params, scan, collided,
                       min_ped, goal_polar)


@njit(cache=True)
def step_worlds(
    mask: NDArray[np.bool_], command: NDArray[np.float64], pose: NDArray[np.float64],
    velocity: NDArray[np.float64], robot_params: NDArray[np.float64],
    goal: NDArray[np.float64], segs: NDArray[np.float64], n_segs: NDArray[np.int64],
    circles: NDArray[np.float64], n_circles: NDArray[np.int64], ped_pos: NDArray[np.float64],
    ped_vel: NDArray[np.float64], ped_radius: NDArray[np.float64],
    ped_speed: NDArray[np.float64], ped_wp: NDArray[np.float64],
    ped_n_wp: NDArray[np.int64], ped_wp_index: NDArray[np.int64], n_peds: NDArray[np.int64],
    crowd_params: NDArray[np.float64], beam_cos: NDArray[np.float64],
    beam_sin: NDArray[np.float64], lidar_params: NDArray[np.float64], scan: NDArray[np.float64],
    collided: NDArray[np.bool_], min_ped: NDArray[np.float64], goal_polar: NDArray[np.float64],
    acc: NDArray[np.float64],
) -> None:
    """Advance the ``mask`` rows by one step of ``dt`` and sense the new state.

    Order within a step: pedestrians react to the state at ``t`` (including the robot) and
    move; the robot executes ``command[b] = (v, ω)`` (after the acceleration limits) along an
    exact arc; then collisions, the goal and the scan are evaluated at ``t + dt``.
    """
    radius = robot_params[0]
    dt = robot_params[1]
    dv_max = robot_params[2] * dt
    dw_max = robot_params[3] * dt
    for b in range(pose.shape[0]):
        if not mask[b]:
            continue
        step_crowd(ped_pos[b], ped_vel[b], ped_radius[b], ped_speed[b], ped_wp[b], ped_n_wp[b],
                   ped_wp_index[b], n_peds[b], segs[b], n_segs[b], circles[b], n_circles[b],
                   pose[b, 0], pose[b, 1], radius, crowd_params, dt, acc)
        v = velocity[b, 0]
        w = velocity[b, 1]
        dv = command[b, 0] - v
        dw = command[b, 1] - w
        v = command[b, 0] if abs(dv) <= dv_max else v + math.copysign(dv_max, dv)
        w = command[b, 1] if abs(dw) <= dw_max else w + math.copysign(dw_max, dw)
        velocity[b, 0] = v
        velocity[b, 1] = w
        th = pose[b, 2]
        if abs(w) > 1e-9:
            turn = th + w * dt
            rho = v / w
            pose[b, 0] += rho * (math.sin(turn) - math.sin(th))
            pose[b, 1] -= rho * (math.cos(turn) - math.cos(th))
        else:
            turn = th
            pose[b, 0] += v * math.cos(th) * dt
            pose[b, 1] += v * math.sin(th) * dt
        if turn >= _PI:
            turn -= _TWO_PI
        elif turn < -_PI:
            turn += _TWO_PI
        pose[b, 2] = turn
        _sense_one(b, pose, robot_params, goal, segs, n_segs, circles, n_circles, ped_pos,
                   ped_radius, n_peds, beam_cos, beam_sin, lidar_params, scan, collided,
                   min_ped, goal_polar)


# ---------------------------------------------------------------------------------------------
# The batch container.


class WorldBatch:
    """``N`` worlds in padded struct-of-arrays form, advanced together by :func:`step_worlds`.

    Capacities (segments, circles, pedestrians, waypoints per pedestrian) grow on demand when
    a larger layout is loaded. ``scan``, ``collided``, ``min_ped`` (nearest pedestrian surface
    gap, ``inf`` with none) and ``goal_polar`` (distance, angle in the robot frame) hold the
    latest sensing of each world.
    """

    def __init__(
        self,
        num_worlds: int,
        n_beams: int,
        capacity: tuple[int, int, int] = (4, 0, 0),
        max_waypoints: int = 4,
    ) -> None:
        n = int(num_worlds)
        self.num_worlds = n
        s, c, p = (max(1, int(x)) for x in capacity)
        k = max(1, int(max_waypoints))
        self.pose = np.zeros((n, 3))
        self.velocity = np.zeros((n, 2))
        self.goal = np.zeros((n, 2))
        self.room = np.zeros((n, 2))
        self.segments = np.zeros((n, s, 6))
        self.n_segments = np.zeros(n, dtype=np.int64)
        self.circles = np.zeros((n, c, 3))
        self.n_circles = np.zeros(n, dtype=np.int64)
        self.ped_pos = np.zeros((n, p, 2))
        self.ped_vel = np.zeros((n, p, 2))
        self.ped_radius = np.zeros((n, p))
        self.ped_speed = np.zeros((n, p))
        self.ped_waypoints = np.zeros((n, p, k, 2))
        self.ped_n_waypoints = np.ones((n, p), dtype=np.int64)
        self.ped_wp_index = np.zeros((n, p), dtype=np.int64)
        self.n_peds = np.zeros(n, dtype=np.int64)
        self.acc = np.zeros((p, 5))  # crowd kernel scratch
        self.scan = np.zeros((n, n_beams))
        self.collided = np.zeros(n, dtype=np.bool_)
        self.min_ped = np.full(n, np.inf)
        self.goal_polar = np.zeros((n, 2))

    @property
    def capacity(self) -> tuple[int, int, int, int]:
        """(segments, circles, pedestrians, waypoints per pedestrian) the arrays can hold."""
        return (self.segments.shape[1], self.circles.shape[1], self.ped_pos.shape[1],
                self.ped_waypoints.shape[2])

    def _grow(self, s: int, c: int, p: int, k: int) -> None:
        def pad(arr: NDArray, axis: int, size: int, fill: float = 0.0) -> NDArray:
            if arr.shape[axis] >= size:
                return arr
            shape = list(arr.shape)
            shape[axis] = size - arr.shape[axis]
            return np.concatenate([arr, np.full(shape, fill, dtype=arr.dtype)], axis=axis)

        self.segments = pad(self.segments, 1, s)
        self.circles = pad(self.circles, 1, c)
        for name in ("ped_pos", "ped_vel", "ped_radius", "ped_speed", "ped_wp_index"):
            setattr(self, name, pad(getattr(self, name), 1, p))
        self.ped_n_waypoints = pad(self.ped_n_waypoints, 1, p, 1)
        self.ped_waypoints = pad(pad(self.ped_waypoints, 1, p), 2, k)
        self.acc = pad(self.acc, 0, p)

    def load(self, i: int, layout: WorldLayout) -> None:
        """Write ``layout`` into world ``i`` (growing the capacities when it does not fit)."""
        s = layout.segments.shape[0]
        c = layout.circles.shape[0]
        p = layout.ped_pos.shape[0]
        k = layout.ped_waypoints.shape[1]
        cap = self.capacity
        if s > cap[0] or c > cap[1] or p > cap[2] or k > cap[3]:
            self._grow(max(s, cap[0]), max(c, cap[1]), max(p, cap[2]), max(k, cap[3]))
        self.pose[i] = layout.robot
        self.velocity[i] = 0.0
        self.goal[i] = layout.goal
        self.room[i] = layout.room
        self.segments[i, :s] = layout.segments
        self.n_segments[i] = s
        self.circles[i, :c] = layout.circles
        self.n_circles[i] = c
        self.ped_pos[i, :p] = layout.ped_pos
        self.ped_vel[i, :p] = layout.ped_vel
        self.ped_radius[i, :p] = layout.ped_radius
        self.ped_speed[i, :p] = layout.ped_speed
        self.ped_waypoints[i, :p] = 0.0
        self.ped_waypoints[i, :p, :k] = layout.ped_waypoints
        self.ped_n_waypoints[i, :p] = layout.ped_n_waypoints
        self.ped_wp_index[i, :p] = layout.ped_wp_index
        self.n_peds[i] = p

    def layout(self, i: int) -> WorldLayout:
        """A copy of world ``i`` as a :class:`WorldLayout` (its current state)."""
        s, c, p = int(self.n_segments[i]), int(self.n_circles[i]), int(self.n_peds[i])
        return WorldLayout(
            room=(float(self.room[i, 0]), float(self.room[i, 1])),
            segments=self.segments[i, :s].copy(),
            circles=self.circles[i, :c].copy(),
            ped_pos=self.ped_pos[i, :p].copy(),
            ped_vel=self.ped_vel[i, :p].copy(),
            ped_radius=self.ped_radius[i, :p].copy(),
            ped_speed=self.ped_speed[i, :p].copy(),
            ped_waypoints=self.ped_waypoints[i, :p].copy(),
            ped_n_waypoints=self.ped_n_waypoints[i, :p].copy(),
            ped_wp_index=self.ped_wp_index[i, :p].copy(),
            robot=self.pose[i].copy(),
            goal=self.goal[i].copy(),
        )

    def sense(self, mask: NDArray[np.bool_], robot_params: NDArray[np.float64],
              beam_cos: NDArray[np.float64], beam_sin: NDArray[np.float64],
              lidar_params: NDArray[np.float64]) -> None:
        """Re-sense the ``mask`` worlds without moving anything (after loading a layout)."""
        sense_worlds(mask, self.pose, robot_params, self.goal, self.segments, self.n_segments,
                     self.circles, self.n_circles, self.ped_pos, self.ped_radius, self.n_peds,
                     beam_cos, beam_sin, lidar_params, self.scan, self.collided, self.min_ped,
                     self.goal_polar)

    def step(self, mask: NDArray[np.bool_], command: NDArray[np.float64],
             robot_params: NDArray[np.float64], crowd_params: NDArray[np.float64],
             beam_cos: NDArray[np.float64], beam_sin: NDArray[np.float64],
             lidar_params: NDArray[np.float64]) -> None:
        """Advance the ``mask`` worlds by one step with ``command`` = ``(N, 2)`` (v, ω)."""
        step_worlds(mask, command, self.pose, self.velocity, robot_params, self.goal,
                    self.segments, self.n_segments, self.circles, self.n_circles, self.ped_pos,
                    self.ped_vel, self.ped_radius, self.ped_speed, self.ped_waypoints,
                    self.ped_n_waypoints, self.ped_wp_index, self.n_peds, crowd_params,
                    beam_cos, beam_sin, lidar_params, self.scan, self.collided, self.min_ped,
                    self.goal_polar, self.acc)
