"""Helpers the observation wrappers share: space checks, Dict keys, the lidar spec of an env."""

from __future__ import annotations

from typing import Any

import gymnasium as gym
from gymnasium import spaces

from msviper_gym.errors import MsviperError, unknown_name_message
from msviper_gym.sensors import LidarSpec

__all__ = [
    "LidarSpecMismatchError",
    "ObservationSpaceError",
    "box_entry",
    "dict_key",
    "discrete_bounds",
    "resolve_lidar_spec",
]


class ObservationSpaceError(MsviperError, ValueError):
    """An env whose observation space a wrapper cannot work with (wrong type, key or shape)."""


class LidarSpecMismatchError(MsviperError, ValueError):
    """A ``lidar_spec=`` argument that contradicts the ``lidar_spec`` the env itself declares."""


def dict_key(space: spaces.Dict, key: str, wrapper: str) -> spaces.Space[Any]:
    """The sub-space ``space[key]``, or an error naming the keys there are."""
    if key not in space.spaces:
        keys = list(space.spaces)
        raise ObservationSpaceError(
            unknown_name_message("observation Dict key", key, keys, where=wrapper)
        )
    return space.spaces[key]


def box_entry(
    space: spaces.Space[Any], what: str, wrapper: str, size: int | None = None
) -> spaces.Box:
    """``space`` checked to be a 1-D Box (of ``size`` entries when given)."""
    if not isinstance(space, spaces.Box) or len(space.shape) != 1:
        raise ObservationSpaceError(
            f"{wrapper}: expected {what} to be a 1-D gymnasium.spaces.Box, got {space}"
        )
    if size is not None and space.shape[0] != size:
        raise ObservationSpaceError(
            f"{wrapper}: expected {what} to have shape ({size},), got {space.shape}"
        )
    return space


def discrete_bounds(space: spaces.Space[Any], what: str, wrapper: str) -> tuple[int, int]:
    """``(first, last)`` action id of a Discrete space."""
    if not isinstance(space, spaces.Discrete):
        raise ObservationSpaceError(
            f"{wrapper}: expected {what} to be a gymnasium.spaces.Discrete, got {space}"
        )
    start = int(space.start)
    return start, start + int(space.n) - 1


def resolve_lidar_spec(
    env: gym.Env[Any, Any], lidar_spec: LidarSpec | None, wrapper: str
) -> LidarSpec:
    """The lidar geometry to use for ``env``.

    The unwrapped env's ``lidar_spec`` attribute wins; an explicit argument must agree with it.
    Without either, the default :class:`LidarSpec` (the paper's lidar).
    """
    declared = getattr(env.unwrapped, "lidar_spec", None)
    if declared is not None and not isinstance(declared, LidarSpec):
        raise ObservationSpaceError(
            f"{wrapper}: env.unwrapped.lidar_spec must be a LidarSpec, got {declared!r}"
        )
    if declared is not None and lidar_spec is not None and declared != lidar_spec:
        raise LidarSpecMismatchError(
            f"{wrapper}: lidar_spec={lidar_spec} contradicts the env's own "
            f"lidar_spec={declared}; leave the argument out to use the env's"
        )
    if declared is not None:
        return declared
    return LidarSpec() if lidar_spec is None else lidar_spec
