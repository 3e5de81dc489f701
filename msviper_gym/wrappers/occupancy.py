"""``OccupancyGridObservation``: lidar scan → binary radial occupancy grid."""

from __future__ import annotations

from typing import Any

import gymnasium as gym
import numpy as np
from gymnasium import spaces

from msviper_gym.layout import FeatureLayout
from msviper_gym.sensors import LidarSpec
from msviper_gym.wrappers._spaces import (
    ObservationSpaceError,
    box_entry,
    dict_key,
    resolve_lidar_spec,
)
from msviper_gym.wrappers.grid import GridEncoder, GridSpec

__all__ = ["OccupancyGridObservation"]


class OccupancyGridObservation(
    gym.ObservationWrapper[Any, Any, Any], gym.utils.RecordConstructorArgs
):
    """Replace a lidar scan by its binary radial occupancy grid.

    ## Description

    Each cell of the grid is ``1`` when at least one lidar beam ends inside it and ``0``
    otherwise; cells are ordered ring-major, ``ring * n_sectors + sector``, sector 0 rightmost.
    The exact rules (edges, "no hit", readings closer than the first ring) are those of
    :mod:`msviper_gym.wrappers.grid`.

    ## Observation Space

    * The env's observation is a ``Box`` scan of shape ``(n_beams,)``: the new observation is
      ``Box(0, 1, (n_rings * n_sectors,), uint8)``.
    * The env's observation is a ``Dict`` with a ``scan_key`` entry: that entry is replaced by
      ``grid_key`` with the same Box; every other entry passes through unchanged.

    ## Arguments

    * ``env`` - the env to wrap.
    * ``grid_spec`` - rings and sectors (default :class:`~msviper_gym.wrappers.GridSpec`, the
      paper's 7 × 10).
    * ``lidar_spec`` - the lidar geometry; taken from ``env.unwrapped.lidar_spec`` when the env
      has one (an argument that contradicts it is an error), else this, else the default
      :class:`~msviper_gym.sensors.LidarSpec`.
    * ``scan_key``, ``grid_key`` - Dict keys of the scan and of the grid (``"scan"``,
      ``"grid"``).

    ## Attributes

    * ``grid_spec``, ``lidar_spec`` - the geometry in use.
    * ``feature_layout`` - a :class:`~msviper_gym.layout.FeatureLayout` of the grid (lag 0) when
      the observation is the flat grid Box; ``None`` for Dict observations.

    ## Example

    >>> env = OccupancyGridObservation(env)                               # doctest: +SKIP
    >>> env.observation_space                                             # doctest: +SKIP
    Box(0, 1, (70,), uint8)

    ## Version History

    * v0: initial version.
    """

    def __init__(
        self,
        env: gym.Env[Any, Any],
        grid_spec: GridSpec | None = None,
        *,
        lidar_spec: LidarSpec | None = None,
        scan_key: str = "scan",
        grid_key: str = "grid",
    ) -> None:
        gym.utils.RecordConstructorArgs.__init__(
            self, grid_spec=grid_spec, lidar_spec=lidar_spec, scan_key=scan_key, grid_key=grid_key
        )
        gym.ObservationWrapper.__init__(self, env)
        name = type(self).__name__
        self.grid_spec = GridSpec() if grid_spec is None else grid_spec
        self.lidar_spec = resolve_lidar_spec(env, lidar_spec, name)
        self._encoder = GridEncoder(self.lidar_spec, self.grid_spec)
        self.scan_key = scan_key
        self.grid_key = grid_key
        grid_space = spaces.Box(0, 1, (self.grid_spec.n_cells,), dtype=np.uint8)
        inner = env.observation_space
        if isinstance(inner, spaces.Dict):
            scan_space = dict_key(inner, scan_key, name)
            box_entry(scan_space, f"observation[{scan_key!r}]", name, self.lidar_spec.n_beams)
            if grid_key != scan_key and grid_key in inner.spaces:
                raise ObservationSpaceError(
                    f"{name}: the observation Dict already has a {grid_key!r} entry; "
                    f"choose another grid_key"
                )
            entries = {
                (grid_key if k == scan_key else k): (grid_space if k == scan_key else v)
                for k, v in inner.spaces.items()
            }
            self.observation_space = spaces.Dict(entries)
            self._dict = True
            self.feature_layout: FeatureLayout | None = None
        elif isinstance(inner, spaces.Box):
            box_entry(inner, "the observation (a scan)", name, self.lidar_spec.n_beams)
            self.observation_space = grid_space
            self._dict = False
            self.feature_layout = FeatureLayout.grid(self.grid_spec, self.lidar_spec, 1)
        else:
            raise ObservationSpaceError(
                f"{name}: expected a Box scan or a Dict with a {scan_key!r} entry, got {inner}"
            )

    def observation(self, observation: Any) -> Any:
        """Grid the scan of one observation."""
        if not self._dict:
            return self._encoder(observation)
        key = self.scan_key
        return {
            (self.grid_key if k == key else k): (self._encoder(v) if k == key else v)
            for k, v in observation.items()
        }
