"""Draw an indoor world into a numpy RGB image, and show it in a pygame window.

The rasteriser needs nothing but numpy: the room floor and walls, boxes (filled from their
one-sided faces), pillars, pedestrians (walkers orange, standing people purple, each with a
heading tick along its velocity), the goal, the robot (blue, with a heading tick), optionally
the lidar beams (every 8th beam as a line, every hit as a dot) and an occupancy-grid overlay
(ring and sector lines of the paper's grid, occupied cells tinted). World +y points up.
"""

from __future__ import annotations

import math
from typing import TYPE_CHECKING, Any

import numpy as np
from numpy.typing import NDArray

if TYPE_CHECKING:  # pragma: no cover
    from msviper_gym.envs.indoor.sim import IndoorSimulation

__all__ = ["close_viewer", "render_frame", "show_frame"]
# The colours, Canvas and closed_loops are also the find-and-follow renderer's.

BACKGROUND = (255, 255, 255)
FLOOR = (238, 238, 232)
WALL = (60, 60, 60)
OBSTACLE = (120, 120, 120)
WALKER = (235, 140, 40)
STANDING = (150, 90, 190)
ROBOT = (40, 90, 220)
GOAL = (40, 170, 70)
BEAM = (240, 120, 120)
HIT = (210, 30, 30)
GRID = (90, 150, 230)

Image = NDArray[np.uint8]


class Canvas:
    """An RGB image with a world-to-pixel transform (uniform scale, y up)."""

    def __init__(self, size: int, width: float, height: float) -> None:
        self.img = np.empty((size, size, 3), dtype=np.uint8)
        self.img[:] = BACKGROUND
        pad = 0.04 * size
        self.scale = (size - 2 * pad) / max(width, height)
        self.ox = (size - self.scale * width) / 2.0
        self.oy = (size + self.scale * height) / 2.0
        self.size = size

    def px(self, x: float, y: float) -> tuple[float, float]:
        return self.ox + self.scale * x, self.oy - self.scale * y

    def robot(self, x: float, y: float, heading: float, r: float) -> None:
        """The robot: a disc of radius ``r`` with a white heading line."""
        self.disc(x, y, r, ROBOT)
        self.line(x, y, x + 1.8 * r * math.cos(heading), y + 1.8 * r * math.sin(heading),
                  (255, 255, 255), 2.0)

    def velocity_arrow(self, x: float, y: float, r: float, vx: float, vy: float) -> None:
        """A person's walking direction: a line of 1.6 ``r`` from their centre (none at rest)."""
        speed = math.hypot(vx, vy)
        if speed > 1e-6:
            self.line(x, y, x + 1.6 * r * vx / speed, y + 1.6 * r * vy / speed, WALL, 2.0)

    def _box(self, x0: float, y0: float, x1: float, y1: float) -> tuple[slice, slice, NDArray, NDArray] | None:
        c0, c1 = max(0, math.floor(min(x0, x1))), min(self.size, math.ceil(max(x0, x1)) + 1)
        r0, r1 = max(0, math.floor(min(y0, y1))), min(self.size, math.ceil(max(y0, y1)) + 1)
        if c0 >= c1 or r0 >= r1:
            return None
        cols = np.arange(c0, c1) + 0.5
        rows = np.arange(r0, r1) + 0.5
        return slice(r0, r1), slice(c0, c1), cols[None, :], rows[:, None]

    def _paint(self, rs: slice, cs: slice, mask: NDArray, color: tuple[int, int, int],
               alpha: float) -> None:
        region = self.img[rs, cs]
        if alpha >= 1.0:
            region[mask] = color
        else:
            blend = region[mask].astype(np.float32) * (1 - alpha) + np.float32(alpha) * np.array(color)
            region[mask] = blend.astype(np.uint8)

    def disc(self, x: float, y: float, radius: float, color: tuple[int, int, int],
             alpha: float = 1.0, ring: float = 0.0) -> None:
        """A filled disc (or, with ``ring`` > 0 pixels, a circle of that width) in world units."""
        cx, cy = self.px(x, y)
        r = max(radius * self.scale, 1.0)
        box = self._box(cx - r, cy - r, cx + r, cy + r)
        if box is None:
            return
        rs, cs, xs, ys = box
        d2 = (xs - cx) ** 2 + (ys - cy) ** 2
        mask = d2 <= r * r
        if ring > 0:
            mask &= d2 >= (r - ring) ** 2
        self._paint(rs, cs, mask, color, alpha)

    def line(self, x0: float, y0: float, x1: float, y1: float, color: tuple[int, int, int],
             width: float = 1.0, alpha: float = 1.0) -> None:
        """A segment between world points, ``width`` pixels wide."""
        a = np.array(self.px(x0, y0))
        b = np.array(self.px(x1, y1))
        half = max(width / 2.0, 0.5)
        box = self._box(min(a[0], b[0]) - half, min(a[1], b[1]) - half,
                        max(a[0], b[0]) + half, max(a[1], b[1]) + half)
        if box is None:
            return
        rs, cs, xs, ys = box
        e = b - a
        len2 = float(e @ e)
        if len2 == 0.0:
            f = np.zeros(np.broadcast_shapes(xs.shape, ys.shape))
        else:
            f = np.clip(((xs - a[0]) * e[0] + (ys - a[1]) * e[1]) / len2, 0.0, 1.0)
        d2 = (xs - a[0] - f * e[0]) ** 2 + (ys - a[1] - f * e[1]) ** 2
        self._paint(rs, cs, d2 <= half * half, color, alpha)

    def polygon(self, points: NDArray[np.float64], color: tuple[int, int, int],
                alpha: float = 1.0) -> None:
        """A filled convex polygon given counter-clockwise in world coordinates."""
        pts = np.array([self.px(x, y) for x, y in points])
        box = self._box(pts[:, 0].min(), pts[:, 1].min(), pts[:, 0].max(), pts[:, 1].max())
        if box is None:
            return
        rs, cs, xs, ys = box
        inside = np.ones(np.broadcast_shapes(xs.shape, ys.shape), dtype=bool)
        # pixel y points down, so a CCW world polygon is clockwise in pixels: inside = right side
        for k in range(len(pts)):
            a, b = pts[k], pts[(k + 1) % len(pts)]
            inside &= (b[0] - a[0]) * (ys - a[1]) - (b[1] - a[1]) * (xs - a[0]) <= 0.0
        self._paint(rs, cs, inside, color, alpha)


def closed_loops(segs: NDArray[np.float64]) -> tuple[list[NDArray[np.float64]], list[int]]:
    """Split one-sided segments into closed convex loops (boxes) and the rest (indices)."""
    loops: list[NDArray[np.float64]] = []
    rest: list[int] = []
    k = 0
    n = segs.shape[0]
    while k < n:
        if k + 4 <= n and np.any(segs[k:k + 4, 4:] != 0.0, axis=1).all():
            quad = segs[k:k + 4]
            chained = np.allclose(quad[:, 2:4], np.roll(quad[:, 0:2], -1, axis=0))
            e = quad[:, 2:4] - quad[:, 0:2]
            # outward normals lie to the right of a CCW loop
            length = np.hypot(e[:, 0], e[:, 1])
            outward = np.allclose(quad[:, 4], e[:, 1] / length) and np.allclose(
                quad[:, 5], -e[:, 0] / length
            )
            if chained and outward:
                loops.append(quad[:, 0:2])
                k += 4
                continue
        rest.append(k)
        k += 1
    return loops, rest


def render_frame(sim: IndoorSimulation, i: int, *, size: int = 480, beams: bool = True,
                 grid: bool = False) -> Image:
    """Draw world ``i`` of ``sim`` into a ``(size, size, 3)`` uint8 image."""
    world = sim.world
    width, height = (float(v) for v in world.room[i])
    canvas = Canvas(size, width, height)
    canvas.polygon(np.array([[0, 0], [width, 0], [width, height], [0, height]], float), FLOOR)
    segs = world.segments[i, : world.n_segments[i]]
    loops, rest = closed_loops(segs)
    for quad in loops:
        canvas.polygon(quad, OBSTACLE)
    wall_px = max(2.0, 0.05 * canvas.scale)
    for k in rest:
        ax, ay, bx, by = segs[k, :4]
        canvas.line(ax, ay, bx, by, WALL, wall_px)
    for x, y, r in world.circles[i, : world.n_circles[i]]:
        canvas.disc(x, y, r, OBSTACLE)

    gx, gy = world.goal[i]
    goal_r = float(sim.goal_radius[i]) or 0.3
    canvas.disc(gx, gy, goal_r, GOAL, alpha=0.35)
    canvas.disc(gx, gy, goal_r, GOAL, ring=2.0)

    px, py, heading = world.pose[i]
    spec = sim.lidar_spec
    if grid:
        _grid_overlay(canvas, sim, i)
    if beams:
        angles = spec.angles + heading
        ranges = sim.scan[i].astype(np.float64)
        hx = px + ranges * np.cos(angles)
        hy = py + ranges * np.sin(angles)
        for k in range(0, spec.n_beams, 8):
            canvas.line(px, py, hx[k], hy[k], BEAM, 1.0, alpha=0.6)
        hit = ranges < spec.max_range
        for x, y in zip(hx[hit], hy[hit], strict=True):
            canvas.disc(x, y, 0.02, HIT)

    for k in range(world.n_peds[i]):
        x, y = world.ped_pos[i, k]
        r = world.ped_radius[i, k]
        standing = world.ped_speed[i, k] <= 0.0
        canvas.disc(x, y, r, STANDING if standing else WALKER)
        canvas.velocity_arrow(x, y, r, *world.ped_vel[i, k])

    canvas.robot(px, py, heading, sim.robot.radius)
    return canvas.img


def _grid_overlay(canvas: Canvas, sim: IndoorSimulation, i: int) -> None:
    """Tint the occupied cells of the paper's radial grid and draw its ring and sector lines."""
    from msviper_gym.wrappers import GridSpec, scan_to_grid

    spec = sim.lidar_spec
    grid_spec = GridSpec()
    cells = scan_to_grid(sim.scan[i], spec, grid_spec).reshape(grid_spec.n_rings, grid_spec.n_sectors)
    px, py, heading = sim.world.pose[i]
    edges = np.asarray(grid_spec.ring_edges)
    sector_edges = grid_spec.sector_edges(spec)
    cx, cy = canvas.px(px, py)
    reach = edges[-1] * canvas.scale
    box = canvas._box(cx - reach, cy - reach, cx + reach, cy + reach)
    if box is not None:
        rs, cs, xs, ys = box
        wx = (xs - canvas.ox) / canvas.scale - px
        wy = (canvas.oy - ys) / canvas.scale - py
        dist = np.hypot(wx, wy)
        ang = np.arctan2(wy, wx) - heading
        ang = (ang + math.pi) % (2 * math.pi) - math.pi
        ring = np.searchsorted(edges, dist, side="right") - 1
        sector = np.floor((ang - sector_edges[0]) / (sector_edges[-1] - sector_edges[0])
                          * grid_spec.n_sectors).astype(int)
        valid = (ring >= 0) & (ring < grid_spec.n_rings) & (sector >= 0) & (sector < grid_spec.n_sectors)
        occupied = np.zeros(valid.shape, dtype=bool)
        occupied[valid] = cells[ring[valid], sector[valid]] > 0
        canvas._paint(rs, cs, occupied, GRID, 0.3)
    for e in edges:
        arc = np.linspace(sector_edges[0], sector_edges[-1], 48) + heading
        xs_ = px + e * np.cos(arc)
        ys_ = py + e * np.sin(arc)
        for k in range(len(arc) - 1):
            canvas.line(xs_[k], ys_[k], xs_[k + 1], ys_[k + 1], GRID, 1.0, alpha=0.7)
    for a in sector_edges:
        ca, sa = math.cos(a + heading), math.sin(a + heading)
        canvas.line(px + edges[0] * ca, py + edges[0] * sa, px + edges[-1] * ca,
                    py + edges[-1] * sa, GRID, 1.0, alpha=0.7)


def show_frame(viewer: Any, frame: Image, fps: int) -> Any:
    """Show ``frame`` in a pygame window (created on first use); return the viewer state."""
    import pygame

    if viewer is None:
        pygame.init()
        pygame.display.init()
        screen = pygame.display.set_mode((frame.shape[1], frame.shape[0]))
        pygame.display.set_caption("MSViper/Indoor-v0")
        viewer = {"screen": screen, "clock": pygame.time.Clock()}
    surface = pygame.surfarray.make_surface(np.ascontiguousarray(frame.swapaxes(0, 1)))
    viewer["screen"].blit(surface, (0, 0))
    pygame.event.pump()
    pygame.display.flip()
    viewer["clock"].tick(fps)
    return viewer


def close_viewer(viewer: Any) -> None:
    """Close the pygame window."""
    import pygame

    pygame.display.quit()
    pygame.quit()
