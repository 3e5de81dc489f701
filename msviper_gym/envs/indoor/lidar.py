"""Exact 2-D lidar ray casting against segments and circles (numba kernels).

A scan is cast from the robot centre. Beam ``i`` points at ``angles[i]`` in the robot frame
(:class:`~msviper_gym.sensors.LidarSpec`: beam 0 rightmost, counter-clockwise order). Each beam
reads the distance to the nearest intersection with a segment (wall, box face) or a circle
(pillar, pedestrian), or ``max_range`` when it hits nothing closer.

Intersections are computed in closed form (ray-segment by two cross products, ray-circle by
the quadratic), never by marching. For speed each object is first culled by range (nearest
point beyond ``max_range``), by facing (a one-sided segment, such as a box face, seen from
behind is hidden by the box's front faces), and then tested only against the beams inside the
angle it subtends, so the cost grows with the beams that can hit something rather than with
``beams × objects``. Segment rows are ``(ax, ay, bx, by, nx, ny)``: endpoints plus the outward
normal of a one-sided segment, or ``(0, 0)`` for a two-sided one; a one-sided segment is
invisible from behind (the sensor never looks out of a box from inside it). Circle rows are
``(cx, cy, radius)``; a sensor inside a circle reads 0 on every beam. Both cases are collision
states, which end the episode.
"""

from __future__ import annotations

import math

import numpy as np
from numba import njit
from numpy.typing import NDArray

from msviper_gym.sensors import LidarSpec

__all__ = ["beam_tables", "cast_ray", "cast_scan", "cast_scans"]

_TWO_PI = 2.0 * math.pi


def beam_tables(spec: LidarSpec) -> tuple[NDArray[np.float64], NDArray[np.float64], NDArray[np.float64]]:
    """Return ``(cos, sin, params)`` of the beam angles and ``[fov_low, step, max_range]``."""
    angles = spec.angles
    step = (spec.fov[1] - spec.fov[0]) / (spec.n_beams - 1) if spec.n_beams > 1 else 0.0
    params = np.array([spec.fov[0], step, spec.max_range], dtype=np.float64)
    return np.cos(angles), np.sin(angles), params


@njit(cache=True, inline="always")
def _index_range(lo: float, hi: float, fov_lo: float, step: float, n: int) -> tuple[int, int]:
    """Beams whose angle may lie in ``[lo, hi]`` (one beam of padding each side)."""
    if step == 0.0:
        return 0, n - 1
    if hi < fov_lo - step or lo > fov_lo + step * n:  # outside the field of view: no beams
        return 1, 0
    i0 = math.ceil((lo - fov_lo) / step) - 1
    i1 = math.floor((hi - fov_lo) / step) + 1
    if i0 < 0:
        i0 = 0
    if i1 > n - 1:
        i1 = n - 1
    return i0, i1


@njit(cache=True, error_model="numpy")
def _segment_beams(
    i0: int, i1: int, ax: float, ay: float, ex: float, ey: float,
    bc: NDArray[np.float64], bs: NDArray[np.float64], out: NDArray[np.float64],
) -> None:
    num_t = ax * ey - ay * ex
    # Views from 0 and a branch-free body let LLVM vectorise the loop (about 2x); den == 0
    # gives inf/nan, which never counts as a hit.
    cos = bc[i0 : i1 + 1]
    sin = bs[i0 : i1 + 1]
    dst = out[i0 : i1 + 1]
    for i in range(dst.shape[0]):
        c = cos[i]
        s = sin[i]
        den = c * ey - s * ex
        t = num_t / den
        u = (ax * s - ay * c) / den
        old = dst[i]
        hit = (t >= 0.0) & (u >= 0.0) & (u <= 1.0) & (t < old)
        dst[i] = t if hit else old


@njit(cache=True, error_model="numpy")
def _circle_beams(
    i0: int, i1: int, cx: float, cy: float, r2: float, d2: float,
    bc: NDArray[np.float64], bs: NDArray[np.float64], out: NDArray[np.float64],
) -> None:
    cos = bc[i0 : i1 + 1]
    sin = bs[i0 : i1 + 1]
    dst = out[i0 : i1 + 1]
    for i in range(dst.shape[0]):  # vectorised like _segment_beams; sqrt(< 0) = nan never hits
        proj = cx * cos[i] + cy * sin[i]
        disc = r2 - (d2 - proj * proj)
        t = proj - math.sqrt(disc)
        t = t if t > 0.0 else 0.0
        old = dst[i]
        hit = (disc >= 0.0) & (proj > 0.0) & (t < old)
        dst[i] = t if hit else old


# The helpers below take and return scalars only. A numba call that passes arrays increments
# and decrements each array's reference count (an atomic operation) around the call; called
# once per object per scan, that bookkeeping cost more than the geometry. The per-beam loops
# (_segment_beams, _circle_beams) are called only for objects in range.


@njit(cache=True, inline="always")
def _circle_frame(
    px: float, py: float, cos_t: float, sin_t: float, wx: float, wy: float, r: float,
    max_range: float,
) -> tuple[int, float, float, float, float]:
    """A circle in the sensor frame: ``(code, cx, cy, d2, d)``.

    ``code`` is 0 when the circle is out of range, 1 when the sensor is inside it (every beam
    reads 0), 2 when beams may hit it.
    """
    dx = wx - px
    dy = wy - py
    cx = cos_t * dx + sin_t * dy
    cy = -sin_t * dx + cos_t * dy
    d2 = cx * cx + cy * cy
    d = math.sqrt(d2)
    code = 0 if d - r >= max_range else (1 if d <= r else 2)
    return code, cx, cy, d2, d


@njit(cache=True, inline="always")
def _segment_frame(
    px: float, py: float, cos_t: float, sin_t: float, sx0: float, sy0: float, sx1: float,
    sy1: float, nx: float, ny: float, max_range: float,
) -> tuple[bool, float, float, float, float, float, float, float]:
    """A segment row in the sensor frame: ``(visible, ax, ay, bx, by, ex, ey, dmin)``.

    ``(ax, ay)``, ``(bx, by)`` are its endpoints, ``(ex, ey)`` the vector between them and
    ``dmin`` its distance; ``visible`` is False for a one-sided segment seen from behind or
    one wholly beyond ``max_range``.
    """
    wax = sx0 - px
    way = sy0 - py
    if (nx != 0.0 or ny != 0.0) and nx * wax + ny * way >= 0.0:
        return False, 0.0, 0.0, 0.0, 0.0, 0.0, 0.0, 0.0  # a one-sided segment seen from behind
    wbx = sx1 - px
    wby = sy1 - py
    ax = cos_t * wax + sin_t * way
    ay = -sin_t * wax + cos_t * way
    bx = cos_t * wbx + sin_t * wby
    by = -sin_t * wbx + cos_t * wby
    ex = bx - ax
    ey = by - ay
    # nearest point of the segment to the sensor
    len2 = ex * ex + ey * ey
    f = 0.0
    if len2 > 0.0:
        f = -(ax * ex + ay * ey) / len2
        f = min(1.0, max(0.0, f))
    qx = ax + f * ex
    qy = ay + f * ey
    dmin = math.sqrt(qx * qx + qy * qy)
    return not dmin >= max_range, ax, ay, bx, by, ex, ey, dmin


@njit(cache=True, inline="always")
def _bearings(ax: float, ay: float, bx: float, by: float, dmin: float) -> tuple[float, float]:
    """The bearings ``[lo, hi]`` a segment from ``a`` to ``b`` at distance ``dmin`` subtends."""
    if dmin <= 1e-12:
        return -math.pi, math.pi
    pa = math.atan2(ay, ax)
    delta = math.atan2(by, bx) - pa
    if delta > math.pi:
        delta -= _TWO_PI
    elif delta < -math.pi:
        delta += _TWO_PI
    return pa + min(0.0, delta), pa + max(0.0, delta)


@njit(cache=True)
def cast_scan(
    pose: NDArray[np.float64],
    segments: NDArray[np.float64], n_segments: int,
    circles: NDArray[np.float64], n_circles: int,
    ped_pos: NDArray[np.float64], ped_radius: NDArray[np.float64], n_peds: int,
    beam_cos: NDArray[np.float64], beam_sin: NDArray[np.float64], params: NDArray[np.float64],
    out: NDArray[np.float64],
) -> None:
    """Cast one scan from ``pose = (x, y, heading)`` into ``out`` (shape ``(n_beams,)``)."""
    fov_lo = params[0]
    step = params[1]
    max_range = params[2]
    px = pose[0]
    py = pose[1]
    cos_t = math.cos(pose[2])
    sin_t = math.sin(pose[2])
    for i in range(out.shape[0]):
        out[i] = max_range
    # A segment whose bounding box lies farther than max_range (plus a margin far above
    # rounding) along x or y cannot be hit; skipping it here saves the call, and the result is
    # the same as _segment_frame's own range cull. Large worlds have many such segments. The
    # cull is branch-free (the kept indices, in order), which is several times faster than a
    # branch per segment that the CPU cannot predict.
    reach = max_range + 1e-6
    near = np.empty(n_segments, dtype=np.int64)
    m = 0
    for k in range(n_segments):
        far = ((min(segments[k, 0], segments[k, 2]) - px > reach)
               | (px - max(segments[k, 0], segments[k, 2]) > reach)
               | (min(segments[k, 1], segments[k, 3]) - py > reach)
               | (py - max(segments[k, 1], segments[k, 3]) > reach))
        near[m] = k
        m += not far
    n = out.shape[0]
    for j in range(m):
        k = near[j]
        visible, ax, ay, bx, by, ex, ey, dmin = _segment_frame(
            px, py, cos_t, sin_t, segments[k, 0], segments[k, 1], segments[k, 2],
            segments[k, 3], segments[k, 4], segments[k, 5], max_range)
        if visible:
            lo, hi = _bearings(ax, ay, bx, by, dmin)
            for w in range(-1, 2):
                i0, i1 = _index_range(lo + w * _TWO_PI, hi + w * _TWO_PI, fov_lo, step, n)
                if i0 <= i1:
                    _segment_beams(i0, i1, ax, ay, ex, ey, beam_cos, beam_sin, out)
    for k in range(n_circles + n_peds):
        if k < n_circles:
            wx, wy, r = circles[k, 0], circles[k, 1], circles[k, 2]
        else:
            wx, wy, r = ped_pos[k - n_circles, 0], ped_pos[k - n_circles, 1], ped_radius[k - n_circles]
        code, cx, cy, d2, d = _circle_frame(px, py, cos_t, sin_t, wx, wy, r, max_range)
        if code == 1:  # the sensor is inside the circle: every beam reads 0
            for i in range(n):
                out[i] = 0.0
        elif code == 2:
            r2 = r * r
            phi = math.atan2(cy, cx)
            half = math.asin(r / d)
            for w in range(-1, 2):
                i0, i1 = _index_range(phi - half + w * _TWO_PI, phi + half + w * _TWO_PI, fov_lo,
                                      step, n)
                if i0 <= i1:
                    _circle_beams(i0, i1, cx, cy, r2, d2, beam_cos, beam_sin, out)


@njit(cache=True, error_model="numpy")
def cast_ray(
    x: float, y: float, heading: float, max_range: float,
    segments: NDArray[np.float64], n_segments: int,
    circles: NDArray[np.float64], n_circles: int,
    lo_x: float, lo_y: float, hi_x: float, hi_y: float,
) -> float:
    """Distance along one ray from ``(x, y)`` at ``heading``: :func:`cast_scan` for one beam.

    Only segments whose bounding box meets the box ``[lo_x, hi_x] × [lo_y, hi_y]`` are tested
    (pass a box around the ray's extent), and the circles (no pedestrians). The result is
    bit for bit the reading of a one-beam ``cast_scan`` of those segments and circles (beam
    angle 0, ``params = (0, 0, max_range)``): the same culls and the same arithmetic, without
    the bearing spans that a scan needs to pick its beams (one beam is always tested).
    """
    c = 1.0  # the one beam's cos and sin, as a one-beam scan's beam table holds them
    s = 0.0
    cos_t = math.cos(heading)
    sin_t = math.sin(heading)
    best = max_range
    reach = max_range + 1e-6
    for k in range(n_segments):
        sx0 = segments[k, 0]
        sy0 = segments[k, 1]
        sx1 = segments[k, 2]
        sy1 = segments[k, 3]
        if (max(sx0, sx1) < lo_x or min(sx0, sx1) > hi_x
                or max(sy0, sy1) < lo_y or min(sy0, sy1) > hi_y):
            continue
        if (min(sx0, sx1) - x > reach or x - max(sx0, sx1) > reach
                or min(sy0, sy1) - y > reach or y - max(sy0, sy1) > reach):
            continue
        visible, ax, ay, _, _, ex, ey, _ = _segment_frame(
            x, y, cos_t, sin_t, sx0, sy0, sx1, sy1, segments[k, 4], segments[k, 5], max_range)
        if not visible:
            continue
        num_t = ax * ey - ay * ex
        den = c * ey - s * ex
        t = num_t / den
        u = (ax * s - ay * c) / den
        if (t >= 0.0) & (u >= 0.0) & (u <= 1.0) & (t < best):
            best = t
    for k in range(n_circles):
        r = circles[k, 2]
        code, cx, cy, d2, _ = _circle_frame(x, y, cos_t, sin_t, circles[k, 0], circles[k, 1], r,
                                            max_range)
        if code == 1:
            best = 0.0
        elif code == 2:
            proj = cx * c + cy * s
            disc = r * r - (d2 - proj * proj)
            t = proj - math.sqrt(disc)
            t = t if t > 0.0 else 0.0
            if (disc >= 0.0) & (proj > 0.0) & (t < best):
                best = t
    return best


@njit(cache=True)
def cast_scans(
    mask: NDArray[np.bool_],
    pose: NDArray[np.float64],
    segments: NDArray[np.float64], n_segments: NDArray[np.int64],
    circles: NDArray[np.float64], n_circles: NDArray[np.int64],
    ped_pos: NDArray[np.float64], ped_radius: NDArray[np.float64], n_peds: NDArray[np.int64],
    beam_cos: NDArray[np.float64], beam_sin: NDArray[np.float64], params: NDArray[np.float64],
    out: NDArray[np.float64],
) -> None:
    """Batched :func:`cast_scan`: every array has a leading batch dimension; only ``mask`` rows."""
    for b in range(pose.shape[0]):
        if mask[b]:
            cast_scan(pose[b], segments[b], n_segments[b], circles[b], n_circles[b],
                      ped_pos[b], ped_radius[b], n_peds[b], beam_cos, beam_sin, params, out[b])
