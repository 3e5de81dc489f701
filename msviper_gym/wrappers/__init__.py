"""Observation wrappers: lidar scan → the paper's 213-feature navigation state.

Each wrapper is usable alone, on any env with a suitable observation (not only ours):

* :class:`OccupancyGridObservation` - scan (a Box, or ``Dict["scan"]``) → binary radial grid;
* :class:`GridHistoryObservation` - the last ``history`` grids, lag 0 (current) first;
* :class:`GoalPolarObservation` - goal as (distance, angle), from polar or Cartesian goals;
* :class:`PreviousActionObservation` - the previous action as a float feature;
* :class:`NavigationFeatureObservation` - all of the above flattened into one float32 vector
  with a :class:`~msviper_gym.layout.FeatureLayout` (213 features by default), and
  :class:`NavigationFeatureVectorObservation` for vector envs.

Batched envs build the same vectors with :class:`FeatureStack`; :func:`scan_to_grid` and
:class:`GridEncoder` are the pure scan → grid functions. The conventions (ring edges, sector
order, cell order ``ring * n_sectors + sector``) are in :mod:`msviper_gym.wrappers.grid`.
"""

from __future__ import annotations

from msviper_gym.layout import FeatureLayout, get_feature_layout
from msviper_gym.wrappers._spaces import LidarSpecMismatchError, ObservationSpaceError
from msviper_gym.wrappers.goal import GoalPolarObservation, goal_to_polar
from msviper_gym.wrappers.grid import (
    GridEncoder,
    GridSpec,
    GridSpecError,
    ScanShapeError,
    scan_to_grid,
)
from msviper_gym.wrappers.history import GridHistoryObservation
from msviper_gym.wrappers.navigation import (
    NavigationFeatureObservation,
    NavigationFeatureVectorObservation,
)
from msviper_gym.wrappers.occupancy import OccupancyGridObservation
from msviper_gym.wrappers.prev_action import PreviousActionObservation
from msviper_gym.wrappers.stack import BatchShapeError, FeatureStack

__all__ = [
    "BatchShapeError",
    "FeatureLayout",
    "FeatureStack",
    "GoalPolarObservation",
    "GridEncoder",
    "GridHistoryObservation",
    "GridSpec",
    "GridSpecError",
    "LidarSpecMismatchError",
    "NavigationFeatureObservation",
    "NavigationFeatureVectorObservation",
    "ObservationSpaceError",
    "OccupancyGridObservation",
    "PreviousActionObservation",
    "ScanShapeError",
    "get_feature_layout",
    "goal_to_polar",
    "scan_to_grid",
]
