"""Draw a seeded procedural heightfield for a terrain scenario.

A heightfield is an ``(n, n)`` array ``H[iy, ix]`` of heights (m) on a square grid of side
``size`` centred on the start: vertex ``(ix, iy)`` sits at ``x = (ix - (n - 1) / 2) · cell``,
``y = (iy - (n - 1) / 2) · cell``. It is the sum of

* **slope**: a plane rising ``tan(grade)`` per metre in a random direction, plus a smooth
  undulation (Gaussian-smoothed noise, correlation length ``scale``, std ``undulation``);
* **mounds**: Gaussian bumps ``h · exp(−r² / 2ρ²)`` (a share ``hollows`` of them dips);
* **ruts**: straight grooves ``−depth · exp(−d² / 2w²)`` across the terrain, in wheel-track pairs;
* **rough**: smoothed noise (``scale``, std ``amplitude``) in soft-edged patches or everywhere,

then flattened to its height at the start inside ``start_pad`` (blended over ``pad_blend``), so
the robot is spawned on level ground. Everything is drawn from the generator passed in, so a
seed gives the same terrain.
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np
from numpy.typing import NDArray
from scipy.ndimage import gaussian_filter

from msviper_gym.envs.terrain.scenarios import Scenario

__all__ = ["Heightfield", "sample_goal", "sample_heightfield"]


@dataclass(frozen=True)
class Heightfield:
    """Heights ``heights[iy, ix]`` (m) on a square grid of ``cell`` (m) centred on (0, 0)."""

    heights: NDArray[np.float32]
    cell: float

    @property
    def n(self) -> int:
        """Vertices per side."""
        return int(self.heights.shape[0])

    @property
    def half_size(self) -> float:
        """Half the side (m): the terrain spans ``[-half_size, half_size]`` in x and y."""
        return 0.5 * (self.n - 1) * self.cell

    def coordinates(self) -> NDArray[np.float64]:
        """The x (= y) coordinate of each grid line, ``(n,)``."""
        return (np.arange(self.n) - 0.5 * (self.n - 1)) * self.cell

    def height_at(self, x: float, y: float) -> float:
        """Bilinearly interpolated height at ``(x, y)`` (clamped to the grid)."""
        fx = np.clip(x / self.cell + 0.5 * (self.n - 1), 0.0, self.n - 1.000001)
        fy = np.clip(y / self.cell + 0.5 * (self.n - 1), 0.0, self.n - 1.000001)
        ix, iy = int(fx), int(fy)
        tx, ty = fx - ix, fy - iy
        h = self.heights
        top = h[iy, ix] * (1 - tx) + h[iy, ix + 1] * tx
        bottom = h[iy + 1, ix] * (1 - tx) + h[iy + 1, ix + 1] * tx
        return float(top * (1 - ty) + bottom * ty)


def _uniform(rng: np.random.Generator, bounds: tuple[float, float]) -> float:
    lo, hi = bounds
    return float(lo) if lo == hi else float(rng.uniform(lo, hi))


def _count(rng: np.random.Generator, bounds: tuple[int, int]) -> int:
    lo, hi = bounds
    return int(lo) if lo == hi else int(rng.integers(lo, hi + 1))


def _smooth_noise(rng: np.random.Generator, n: int, sigma_cells: float, std: float) -> NDArray[np.float64]:
    """Gaussian-smoothed white noise rescaled to standard deviation ``std``."""
    field = gaussian_filter(rng.standard_normal((n, n)), sigma=max(sigma_cells, 0.5), mode="wrap")
    spread = float(field.std())
    return field * (std / spread) if spread > 0 else field


def sample_heightfield(scenario: Scenario, rng: np.random.Generator) -> Heightfield:
    """Draw the heightfield of one episode of ``scenario`` (see the module docstring)."""
    t = scenario.terrain
    n = t.n
    axis = (np.arange(n) - 0.5 * (n - 1)) * t.cell
    x, y = np.meshgrid(axis, axis)  # x[iy, ix] = axis[ix], y[iy, ix] = axis[iy]
    h = np.zeros((n, n))

    s = scenario.slope
    grade = math.radians(_uniform(rng, s.grade_deg))
    if grade > 0.0:
        direction = rng.uniform(-math.pi, math.pi)
        h += math.tan(grade) * (x * math.cos(direction) + y * math.sin(direction))
    if s.undulation > 0.0:
        h += _smooth_noise(rng, n, s.scale / t.cell, s.undulation)

    m = scenario.mounds
    half = 0.5 * (n - 1) * t.cell
    for _ in range(_count(rng, m.count)):
        for _attempt in range(100):
            cx, cy = rng.uniform(-half, half, size=2)
            if math.hypot(cx, cy) >= m.clearance:
                break
        height = _uniform(rng, m.height) * (-1.0 if rng.random() < m.hollows else 1.0)
        radius = _uniform(rng, m.radius)
        h += height * np.exp(-((x - cx) ** 2 + (y - cy) ** 2) / (2.0 * radius**2))

    r = scenario.ruts
    for _ in range(_count(rng, r.count)):
        angle = rng.uniform(0.0, math.pi)
        offset = rng.uniform(-0.8 * half, 0.8 * half)
        depth, width = _uniform(rng, r.depth), _uniform(rng, r.width)
        # signed distance to the line through offset·normal with direction `angle`
        d = -x * math.sin(angle) + y * math.cos(angle) - offset
        shifts = (0.0,) if r.spacing == 0.0 else (-0.5 * r.spacing, 0.5 * r.spacing)
        for shift in shifts:
            h -= depth * np.exp(-((d - shift) ** 2) / (2.0 * width**2))

    q = scenario.rough
    if q.amplitude > 0.0:
        noise = _smooth_noise(rng, n, q.scale / t.cell, q.amplitude)
        patches = _count(rng, q.patches)
        if q.patches[1] == 0:
            mask = np.ones((n, n))
        else:
            mask = np.zeros((n, n))
            for _ in range(patches):
                cx, cy = rng.uniform(-0.8 * half, 0.8 * half, size=2)
                radius = _uniform(rng, q.patch_radius)
                dist = np.hypot(x - cx, y - cy)
                mask = np.maximum(mask, np.clip((radius - dist) / max(0.5, 0.25 * radius) + 0.5, 0.0, 1.0))
        h += noise * mask

    # level pad around the start
    centre = h[n // 2, n // 2] if n % 2 else float(h[n // 2 - 1 : n // 2 + 1, n // 2 - 1 : n // 2 + 1].mean())
    dist = np.hypot(x, y)
    weight = np.clip((dist - t.start_pad) / t.pad_blend, 0.0, 1.0)
    weight = weight * weight * (3.0 - 2.0 * weight)  # smoothstep
    h = centre + (h - centre) * weight
    h -= centre  # the start is at height 0
    return Heightfield(np.ascontiguousarray(h, dtype=np.float32), float(t.cell))


def sample_goal(scenario: Scenario, rng: np.random.Generator) -> tuple[float, float]:
    """A goal ``U(goal_distance)`` metres from the start (the origin) at a uniform bearing.

    The scenario file is validated so that every such point lies inside the terrain minus its
    border (:func:`~msviper_gym.envs.terrain.scenarios.load_scenarios`)."""
    distance = _uniform(rng, scenario.goal_distance)
    bearing = rng.uniform(-math.pi, math.pi)
    return (distance * math.cos(bearing), distance * math.sin(bearing))
