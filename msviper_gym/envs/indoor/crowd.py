"""Pedestrian motion by a social-force model (numba kernel).

Each pedestrian ``i`` is a disc of radius ``r_i`` with position ``x_i`` and velocity ``v_i``.
Per unit mass its acceleration is (Helbing & Molnár 1995; exponential form of Helbing, Farkas
& Vicsek 2000)::

    a_i = (v0_i e_i - v_i) / tau                                   goal attraction
        + sum_j  w(phi_ij) A_p exp((r_i + r_j - d_ij) / B_p) n_ij  other pedestrians
        +        w(phi_iR) A_r exp((r_i + r_R - d_iR) / B_r) n_iR  the robot
        + sum_W           A_o exp((r_i - d_iW) / B_o)        n_iW  walls, boxes, pillars

where ``d`` are centre distances (to the nearest point of a wall), ``n`` unit vectors pointing
away from the other body, and ``w(phi) = lambda + (1 - lambda)(1 + cos phi) / 2`` weights an
interaction by where it comes from relative to the walking direction ``e_i`` (1 ahead,
``lambda`` behind). Interactions with surfaces farther than ``cutoff`` are ignored.

A *walking* pedestrian (preferred speed ``v0 > 0``) heads for its current waypoint and, within
``waypoint_radius`` of it, switches to the next one (looping). A *standing* pedestrian
(``v0 = 0``) holds its spot: it is drawn back to its waypoint with velocity
``hold_gain × offset`` (at most ``hold_speed``), steps aside for the robot and walkers, and
ignores other standing pedestrians (people standing together do not push each other apart).
Velocities are integrated by semi-implicit Euler and capped at ``max_speed_factor × v0``
(``× hold_speed`` when standing).

The constant vector ``params`` is :meth:`SocialForceConfig.as_array
<msviper_gym.envs.indoor.scenarios.SocialForceConfig.as_array>`.
"""

from __future__ import annotations

import math

import numpy as np
from numba import njit
from numpy.typing import NDArray

__all__ = ["step_crowd"]


@njit(cache=True, inline="always")
def _weight(lam: float, nx: float, ny: float, ex: float, ey: float) -> float:
    # n points from the other body to this one; the other body is ahead when -n . e = 1
    return lam + (1.0 - lam) * 0.5 * (1.0 - (nx * ex + ny * ey))


@njit(cache=True)
def step_crowd(
    pos: NDArray[np.float64],
    vel: NDArray[np.float64],
    radius: NDArray[np.float64],
    speed: NDArray[np.float64],
    waypoints: NDArray[np.float64],
    n_waypoints: NDArray[np.int64],
    wp_index: NDArray[np.int64],
    n: int,
    segments: NDArray[np.float64],
    n_segments: int,
    circles: NDArray[np.float64],
    n_circles: int,
    robot_x: float,
    robot_y: float,
    robot_radius: float,
    params: NDArray[np.float64],
    dt: float,
    acc: NDArray[np.float64],
) -> None:
    """Advance the ``n`` pedestrians of one world by ``dt`` (in place); ``acc`` is ``(>= n, 5)`` scratch."""
    tau = params[0]
    a_p = params[1]
    b_p = params[2]
    lam = params[3]
    a_o = params[4]
    b_o = params[5]
    a_r = params[6]
    b_r = params[7]
    cutoff = params[8]
    vmax_factor = params[9]
    wp_radius = params[10]
    hold_gain = params[11]
    hold_speed = params[12]

    # pass 1: goal attraction, and each pedestrian's walking direction e and anisotropy lambda
    for i in range(n):
        xi = pos[i, 0]
        yi = pos[i, 1]
        standing = speed[i] <= 0.0
        k = wp_index[i]
        tx = waypoints[i, k, 0] - xi
        ty = waypoints[i, k, 1] - yi
        dist = math.sqrt(tx * tx + ty * ty)
        if not standing and dist < wp_radius and n_waypoints[i] > 1:
            k = (k + 1) % n_waypoints[i]
            wp_index[i] = k
            tx = waypoints[i, k, 0] - xi
            ty = waypoints[i, k, 1] - yi
            dist = math.sqrt(tx * tx + ty * ty)
        ex = 0.0
        ey = 0.0
        if dist > 1e-9:
            ex = tx / dist
            ey = ty / dist
        if standing:
            want = min(hold_gain * dist, hold_speed)
            acc[i, 4] = 1.0  # isotropic: a standing person looks around
        else:
            want = speed[i]
            acc[i, 4] = lam
        acc[i, 0] = (want * ex - vel[i, 0]) / tau
        acc[i, 1] = (want * ey - vel[i, 1]) / tau
        acc[i, 2] = ex
        acc[i, 3] = ey

    # pass 2: pedestrian pairs, each pair once (the exponential is shared, the weights are not)
    for i in range(n):
        xi = pos[i, 0]
        yi = pos[i, 1]
        ri = radius[i]
        standing_i = speed[i] <= 0.0
        for j in range(i + 1, n):
            if standing_i and speed[j] <= 0.0:
                continue
            dx = xi - pos[j, 0]
            dy = yi - pos[j, 1]
            d2 = dx * dx + dy * dy
            reach = cutoff + ri + radius[j]
            if d2 > reach * reach or d2 <= 1e-24:
                continue
            d = math.sqrt(d2)
            nx = dx / d  # from j to i
            ny = dy / d
            mag = a_p * math.exp(-(d - ri - radius[j]) / b_p)
            wi = mag * _weight(acc[i, 4], nx, ny, acc[i, 2], acc[i, 3])
            wj = mag * _weight(acc[j, 4], -nx, -ny, acc[j, 2], acc[j, 3])
            acc[i, 0] += wi * nx
            acc[i, 1] += wi * ny
            acc[j, 0] -= wj * nx
            acc[j, 1] -= wj * ny

    # pass 3: the robot, walls and obstacles
    near = np.empty(n_segments, dtype=np.int64)
    for i in range(n):
        xi = pos[i, 0]
        yi = pos[i, 1]
        ri = radius[i]
        fx = acc[i, 0]
        fy = acc[i, 1]
        dx = xi - robot_x
        dy = yi - robot_y
        d = math.sqrt(dx * dx + dy * dy)
        gap = d - ri - robot_radius
        if gap <= cutoff and d > 1e-12:
            nx = dx / d
            ny = dy / d
            mag = a_r * math.exp(-gap / b_r) * _weight(acc[i, 4], nx, ny, acc[i, 2], acc[i, 3])
            fx += mag * nx
            fy += mag * ny

        reach = cutoff + ri
        far = reach + 1e-9  # a bounding box this far away is beyond reach (skipped below too)
        # the bounding-box cull, branch-free (the kept indices, in order: the forces add up
        # in segment order), then the exact distances
        m = 0
        for s in range(n_segments):
            out = ((xi < min(segments[s, 0], segments[s, 2]) - far)
                   | (xi > max(segments[s, 0], segments[s, 2]) + far)
                   | (yi < min(segments[s, 1], segments[s, 3]) - far)
                   | (yi > max(segments[s, 1], segments[s, 3]) + far))
            near[m] = s
            m += not out
        for j in range(m):
            s = near[j]
            ax = segments[s, 0]
            ay = segments[s, 1]
            bx = segments[s, 2]
            by = segments[s, 3]
            sx = bx - ax
            sy = by - ay
            len2 = sx * sx + sy * sy
            f = 0.0
            if len2 > 0.0:
                f = ((xi - ax) * sx + (yi - ay) * sy) / len2
                f = min(1.0, max(0.0, f))
            dx = xi - (ax + f * sx)
            dy = yi - (ay + f * sy)
            d2 = dx * dx + dy * dy
            if d2 > reach * reach or d2 <= 1e-24:
                continue
            d = math.sqrt(d2)
            gap = d - ri
            mag = a_o * math.exp(-gap / b_o) / d
            fx += mag * dx
            fy += mag * dy

        for c in range(n_circles):
            dx = xi - circles[c, 0]
            dy = yi - circles[c, 1]
            d2 = dx * dx + dy * dy
            reach = cutoff + ri + circles[c, 2]
            if d2 > reach * reach or d2 <= 1e-24:
                continue
            d = math.sqrt(d2)
            gap = d - ri - circles[c, 2]
            mag = a_o * math.exp(-gap / b_o) / d
            fx += mag * dx
            fy += mag * dy

        acc[i, 0] = fx
        acc[i, 1] = fy

    for i in range(n):
        vx = vel[i, 0] + acc[i, 0] * dt
        vy = vel[i, 1] + acc[i, 1] * dt
        cap = vmax_factor * (speed[i] if speed[i] > 0.0 else hold_speed)
        v = math.sqrt(vx * vx + vy * vy)
        if v > cap:
            vx *= cap / v
            vy *= cap / v
        vel[i, 0] = vx
        vel[i, 1] = vy
        pos[i, 0] += vx * dt
        pos[i, 1] += vy * dt
