"""The radial occupancy grid: lidar scan → binary cells (the grid convention below).

Conventions
-----------
* **Rings.** ``GridSpec.ring_edges`` are ``n_rings + 1`` increasing distances in metres. Ring ``k``
  covers readings ``r`` with ``edges[k] <= r < edges[k + 1]``. A reading equal to an edge belongs
  to the outer ring. Comparisons are made in the scan's dtype: a float32 scan is compared with
  the float32 values of the edges (so a float32 reading of ``0.7`` lands in the ring that starts at
  0.7); any other dtype is compared in float64.
* **No hit.** A reading ``>= lidar_spec.max_range`` (the lidar's "nothing there"), a reading
  ``>= edges[-1]`` and a NaN reading light nothing.
* **Too close.** A reading below ``edges[0]`` (the robot's own body, or a collision) is counted in
  ring 0 when ``GridSpec.near == "clamp"`` (the default: an obstacle closer than the grid starts is
  the most important obstacle there is) and ignored when ``near == "ignore"``.
* **Sectors.** ``n_sectors`` equal angular sectors over the lidar's field of view; sector 0 is the
  rightmost and sectors count counter-clockwise, like the beams. Sector ``s`` covers angles
  ``[fov0 + s·w, fov0 + (s + 1)·w)`` with ``w = (fov1 - fov0) / n_sectors``; the leftmost beam
  (at exactly ``fov1``) belongs to the last sector. Beam ``i`` (at ``fov0 + i·(fov1 - fov0) /
  (n_beams - 1)``) is assigned exactly, in integer arithmetic: ``min(i·n_sectors // (n_beams - 1),
  n_sectors - 1)``.
* **Cell order.** Ring-major: cell ``ring * n_sectors + sector``. With the default grid, cells
  0–9 are the innermost ring from right to left, cells 60–69 the outermost.
* A cell is ``1`` when at least one beam ends inside it, else ``0``.
"""

from __future__ import annotations

import numpy as np
from numpy.typing import ArrayLike, NDArray

from msviper_gym.errors import MsviperError

# GridSpec (the grid's shape) lives with the other sensor descriptions in the core module
# msviper_gym.sensors, so feature layouts can use it; it is re-exported here.
from msviper_gym.sensors import GridSpec, GridSpecError, LidarSpec
from msviper_gym.wrappers import _kernels

__all__ = ["GridEncoder", "GridSpec", "GridSpecError", "ScanShapeError", "scan_to_grid"]


class ScanShapeError(MsviperError, ValueError):
    """A scan whose last axis does not have the lidar's number of beams."""


class GridEncoder:
    """Scan → occupancy grid for one (lidar, grid) pair, with everything precomputed.

    ``GridEncoder(lidar_spec, grid_spec)(scans)`` is :func:`scan_to_grid` without the per-call
    lookup of the precomputed tables; use it in a hot loop.

    Parameters
    ----------
    lidar_spec:
        Geometry of the scans (beam count, field of view, max range).
    grid_spec:
        Shape of the grid.
    """

    def __init__(self, lidar_spec: LidarSpec | None = None, grid_spec: GridSpec | None = None):
        self.lidar_spec = LidarSpec() if lidar_spec is None else lidar_spec
        self.grid_spec = GridSpec() if grid_spec is None else grid_spec
        sectors = self.grid_spec.beam_sectors(self.lidar_spec)
        #: Beam index ranges per sector: sector ``s`` is ``starts[s]:starts[s + 1]``.
        self.starts = np.searchsorted(sectors, np.arange(self.grid_spec.n_sectors + 1)).astype(
            np.int64
        )
        edges = np.asarray(self.grid_spec.ring_edges, dtype=np.float64)
        upper = min(edges[-1], float(self.lidar_spec.max_range))
        self._lower = {
            np.dtype(np.float32): np.ascontiguousarray(edges[:-1], dtype=np.float32),
            np.dtype(np.float64): np.ascontiguousarray(edges[:-1], dtype=np.float64),
        }
        self._upper = {
            np.dtype(np.float32): np.float32(upper),
            np.dtype(np.float64): np.float64(upper),
        }
        self.clamp = self.grid_spec.near == "clamp"
        self.n_beams = self.lidar_spec.n_beams
        self.n_cells = self.grid_spec.n_cells

    def as_scans(self, scans: ArrayLike) -> NDArray[np.floating]:
        """``scans`` as a C-contiguous float32/float64 array, its last axis checked."""
        a = np.asarray(scans)
        if a.dtype != np.float32 and a.dtype != np.float64:
            a = a.astype(np.float32 if a.dtype == np.float16 else np.float64)
        if a.ndim == 0 or a.shape[-1] != self.n_beams:
            raise ScanShapeError(
                f"scan of shape {a.shape} does not match the lidar: expected the last axis to "
                f"have n_beams={self.n_beams} readings"
            )
        return np.ascontiguousarray(a)

    def tables(self, dtype: np.dtype) -> tuple[NDArray[np.floating], np.floating]:
        """The lower ring edges and the no-hit bound in ``dtype`` (float32 or float64)."""
        return self._lower[dtype], self._upper[dtype]

    def __call__(self, scans: ArrayLike, out: NDArray | None = None) -> NDArray[np.uint8]:
        """Grid ``scans`` of shape ``(..., n_beams)`` into ``(..., n_cells)`` uint8 cells.

        ``out`` (optional) receives the result; it must be C-contiguous with the result's shape
        (any numeric dtype).
        """
        a = self.as_scans(scans)
        batch = a.shape[:-1]
        flat = a.reshape(-1, self.n_beams)
        if out is None:
            out = np.empty((*batch, self.n_cells), dtype=np.uint8)
        elif out.shape != (*batch, self.n_cells) or not out.flags.c_contiguous:
            raise ValueError(
                f"out must be C-contiguous with shape {(*batch, self.n_cells)}, got {out.shape}"
            )
        lower, upper = self.tables(a.dtype)
        _kernels.grid_rows(
            flat, self.starts, lower, upper, self.clamp, out.reshape(-1, self.n_cells)
        )
        return out


_BY_VALUE: dict[tuple[LidarSpec, GridSpec], GridEncoder] = {}
_BY_ID: dict[tuple[int, int], tuple[object, object, GridEncoder]] = {}


def _encoder(lidar_spec: LidarSpec | None, grid_spec: GridSpec | None) -> GridEncoder:
    """The cached encoder of a (lidar, grid) pair.

    Looked up by object identity first (hashing two dataclasses costs microseconds); the
    entries hold the spec objects, so an id cannot be reused while it is cached.
    """
    hit = _BY_ID.get((id(lidar_spec), id(grid_spec)))
    if hit is not None and hit[0] is lidar_spec and hit[1] is grid_spec:
        return hit[2]
    key = (
        LidarSpec() if lidar_spec is None else lidar_spec,
        GridSpec() if grid_spec is None else grid_spec,
    )
    if len(_BY_ID) >= 64:
        _BY_ID.clear()
        _BY_VALUE.clear()
    enc = _BY_VALUE.get(key)
    if enc is None:
        enc = _BY_VALUE[key] = GridEncoder(*key)
    _BY_ID[(id(lidar_spec), id(grid_spec))] = (lidar_spec, grid_spec, enc)
    return enc


def scan_to_grid(
    scans: ArrayLike,
    lidar_spec: LidarSpec | None = None,
    grid_spec: GridSpec | None = None,
) -> NDArray[np.uint8]:
    """Turn lidar scans into binary radial occupancy grids.

    Parameters
    ----------
    scans:
        Ranges in metres, shape ``(..., n_beams)``; any leading batch dimensions.
    lidar_spec:
        Geometry of the scans (default :class:`~msviper_gym.sensors.LidarSpec`).
    grid_spec:
        Shape of the grid (default :class:`GridSpec`, the paper's 7 × 10).

    Returns
    -------
    numpy.ndarray
        uint8 cells of shape ``(..., n_rings * n_sectors)``, ring-major (cell
        ``ring * n_sectors + sector``); see the module docstring for the exact rules.
    """
    return _encoder(lidar_spec, grid_spec)(scans)
