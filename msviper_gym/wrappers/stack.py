"""``FeatureStack``: the paper's navigation features for a batch of envs, stateful and fast.

This is the one implementation of the navigation feature vector. The single-env
:class:`~msviper_gym.wrappers.NavigationFeatureObservation` is a ``FeatureStack`` of one env,
the vector wrapper a ``FeatureStack`` of ``num_envs``, and a batched env can own one directly::

    stack = FeatureStack(num_envs, lidar_spec, grid_spec, history=3, n_actions=6)
    obs = stack.reset(None, scans, goals, prev_actions)          # (N, 213) float32
    obs = stack.step(scans, goals, prev_actions)                 # every env advanced one step
    obs = stack.step(scans, goals, prev_actions, reset_mask=done)  # rows in done start over
    obs = stack.reset([2, 5], scans_2_5, goals_2_5, prev_2_5)    # partial reset, others untouched

Row layout (``feature_layout`` has the names): ``[grid lag 0 | lag 1 | … | lag history-1 |
goal distance | goal angle | previous action]``, each grid ring-major. A reset fills every lag
with the new grid (see :class:`~msviper_gym.wrappers.GridHistoryObservation` for why).
"""

from __future__ import annotations

import math
from typing import Literal

import numpy as np
from gymnasium import spaces
from numpy.typing import ArrayLike, NDArray

from msviper_gym.errors import MsviperError
from msviper_gym.layout import FeatureLayout
from msviper_gym.sensors import LidarSpec
from msviper_gym.wrappers import _kernels
from msviper_gym.wrappers.goal import as_goal_array, check_goal_format, check_max_distance
from msviper_gym.wrappers.grid import GridEncoder, GridSpec

__all__ = ["BatchShapeError", "FeatureStack"]


class BatchShapeError(MsviperError, ValueError):
    """Inputs to :class:`FeatureStack` whose shapes do not match the stack or each other."""


class FeatureStack:
    """Stateful builder of the navigation feature vectors of ``num_envs`` envs.

    Parameters
    ----------
    num_envs:
        Number of rows (envs) in the batch.
    lidar_spec:
        Geometry of the scans (default :class:`~msviper_gym.sensors.LidarSpec`).
    grid_spec:
        Rings and sectors of the grid (default :class:`~msviper_gym.wrappers.GridSpec`).
    history:
        Number of grids kept, lag 0 (current) first (default 3).
    goal_format:
        ``"polar"`` goals are ``(distance, angle)``; ``"cartesian"`` goals are ``(dx, dy)`` in
        the robot frame (x ahead, y left). Both give polar features.
    max_goal_distance:
        Clip goal distances above this (metres); ``None`` does not clip.
    goal_distance_high:
        Largest goal distance the inputs can have, for the observation bounds (default: unknown,
        ``inf``; ``max_goal_distance`` caps it).
    n_actions, action_bounds:
        The previous-action ids are ``0 .. n_actions - 1``, or ``action_bounds = (first, last)``
        (give at most one); used for the observation bounds only.

    Attributes
    ----------
    feature_layout:
        :class:`~msviper_gym.layout.FeatureLayout` of a row.
    single_observation_space:
        ``Box`` of one row, float32, with the layout's bounds.
    observation_space:
        ``Box`` of the whole ``(num_envs, n_features)`` batch.
    n_features:
        Length of a row (213 with the defaults).
    """

    def __init__(
        self,
        num_envs: int,
        lidar_spec: LidarSpec | None = None,
        grid_spec: GridSpec | None = None,
        history: int = 3,
        *,
        goal_format: Literal["polar", "cartesian"] = "polar",
        max_goal_distance: float | None = None,
        goal_distance_high: float | None = None,
        n_actions: int | None = None,
        action_bounds: tuple[int, int] | None = None,
    ) -> None:
        name = type(self).__name__
        if (
            isinstance(num_envs, bool)
            or not isinstance(num_envs, (int, np.integer))
            or num_envs < 1
        ):
            raise BatchShapeError(f"{name}: num_envs must be an int >= 1, got {num_envs!r}")
        if isinstance(history, bool) or not isinstance(history, (int, np.integer)) or history < 1:
            raise BatchShapeError(f"{name}: history must be an int >= 1, got {history!r}")
        if n_actions is not None and action_bounds is not None:
            raise BatchShapeError(f"{name}: give n_actions or action_bounds, not both")
        if n_actions is not None:
            if int(n_actions) < 1:
                raise BatchShapeError(f"{name}: n_actions must be >= 1, got {n_actions}")
            action_bounds = (0, int(n_actions) - 1)
        self.num_envs = int(num_envs)
        self.history = int(history)
        self.encoder = GridEncoder(lidar_spec, grid_spec)
        self.lidar_spec = self.encoder.lidar_spec
        self.grid_spec = self.encoder.grid_spec
        self.goal_format = goal_format
        self._cartesian = check_goal_format(goal_format, name)
        self.max_goal_distance = max_goal_distance
        self._limit = check_max_distance(max_goal_distance, name)
        high = math.inf if goal_distance_high is None else float(goal_distance_high)
        self.action_bounds = action_bounds
        self.feature_layout = FeatureLayout.navigation(
            self.grid_spec,
            self.history,
            self.lidar_spec,
            goal_distance_high=min(high, self._limit),
            prev_action_bounds=action_bounds,
        )
        self.n_features = len(self.feature_layout)
        self.n_cells = self.grid_spec.n_cells
        low, hi = (b.astype(np.float32) for b in self.feature_layout.bounds())
        self.single_observation_space = spaces.Box(low, hi, dtype=np.float32)
        self.observation_space = spaces.Box(
            np.tile(low, (self.num_envs, 1)), np.tile(hi, (self.num_envs, 1)), dtype=np.float32
        )
        self._obs = np.zeros((self.num_envs, self.n_features), dtype=np.float32)
        self._all_rows = np.arange(self.num_envs, dtype=np.int64)
        self._no_reset = np.zeros(self.num_envs, dtype=np.bool_)
        self._all_reset = np.ones(self.num_envs, dtype=np.bool_)

    # ------------------------------------------------------------------ public API
    @property
    def observation(self) -> NDArray[np.float32]:
        """A copy of the current ``(num_envs, n_features)`` features."""
        return self._obs.copy()

    def reset(
        self,
        env_indices: ArrayLike | None,
        scans: ArrayLike,
        goals: ArrayLike,
        prev_actions: ArrayLike,
        *,
        copy: bool = True,
    ) -> NDArray[np.float32]:
        """Start the envs ``env_indices`` over; the other rows are left as they are.

        Parameters
        ----------
        env_indices:
            Rows to reset: ``None`` (all), a sequence of ints, or a boolean mask of length
            ``num_envs``.
        scans, goals, prev_actions:
            The reset observations of those rows, in the order of ``env_indices``: shapes
            ``(k, n_beams)``, ``(k, 2)`` and ``(k,)``.
        copy:
            Return a copy (default) or the internal buffer, which the next call overwrites.

        Returns
        -------
        numpy.ndarray
            The features of all ``num_envs`` rows, float32 ``(num_envs, n_features)``.
        """
        rows = self._rows(env_indices)
        flags = self._all_reset if rows.shape[0] == self.num_envs else np.ones(rows.shape[0], bool)
        self._update(rows, flags, scans, goals, prev_actions)
        return self._obs.copy() if copy else self._obs

    def step(
        self,
        scans: ArrayLike,
        goals: ArrayLike,
        prev_actions: ArrayLike,
        *,
        reset_mask: ArrayLike | None = None,
        copy: bool = True,
    ) -> NDArray[np.float32]:
        """Advance every row by one step (rows in ``reset_mask`` start over instead).

        Parameters
        ----------
        scans, goals, prev_actions:
            The new observations of all rows: ``(num_envs, n_beams)``, ``(num_envs, 2)``,
            ``(num_envs,)``.
        reset_mask:
            Optional boolean ``(num_envs,)``: rows whose observation is a reset observation
            (autoreset); their history is refilled instead of shifted.
        copy:
            Return a copy (default) or the internal buffer, which the next call overwrites.

        Returns
        -------
        numpy.ndarray
            float32 ``(num_envs, n_features)``.
        """
        if reset_mask is None:
            flags = self._no_reset
        else:
            flags = np.asarray(reset_mask, dtype=np.bool_).reshape(-1)
            if flags.shape[0] != self.num_envs:
                raise BatchShapeError(
                    f"reset_mask has {flags.shape[0]} entries; expected num_envs={self.num_envs}"
                )
        self._update(self._all_rows, flags, scans, goals, prev_actions)
        return self._obs.copy() if copy else self._obs

    def __repr__(self) -> str:
        return (
            f"FeatureStack(num_envs={self.num_envs}, n_features={self.n_features}, "
            f"history={self.history}, grid_spec={self.grid_spec}, lidar_spec={self.lidar_spec})"
        )

    # ------------------------------------------------------------------ internals
    def _rows(self, env_indices: ArrayLike | None) -> NDArray[np.int64]:
        if env_indices is None:
            return self._all_rows
        idx = np.asarray(env_indices)
        if idx.dtype == np.bool_:
            if idx.shape != (self.num_envs,):
                raise BatchShapeError(
                    f"a boolean env_indices mask must have shape ({self.num_envs},), got {idx.shape}"
                )
            return np.flatnonzero(idx).astype(np.int64)
        idx = idx.reshape(-1)
        if idx.size and not np.issubdtype(idx.dtype, np.integer):
            raise BatchShapeError(f"env_indices must be ints or a boolean mask, got {idx.dtype}")
        idx = idx.astype(np.int64)
        if idx.size and (idx.min() < 0 or idx.max() >= self.num_envs):
            raise BatchShapeError(
                f"env_indices {idx.tolist()} out of range; expected 0 <= index < {self.num_envs}"
            )
        if np.unique(idx).size != idx.size:
            raise BatchShapeError(f"env_indices {idx.tolist()} repeat an index")
        return idx

    def _update(
        self,
        rows: NDArray[np.int64],
        flags: NDArray[np.bool_],
        scans: ArrayLike,
        goals: ArrayLike,
        prev_actions: ArrayLike,
    ) -> None:
        k = rows.shape[0]
        s = self.encoder.as_scans(scans)
        g = as_goal_array(goals)
        p = np.asarray(prev_actions)
        if p.dtype.kind in "iu":
            p = p.astype(np.float64)
        if s.ndim != 2 or s.shape[0] != k:
            raise BatchShapeError(
                f"scans have shape {s.shape}; expected ({k}, {self.lidar_spec.n_beams})"
            )
        if g.shape != (k, 2):
            raise BatchShapeError(f"goals have shape {g.shape}; expected ({k}, 2)")
        if p.dtype.kind not in "iuf" or p.size != k:
            raise BatchShapeError(
                f"prev_actions have shape {p.shape} and dtype {p.dtype}; expected ({k},) numbers"
            )
        lower, upper = self.encoder.tables(s.dtype)
        _kernels.stack_update(
            rows,
            flags,
            s,
            g,
            p.reshape(k),
            self._obs,
            self.encoder.starts,
            lower,
            upper,
            self.encoder.clamp,
            self.history,
            self._cartesian,
            self._limit,
        )
