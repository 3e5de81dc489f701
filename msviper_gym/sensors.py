"""Sensor descriptions shared by envs, observation wrappers and feature layouts.

A planar lidar scan is an array of ``n_beams`` ranges in metres. Beam ``i`` points at angle
``angles[i]`` in the robot frame (0 = straight ahead, positive = counter-clockwise/left), from
``fov[0]`` (rightmost, beam 0) to ``fov[1]`` (leftmost, the last beam), both included. A beam
that hits nothing within ``max_range`` reads exactly ``max_range``.

:class:`GridSpec` is the shape of the radial occupancy grid a scan is turned into (rings ×
sectors; the conventions are in :mod:`msviper_gym.wrappers.grid`, which does the turning).
"""

from __future__ import annotations

import itertools
from dataclasses import dataclass
from typing import Literal

import numpy as np
from numpy.typing import NDArray

from msviper_gym.errors import MsviperError, unknown_name_message

__all__ = ["MAX_RINGS", "GridSpec", "GridSpecError", "LidarSpec", "LidarSpecError"]


class LidarSpecError(MsviperError, ValueError):
    """A :class:`LidarSpec` with no beams, an empty field of view or a non-positive range."""


@dataclass(frozen=True)
class LidarSpec:
    """Geometry of a planar lidar (defaults: the paper's 512 beams over ±2π/3, 4 m)."""

    n_beams: int = 512
    fov: tuple[float, float] = (-2.0 * np.pi / 3.0, 2.0 * np.pi / 3.0)
    max_range: float = 4.0

    def __post_init__(self) -> None:
        if self.n_beams < 1:
            raise LidarSpecError(f"n_beams must be >= 1, got {self.n_beams}")
        if not self.fov[0] < self.fov[1]:
            raise LidarSpecError(f"fov must be (low, high) with low < high, got {self.fov}")
        if not self.max_range > 0:
            raise LidarSpecError(f"max_range must be > 0, got {self.max_range}")

    @property
    def angles(self) -> NDArray[np.float64]:
        """Beam angles in radians, shape ``(n_beams,)``, rightmost first."""
        return np.linspace(self.fov[0], self.fov[1], self.n_beams)


#: The most rings a grid may have (the kernel packs one bit per ring, plus one, into an int32).
MAX_RINGS = 30

_NEAR_MODES = ("clamp", "ignore")


class GridSpecError(MsviperError, ValueError):
    """A :class:`GridSpec` with invalid ring edges, sector count or near-reading mode."""


@dataclass(frozen=True)
class GridSpec:
    """Shape of the radial occupancy grid (defaults: the paper's 7 rings × 10 sectors).

    Parameters
    ----------
    ring_edges:
        ``n_rings + 1`` strictly increasing, non-negative distances in metres; ring ``k`` covers
        ``[ring_edges[k], ring_edges[k + 1])``. Default ``(0.1, 0.3, 0.5, 0.7, 1.0, 2.0, 3.0,
        4.0)``, the paper's ring heights 0.2, 0.2, 0.2, 0.3, 1, 1, 1 m starting 10 cm out.
    n_sectors:
        Number of equal angular sectors over the lidar's field of view (default 10).
    near:
        What a reading below ``ring_edges[0]`` does: ``"clamp"`` (default) counts it in ring 0,
        ``"ignore"`` drops it.
    """

    ring_edges: tuple[float, ...] = (0.1, 0.3, 0.5, 0.7, 1.0, 2.0, 3.0, 4.0)
    n_sectors: int = 10
    near: Literal["clamp", "ignore"] = "clamp"

    def __post_init__(self) -> None:
        try:
            edges = tuple(float(e) for e in self.ring_edges)
        except (TypeError, ValueError):
            raise GridSpecError(
                f"ring_edges must be a sequence of numbers, got {self.ring_edges!r}"
            ) from None
        object.__setattr__(self, "ring_edges", edges)
        if not 2 <= len(edges) <= MAX_RINGS + 1:
            raise GridSpecError(
                f"ring_edges must hold between 2 and {MAX_RINGS + 1} edges "
                f"(1 to {MAX_RINGS} rings), got {len(edges)}: {edges}"
            )
        if not all(np.isfinite(edges)) or edges[0] < 0.0:
            raise GridSpecError(f"ring_edges must be finite and >= 0, got {edges}")
        if any(b <= a for a, b in itertools.pairwise(edges)):
            raise GridSpecError(f"ring_edges must be strictly increasing, got {edges}")
        if isinstance(self.n_sectors, bool) or not isinstance(self.n_sectors, (int, np.integer)):
            raise GridSpecError(f"n_sectors must be an int >= 1, got {self.n_sectors!r}")
        if self.n_sectors < 1:
            raise GridSpecError(f"n_sectors must be an int >= 1, got {self.n_sectors}")
        object.__setattr__(self, "n_sectors", int(self.n_sectors))
        if self.near not in _NEAR_MODES:
            raise GridSpecError(unknown_name_message("near mode", self.near, _NEAR_MODES))

    @property
    def n_rings(self) -> int:
        """Number of rings (``len(ring_edges) - 1``)."""
        return len(self.ring_edges) - 1

    @property
    def n_cells(self) -> int:
        """Cells in one grid, ``n_rings * n_sectors``."""
        return self.n_rings * self.n_sectors

    def cell_index(self, ring: int, sector: int) -> int:
        """Index of cell (``ring``, ``sector``) inside one grid: ``ring * n_sectors + sector``."""
        if not (0 <= ring < self.n_rings and 0 <= sector < self.n_sectors):
            raise IndexError(
                f"cell (ring={ring}, sector={sector}) is outside the grid; expected "
                f"0 <= ring < {self.n_rings} and 0 <= sector < {self.n_sectors}"
            )
        return int(ring) * self.n_sectors + int(sector)

    def ring_sector(self, cell: int) -> tuple[int, int]:
        """Inverse of :meth:`cell_index`: ``(ring, sector)`` of a cell index."""
        if not 0 <= cell < self.n_cells:
            raise IndexError(
                f"cell {cell} is outside the grid; expected 0 <= cell < {self.n_cells}"
            )
        return divmod(int(cell), self.n_sectors)

    def sector_edges(self, lidar_spec: LidarSpec) -> NDArray[np.float64]:
        """The ``n_sectors + 1`` sector boundary angles (radians, rightmost first)."""
        lo, hi = lidar_spec.fov
        return lo + (hi - lo) * np.arange(self.n_sectors + 1) / self.n_sectors

    def beam_sectors(self, lidar_spec: LidarSpec) -> NDArray[np.int64]:
        """The sector of every beam of ``lidar_spec``, shape ``(n_beams,)``."""
        n = lidar_spec.n_beams
        if n == 1:
            return np.zeros(1, dtype=np.int64)
        i = np.arange(n, dtype=np.int64)
        return np.minimum(i * self.n_sectors // (n - 1), self.n_sectors - 1)
