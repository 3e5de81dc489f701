"""Flatten any flattenable observation into the 1-D float vector a decision tree reads, and name
its features.

:class:`FlatObservation` is Gymnasium's ``gymnasium.spaces.flatten`` as a wrapper that also
carries a :class:`~msviper_gym.layout.FeatureLayout` (``feature_layout``), so the distiller,
the tree file and the detectors know each feature by name. It accepts a Box of any shape
(flattened in C order: a ``(5, 5)`` Kinematics table becomes 25 features, row by row) and a
Dict or Tuple of Boxes, Discretes, MultiBinaries and MultiDiscretes; a space that Gymnasium
cannot flatten into a Box (a ``Sequence``, a ``Graph``), or a ``Text`` (Gymnasium flattens it
into character indices, which a threshold cannot read as numbers), is refused with one line
naming it and where it sits. A Dict's features are named after its keys when nothing else names
them: entry ``i`` of key ``k``'s flattened part is ``k[i]`` (a Discrete is one-hot, so
``mode[2]`` is "mode is 2"; nested keys are joined by dots, ``arm.joint[0]``), in group ``k``.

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
from msviper_gym.layout import Feature, FeatureLayout, get_feature_layout

__all__ = ["FlatObservation", "dict_layout", "flat_space", "is_flat_box", "space_name"]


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


_FLAT_PARTS = (spaces.Box, spaces.Discrete, spaces.MultiBinary, spaces.MultiDiscrete)


def _unflattenable(space: Any, path: str = "") -> tuple[str, Any] | None:
    """``(where, subspace)`` of the first part of ``space`` a tree cannot read as numbers."""
    if isinstance(space, spaces.Dict):
        for key, sub in space.spaces.items():
            found = _unflattenable(sub, f"{path}[{key!r}]")
            if found:
                return found
        return None
    if isinstance(space, spaces.Tuple):
        for j, sub in enumerate(space.spaces):
            found = _unflattenable(sub, f"{path}[{j}]")
            if found:
                return found
        return None
    return None if isinstance(space, _FLAT_PARTS) else (path, space)


def flat_space(space: Any) -> spaces.Box:
    """``gymnasium.spaces.flatten_space(space)`` as a float32 Box, or a one-line
    :class:`~msviper_gym.errors.SpaceMismatchError` naming the part that cannot be flattened
    (a ``Sequence``, ``Graph`` or ``Text``, at any depth of a Dict or Tuple)."""
    try:
        flat = spaces.flatten_space(space)
    except NotImplementedError:
        flat = None
    bad = _unflattenable(space)
    if not isinstance(flat, spaces.Box) or bad is not None:
        where = ""
        if bad is not None and bad[0]:
            where = f" (its part {bad[0]} is a {type(bad[1]).__name__})"
        raise SpaceMismatchError(
            f"the observation space {space_name(space)}{where} cannot be flattened into a Box of "
            "numbers (a tree needs a vector of numbers; Sequence, Graph and spaces holding them "
            "have no fixed length, and Text flattens into character indices); expected a Box, "
            "or a Dict/Tuple of Box, Discrete, MultiBinary, MultiDiscrete"
        )
    return spaces.Box(flat.low.astype(np.float32), flat.high.astype(np.float32), dtype=np.float32)


def dict_layout(space: Any) -> FeatureLayout | None:
    """The layout of a flattened Dict observation named after its keys (module docstring), or
    ``None`` when ``space`` is not a Dict.

    >>> space = spaces.Dict({"pos": spaces.Box(-1, 1, (2,)), "mode": spaces.Discrete(2)})
    >>> dict_layout(space).names
    ('mode[0]', 'mode[1]', 'pos[0]', 'pos[1]')
    """
    if not isinstance(space, spaces.Dict):
        return None
    features: list[Feature] = []

    def walk(sub: Any, prefix: str, group: str) -> None:
        if isinstance(sub, spaces.Dict):
            for key, inner in sub.spaces.items():
                walk(inner, f"{prefix}.{key}" if prefix else str(key), group or str(key))
        elif isinstance(sub, spaces.Tuple):
            for j, inner in enumerate(sub.spaces):
                walk(inner, f"{prefix}.{j}", group)
        else:
            features.extend(
                Feature(name=f"{prefix}[{i}]", group=group)
                for i in range(int(spaces.flatdim(sub)))
            )

    walk(space, "", "")
    return FeatureLayout(features)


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

    Without either, the inner env's own ``feature_layout`` is kept when it still fits, else a
    Dict observation is named after its keys (:func:`dict_layout`), else ``feature_layout`` is
    ``None`` (a tree then names the features ``x[0]``, ``x[1]``, ...).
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
        if layout is None:
            layout = dict_layout(env.observation_space)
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
