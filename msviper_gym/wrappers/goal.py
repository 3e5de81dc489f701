"""``GoalPolarObservation``: the goal as (distance, angle) in the robot's frame."""

from __future__ import annotations

import math
from typing import Any, Literal

import gymnasium as gym
import numpy as np
from gymnasium import spaces
from numpy.typing import ArrayLike, NDArray

from msviper_gym.errors import unknown_name_message
from msviper_gym.layout import FeatureLayout
from msviper_gym.wrappers import _kernels
from msviper_gym.wrappers._spaces import ObservationSpaceError, box_entry, dict_key

__all__ = ["GOAL_FORMATS", "GoalPolarObservation", "goal_distance_bound", "goal_to_polar"]

#: Goal encodings the goal wrapper (and the feature stack) accept.
GOAL_FORMATS = ("polar", "cartesian")


def check_goal_format(goal_format: str, where: str) -> bool:
    """Validate ``goal_format``; return True for ``"cartesian"``."""
    if goal_format not in GOAL_FORMATS:
        raise ObservationSpaceError(
            unknown_name_message("goal_format", goal_format, GOAL_FORMATS, where=where)
        )
    return goal_format == "cartesian"


def check_max_distance(max_distance: float | None, where: str) -> float:
    """Validate ``max_distance``; ``None`` becomes ``inf``."""
    if max_distance is None:
        return math.inf
    value = float(max_distance)
    if not value > 0:
        raise ObservationSpaceError(
            f"{where}: max_distance must be > 0 or None, got {max_distance}"
        )
    return value


def as_goal_array(goals: ArrayLike) -> NDArray[np.floating]:
    """``goals`` as a C-contiguous float32/float64 array."""
    a = np.asarray(goals)
    if a.dtype != np.float32 and a.dtype != np.float64:
        a = a.astype(np.float64)
    return np.ascontiguousarray(a)


def goal_to_polar(
    goals: ArrayLike,
    goal_format: Literal["polar", "cartesian"] = "polar",
    max_distance: float | None = None,
) -> NDArray[np.float32]:
    """Polar goal features ``(distance, angle)`` of goals of shape ``(..., 2)``.

    ``"polar"`` goals ``(d, θ)`` have θ wrapped into [-π, π]; ``"cartesian"`` goals
    ``(dx, dy)`` (robot frame: x ahead, y left) become ``(hypot(dx, dy), atan2(dy, dx))``.
    The distance is then clipped into ``[0, max_distance]``. Returns float32.
    """
    cartesian = check_goal_format(goal_format, "goal_to_polar")
    limit = check_max_distance(max_distance, "goal_to_polar")
    a = as_goal_array(goals)
    if a.ndim == 0 or a.shape[-1] != 2:
        raise ObservationSpaceError(
            f"goal_to_polar: expected goals of shape (..., 2), got {a.shape}"
        )
    out = np.empty(a.shape, dtype=np.float32)
    _kernels.goal_rows(a.reshape(-1, 2), cartesian, limit, out.reshape(-1, 2))
    return out


def goal_distance_bound(space: spaces.Box, goal_format: str, max_distance: float) -> float:
    """Largest goal distance a goal from ``space`` can give, after clipping at ``max_distance``."""
    low = np.asarray(space.low, dtype=np.float64)
    high = np.asarray(space.high, dtype=np.float64)
    if goal_format == "cartesian":
        reach = math.hypot(max(abs(low[0]), abs(high[0])), max(abs(low[1]), abs(high[1])))
    else:
        reach = float(high[0])
    return min(reach, max_distance)


class GoalPolarObservation(gym.ObservationWrapper[Any, Any, Any], gym.utils.RecordConstructorArgs):
    """Give the goal as (distance, angle) in the robot's frame, checked and normalised.

    ## Description

    With ``goal_format="polar"`` the env already gives ``(distance, angle)``: the angle is
    wrapped into [-π, π] (positive = left) and the distance clipped into ``[0, max_distance]``.
    With ``goal_format="cartesian"`` the env gives the goal offset ``(dx, dy)`` in the robot
    frame (x ahead, y left), turned into ``(hypot(dx, dy), atan2(dy, dx))`` and clipped the same
    way. Clipping the distance keeps far goals from dominating a tree's splits.

    ## Observation Space

    The goal entry (``Dict[goal_key]``, or the whole observation when it is a ``Box`` of shape
    ``(2,)``) becomes ``Box([0, -π], [d_max, π], (2,), float32)`` where ``d_max`` is the
    smallest of ``max_distance`` and the largest distance the env's goal space allows.

    ## Arguments

    * ``env`` - the env to wrap.
    * ``goal_format`` - ``"polar"`` (default) or ``"cartesian"``.
    * ``max_distance`` - clip distances above this (metres); ``None`` (default) does not clip.
    * ``goal_key`` - the Dict entry of the goal (``"goal"``).

    ## Attributes

    * ``feature_layout`` - ``goal_distance``, ``goal_angle`` (group ``goal``) when the
      observation is the goal Box; ``None`` for Dict observations.

    ## Version History

    * v0: initial version.
    """

    def __init__(
        self,
        env: gym.Env[Any, Any],
        goal_format: Literal["polar", "cartesian"] = "polar",
        *,
        max_distance: float | None = None,
        goal_key: str = "goal",
    ) -> None:
        gym.utils.RecordConstructorArgs.__init__(
            self, goal_format=goal_format, max_distance=max_distance, goal_key=goal_key
        )
        gym.ObservationWrapper.__init__(self, env)
        name = type(self).__name__
        self._cartesian = check_goal_format(goal_format, name)
        self.goal_format = goal_format
        self.max_distance = max_distance
        self._limit = check_max_distance(max_distance, name)
        self.goal_key = goal_key
        inner = env.observation_space
        self._dict = isinstance(inner, spaces.Dict)
        if self._dict:
            goal_space = box_entry(
                dict_key(inner, goal_key, name), f"observation[{goal_key!r}]", name, 2
            )
        elif isinstance(inner, spaces.Box):
            goal_space = box_entry(inner, "the observation (a goal)", name, 2)
        else:
            raise ObservationSpaceError(
                f"{name}: expected a Box goal of shape (2,) or a Dict with a {goal_key!r} "
                f"entry, got {inner}"
            )
        self.distance_high = goal_distance_bound(goal_space, goal_format, self._limit)
        polar = spaces.Box(
            np.array([0.0, -np.pi], dtype=np.float32),
            np.array([self.distance_high, np.pi], dtype=np.float32),
            dtype=np.float32,
        )
        self.feature_layout: FeatureLayout | None = None
        if self._dict:
            self.observation_space = spaces.Dict(
                {k: (polar if k == goal_key else v) for k, v in inner.spaces.items()}
            )
        else:
            self.observation_space = polar
            self.feature_layout = FeatureLayout.goal(distance_high=self.distance_high)

    def observation(self, observation: Any) -> Any:
        """Convert the goal of one observation."""
        goal = observation[self.goal_key] if self._dict else observation
        out = np.empty((1, 2), dtype=np.float32)
        _kernels.goal_rows(as_goal_array(goal).reshape(1, 2), self._cartesian, self._limit, out)
        polar = out.reshape(2)
        if not self._dict:
            return polar
        return {k: (polar if k == self.goal_key else v) for k, v in observation.items()}
