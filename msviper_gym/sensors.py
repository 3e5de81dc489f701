"""Sensor descriptions shared by envs and observation wrappers.

A planar lidar scan is an array of ``n_beams`` ranges in metres. Beam ``i`` points at angle
``angles[i]`` in the robot frame (0 = straight ahead, positive = counter-clockwise/left), from
``fov[0]`` (rightmost, beam 0) to ``fov[1]`` (leftmost, the last beam), both included. A beam
that hits nothing within ``max_range`` reads exactly ``max_range``.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np
from numpy.typing import NDArray

__all__ = ["LidarSpec"]


@dataclass(frozen=True)
class LidarSpec:
    """Geometry of a planar lidar (defaults: the paper's 512 beams over ±2π/3, 4 m)."""

    n_beams: int = 512
    fov: tuple[float, float] = (-2.0 * np.pi / 3.0, 2.0 * np.pi / 3.0)
    max_range: float = 4.0

    def __post_init__(self) -> None:
        if self.n_beams < 1:
            raise ValueError(f"n_beams must be >= 1, got {self.n_beams}")
        if not self.fov[0] < self.fov[1]:
            raise ValueError(f"fov must be (low, high) with low < high, got {self.fov}")
        if not self.max_range > 0:
            raise ValueError(f"max_range must be > 0, got {self.max_range}")

    @property
    def angles(self) -> NDArray[np.float64]:
        """Beam angles in radians, shape ``(n_beams,)``, rightmost first."""
        return np.linspace(self.fov[0], self.fov[1], self.n_beams)
