"""numba kernels behind the occupancy grid and the navigation feature stack.

Every public entry point of :mod:`msviper_gym.wrappers` that turns scans into grid cells, or
goals into polar features, ends in one of the functions here, so the single-env wrappers and the
batched :class:`~msviper_gym.wrappers.stack.FeatureStack` run the same compiled code and cannot
drift apart.

Grid kernel (see :mod:`msviper_gym.wrappers.grid` for the conventions it implements): beams are
grouped by sector into contiguous index ranges ``starts[s]:starts[s + 1]`` (beams are sorted by
angle, sectors are contiguous angle ranges). For each beam ``c`` counts the lower ring edges at or
below the reading, so ``c = k + 1`` means ring ``k`` and ``c = 0`` means "closer than the first
edge"; the beam contributes the bit ``1 << c`` when its reading is below ``upper`` (the last ring
edge or the lidar's max range, whichever is smaller). The bits of a sector are OR-ed together and
unpacked into the ``n_rings`` cells of that sector. NaN readings compare false everywhere and so
never light a cell. The passes over beams are written as separate simple loops because LLVM
vectorises those; a fused loop with a data-dependent inner trip count runs about three times
slower.
"""

from __future__ import annotations

import math

import numba as nb
import numpy as np

_PI = math.pi
_TWO_PI = 2.0 * math.pi
# float32(π) is slightly above π; an env that stores ±π in float32 gives ±_PI32, which must
# count as "already in range" rather than wrap to the other side.
_PI32 = float(np.float32(math.pi))


@nb.njit(cache=True, nogil=True, inline="always")
def grid_row(row, starts, lower, upper, clamp, cnt, bits, out_row):  # pragma: no cover - jitted
    """Write the ``n_rings * n_sectors`` cells (ring-major) of one scan into ``out_row``."""
    n = row.shape[0]
    n_sectors = starts.shape[0] - 1
    n_rings = lower.shape[0]
    l0 = lower[0]
    for i in range(n):
        cnt[i] = np.int32(row[i] >= l0)
    for j in range(1, n_rings):
        lj = lower[j]
        for i in range(n):
            cnt[i] += np.int32(row[i] >= lj)
    for i in range(n):
        bits[i] = np.int32(row[i] < upper) << cnt[i]
    for s in range(n_sectors):
        m = np.int32(0)
        for i in range(starts[s], starts[s + 1]):
            m |= bits[i]
        if clamp:
            m |= (m & 1) << 1
        for k in range(n_rings):
            out_row[k * n_sectors + s] = (m >> (k + 1)) & 1


@nb.njit(cache=True, nogil=True)
def grid_rows(scans, starts, lower, upper, clamp, out):  # pragma: no cover - jitted
    """Grid every row of ``scans`` (``(B, n_beams)``) into ``out`` (``(B, n_cells)``)."""
    n = scans.shape[1]
    cnt = np.empty(n, np.int32)
    bits = np.empty(n, np.int32)
    for b in range(scans.shape[0]):
        grid_row(scans[b], starts, lower, upper, clamp, cnt, bits, out[b])


@nb.njit(cache=True, nogil=True, inline="always")
def wrap_angle(a):  # pragma: no cover - jitted
    """Return ``a`` when it lies in [-π, π] (float32's π included), else wrapped into [-π, π)."""
    if -_PI32 <= a <= _PI32:
        return a
    return (a + _PI) % _TWO_PI - _PI


@nb.njit(cache=True, nogil=True, inline="always")
def goal_polar(g0, g1, cartesian, max_distance):  # pragma: no cover - jitted
    """(distance, angle) of a goal given as polar ``(d, θ)`` or Cartesian ``(dx, dy)``.

    The distance is clipped into ``[0, max_distance]`` and the angle wrapped into [-π, π].
    """
    if cartesian:
        d = math.hypot(g0, g1)
        a = math.atan2(g1, g0)
    else:
        d = g0
        a = wrap_angle(g1)
    if d > max_distance:
        d = max_distance
    elif d < 0.0:
        d = 0.0
    return d, a


@nb.njit(cache=True, nogil=True)
def goal_rows(goals, cartesian, max_distance, out):  # pragma: no cover - jitted
    """Polar goal features of every row of ``goals`` (``(B, 2)``) into ``out`` (``(B, 2)``)."""
    for b in range(goals.shape[0]):
        d, a = goal_polar(np.float64(goals[b, 0]), np.float64(goals[b, 1]), cartesian, max_distance)
        out[b, 0] = d
        out[b, 1] = a


@nb.njit(cache=True, nogil=True)
def stack_update(
    rows,
    reset,
    scans,
    goals,
    prev,
    obs,
    starts,
    lower,
    upper,
    clamp,
    history,
    cartesian,
    max_distance,
):  # pragma: no cover - jitted
    """Advance (or reset) the feature rows ``rows`` of ``obs`` with one new sample each.

    ``obs`` rows are ``[grid lag 0 | lag 1 | ... | lag history-1 | goal d | goal θ | prev]``.
    Row ``rows[i]`` takes ``scans[i]``, ``goals[i]``, ``prev[i]``; where ``reset[i]`` every lag is
    set to the new grid, otherwise the lags shift by one (lag ``l`` takes lag ``l - 1``).
    """
    n = scans.shape[1]
    n_cells = lower.shape[0] * (starts.shape[0] - 1)
    goal_col = history * n_cells
    n_old = (history - 1) * n_cells
    old = np.empty(n_old, obs.dtype)
    cnt = np.empty(n, np.int32)
    bits = np.empty(n, np.int32)
    for i in range(rows.shape[0]):
        r = rows[i]
        o = obs[r]
        if not reset[i]:
            # lags 0..history-2 move to 1..history-1, through a scratch buffer: a copy within
            # one array does not vectorise (LLVM cannot rule out the overlap).
            for c in range(n_old):
                old[c] = o[c]
            for c in range(n_old):
                o[n_cells + c] = old[c]
        grid_row(scans[i], starts, lower, upper, clamp, cnt, bits, o[:n_cells])
        if reset[i]:
            for lag in range(1, history):
                for c in range(n_cells):
                    o[lag * n_cells + c] = o[c]
        d, a = goal_polar(np.float64(goals[i, 0]), np.float64(goals[i, 1]), cartesian, max_distance)
        o[goal_col] = d
        o[goal_col + 1] = a
        o[goal_col + 2] = prev[i]
