"""Top-down pictures of the terrain env: a shaded heightmap with the robot, its path and the goal.

Pure numpy plus a matplotlib colormap lookup (no figure, no window): the heights are coloured
with the ``"terrain"`` colormap over the terrain's own height range and hill-shaded from the
north-west; the path is a white line, the goal a red disc of the goal radius, the robot a dark
rectangle of the Husky's footprint (0.99 × 0.67 m) with a yellow nose. North (+y) is up.
"""

from __future__ import annotations

import itertools
import math
from typing import TYPE_CHECKING

import numpy as np
from numpy.typing import NDArray

from msviper_gym.envs.terrain.heightfield import Heightfield

if TYPE_CHECKING:
    from msviper_gym.envs.terrain.env import TerrainEnv

__all__ = ["heightmap_image", "render_frame"]

#: The Husky's footprint (m): length, width.
FOOTPRINT = (0.99, 0.67)


def heightmap_image(heightfield: Heightfield, size: int) -> NDArray[np.uint8]:
    """The shaded, coloured heightmap, ``(size, size, 3)``, north up."""
    from matplotlib import colormaps

    h = heightfield.heights.astype(np.float64)
    gy, gx = np.gradient(h, heightfield.cell)
    # Lambertian shading from azimuth 315°, altitude 45°
    light = np.array([-1.0, 1.0, 1.0]) / math.sqrt(3.0)
    normal_z = 1.0 / np.sqrt(1.0 + gx**2 + gy**2)
    shade = np.clip((-gx * light[0] - gy * light[1] + light[2]) * normal_z, 0.0, 1.0)
    span = float(h.max() - h.min())
    level = (h - h.min()) / span if span > 1e-9 else np.full_like(h, 0.5)
    rgb = colormaps["terrain"](0.25 + 0.6 * level)[..., :3] * (0.55 + 0.45 * shade[..., None])
    # resample to the picture (nearest), flipping rows so that +y is up
    idx = np.clip(((np.arange(size) + 0.5) / size * heightfield.n).astype(int), 0, heightfield.n - 1)
    picture = rgb[idx[::-1]][:, idx]
    return (np.clip(picture, 0.0, 1.0) * 255).astype(np.uint8)


def _to_pixels(xy: NDArray[np.float64], half: float, size: int) -> NDArray[np.float64]:
    """World (x, y) to (column, row) pixel coordinates."""
    scale = size / (2.0 * half)
    return np.column_stack([(xy[:, 0] + half) * scale, (half - xy[:, 1]) * scale])


def _disc(img: NDArray[np.uint8], centre: NDArray[np.float64], radius: float, colour: tuple[int, int, int]) -> None:
    size = img.shape[0]
    c0, r0 = centre
    lo_r, hi_r = max(0, int(r0 - radius - 1)), min(size, int(r0 + radius + 2))
    lo_c, hi_c = max(0, int(c0 - radius - 1)), min(size, int(c0 + radius + 2))
    if lo_r >= hi_r or lo_c >= hi_c:
        return
    rows, cols = np.mgrid[lo_r:hi_r, lo_c:hi_c]
    mask = (cols + 0.5 - c0) ** 2 + (rows + 0.5 - r0) ** 2 <= radius**2
    img[lo_r:hi_r, lo_c:hi_c][mask] = colour


def _polyline(img: NDArray[np.uint8], points: NDArray[np.float64], width: float, colour: tuple[int, int, int]) -> None:
    for a, b in itertools.pairwise(points):
        n = max(2, int(np.hypot(*(b - a)) / max(width * 0.5, 0.5)) + 1)
        for t in np.linspace(0.0, 1.0, n):
            _disc(img, a + t * (b - a), width * 0.5, colour)


def _box(img: NDArray[np.uint8], centre: NDArray[np.float64], yaw: float, length: float, width: float,
         colour: tuple[int, int, int]) -> None:
    size = img.shape[0]
    reach = int(0.5 * math.hypot(length, width)) + 2
    c0, r0 = centre
    lo_r, hi_r = max(0, int(r0) - reach), min(size, int(r0) + reach + 1)
    lo_c, hi_c = max(0, int(c0) - reach), min(size, int(c0) + reach + 1)
    if lo_r >= hi_r or lo_c >= hi_c:
        return
    rows, cols = np.mgrid[lo_r:hi_r, lo_c:hi_c]
    dx, dy = cols + 0.5 - c0, -(rows + 0.5 - r0)  # image rows grow southward
    along = dx * math.cos(yaw) + dy * math.sin(yaw)
    across = -dx * math.sin(yaw) + dy * math.cos(yaw)
    mask = (np.abs(along) <= 0.5 * length) & (np.abs(across) <= 0.5 * width)
    img[lo_r:hi_r, lo_c:hi_c][mask] = colour


def render_frame(env: TerrainEnv, size: int) -> NDArray[np.uint8]:
    """The env's current picture: heightmap, path, goal and robot (grey before the first reset)."""
    if env.heightfield is None or not env.path:
        return np.full((size, size, 3), 128, dtype=np.uint8)
    hf = env.heightfield
    half = hf.half_size
    img = heightmap_image(hf, size)
    scale = size / (2.0 * half)
    path = _to_pixels(np.asarray(env.path)[:, :2], half, size)
    _polyline(img, path, max(1.5, 0.08 * scale), (255, 255, 255))
    goal_radius = env.scenarios.get(env.scenario).goal_radius
    _disc(img, _to_pixels(env.goal[None, :], half, size)[0], max(2.0, goal_radius * scale), (220, 30, 30))
    state = env.world.state() if not env.world.closed else None
    if state is not None and state.is_finite():
        centre = _to_pixels(state.position[None, :2], half, size)[0]
        length, width = (max(3.0, d * scale) for d in FOOTPRINT)
        _box(img, centre, state.yaw, length, width, (30, 30, 40))
        nose = centre + 0.35 * length * np.array([math.cos(state.yaw), -math.sin(state.yaw)])
        _disc(img, nose, max(1.5, 0.15 * width), (250, 210, 40))
    return img
