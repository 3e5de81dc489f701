"""Flatten any flattenable observation into the 1-D float vector a decision tree reads, and name
its features.

:class:`FlatObservation` is Gymnasium's ``gymnasium.spaces.flatten`` as a wrapper that also
carries a :class:`~msviper_gym.layout.FeatureLayout` (``feature_layout``), so the distiller,
the tree file and the detectors know each feature by name. It accepts a Box of any shape
(flattened in C order: a ``(5, 5)`` Kinematics table becomes 25 features, row by row) and a
Dict or Tuple of Boxes, Discretes, MultiBinaries and MultiDiscretes; a space that Gymnasium
cannot flatten into a Box (a ``Sequence``, a ``Graph``) is refused with one line naming it.

>>> import gymnasium as gym
>>> env = FlatObservation(gym.make("CartPole-v1"), feature_names=["x", "v", "theta", "omega"])
>>> env.observation_space.shape, env.feature_layout.names[2]
((4,), 'theta')
"""

from __future__ import annotations

from collections.abc import Sequence
from typing import Any

import gymnasium as gym
import numpy as np
from gymnasium import spaces
from numpy.typing import NDArray

from msviper_gym.errors import SpaceMismatchError
from msviper_gym.layout import FeatureLayout, get_feature_layout

__all__ = ["FlatObservation", "flat_space", "is_flat_box", "space_name"]


def space_name(space: Any) -> str:
    """A space in a few words (its kind and shape, never its bounds)."""
    if isinstance(space, spaces.Discrete):
        return f"Discrete({int(space.n)})"
    if isinstance(space, spaces.Box):
        return f"Box(shape={space.shape}, dtype={space.dtype})"
    if isinstance(space, spaces.Dict):
        return "Dict(" + ", ".join(f"{k!r}: {space_name(v)}" for k, v in space.spaces.items()) + ")"
    if isinstance(space, spaces.Tuple):
        return "Tuple(" + ", ".join(space_name(v) for v in space.spaces) + ")"
    return type(space).__name__


def is_flat_box(space: Any) -> bool:
    """Whether ``space`` is already what a tree reads: a 1-D Box."""
    return isinstance(space, spaces.Box) and len(space.shape) == 1


def flat_space(space: Any) -> spaces.Box:
    """``gymnasium.spaces.flatten_space(space)`` as a float32 Box, or a one-line
    :class:`~msviper_gym.errors.SpaceMismatchError` naming the part that cannot be flattened."""
    try:
        flat = spaces.flatten_space(space)
    except NotImplementedError:
        flat = None
    if not isinstance(flat, spaces.Box):
        raise SpaceMismatchError(
            f"the observation space {space_name(space)} cannot be flattened into a Box (a tree "
            "needs a vector of numbers; Sequence, Graph and spaces holding them have no fixed "
            "length); expected a Box, or a Dict/Tuple of Box, Discrete, MultiBinary, MultiDiscrete"
        )
    return spaces.Box(flat.low.astype(np.float32), flat.high.astype(np.float32), dtype=np.float32)


class FlatObservation(gym.ObservationWrapper):
    """Observations flattened with ``gymnasium.spaces.flatten`` into a float32 vector.

    Parameters
    ----------
    env:
        Any env whose observation space Gymnasium can flatten into a Box.
    layout:
        The layout of the flat vector (one feature per entry).
    feature_names:
        Instead of ``layout``: one name per entry (group ``"obs"``).

    Without either, the inner env's own ``feature_layout`` is kept when it still fits, else
    ``feature_layout`` is ``None`` (a tree then names the features ``x[0]``, ``x[1]``, ...).
    The original space is ``original_observation_space``.
    """

    def __init__(
        self,
        env: gym.Env,
        *,
        layout: FeatureLayout | None = None,
        feature_names: Sequence[str] | None = None,
    ) -> None:
        super().__init__(env)
        if layout is not None and feature_names is not None:
            raise SpaceMismatchError("give layout or feature_names, not both")
        self.original_observation_space = env.observation_space
        self.observation_space = flat_space(env.observation_space)
        n = int(self.observation_space.shape[0])
        if feature_names is not None:
            layout = FeatureLayout.from_names(list(feature_names), "obs")
        if layout is None:
            inner = get_feature_layout(env)
            layout = inner if inner is not None and len(inner) == n else None
        if layout is not None and len(layout) != n:
            raise SpaceMismatchError(
                f"the feature layout names {len(layout)} features, but the flattened observation "
                f"of {space_name(env.observation_space)} has {n}; expected one name per entry"
            )
        self.feature_layout: FeatureLayout | None = layout

    def observation(self, observation: Any) -> NDArray[np.float32]:
        """The flat float32 vector of ``observation``."""
        return np.asarray(
            spaces.flatten(self.original_observation_space, observation), dtype=np.float32
        )
