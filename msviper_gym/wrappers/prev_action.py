"""``PreviousActionObservation``: the previous action as a float feature."""

from __future__ import annotations

from typing import Any, Literal, SupportsFloat

import gymnasium as gym
import numpy as np
from gymnasium import spaces

from msviper_gym.actions import STOP_ACTION
from msviper_gym.errors import did_you_mean, unknown_name_message
from msviper_gym.layout import FeatureLayout, get_feature_layout
from msviper_gym.wrappers._spaces import ObservationSpaceError, box_entry, discrete_bounds

__all__ = ["PREV_ACTION_SOURCES", "PreviousActionObservation", "default_reset_action"]

#: Where :class:`PreviousActionObservation` takes the previous action from.
PREV_ACTION_SOURCES = ("auto", "observation", "track")


def default_reset_action(action_space: spaces.Discrete) -> int:
    """The "previous action" at reset: the stop action (3) when the space has it, else its first."""
    start, last = int(action_space.start), int(action_space.start) + int(action_space.n) - 1
    return STOP_ACTION if start <= STOP_ACTION <= last else start


def prev_action_plan(
    env: gym.Env[Any, Any],
    key: str,
    source: str,
    reset_action: int | None,
    where: str,
) -> tuple[bool, tuple[int, int], int]:
    """Decide how to get the previous action of ``env``.

    Returns ``(track, (first, last), reset_action)``: whether to track the actions passed to
    ``step`` (else read ``observation[key]``), the bounds of the action ids, and the action
    reported at reset when tracking.
    """
    if source not in PREV_ACTION_SOURCES:
        raise ObservationSpaceError(
            unknown_name_message("source", source, PREV_ACTION_SOURCES, where=where)
        )
    inner = env.observation_space
    present = isinstance(inner, spaces.Dict) and key in inner.spaces
    if source == "observation" and not present:
        keys = list(inner.spaces) if isinstance(inner, spaces.Dict) else []
        raise ObservationSpaceError(
            f"{where}: source='observation' but the observation has no {key!r} entry"
            + (f"; it has {keys}." + did_you_mean(key, keys) if keys else f" (it is {inner})")
        )
    track = source == "track" or not present
    if not track:
        entry = inner.spaces[key]  # type: ignore[union-attr]
        if isinstance(entry, spaces.Discrete):
            return False, discrete_bounds(entry, f"observation[{key!r}]", where), 0
        if isinstance(entry, spaces.Box) and int(np.prod(entry.shape)) == 1:
            lo, hi = float(np.min(entry.low)), float(np.max(entry.high))
            return False, (lo, hi), 0  # type: ignore[return-value]
        raise ObservationSpaceError(
            f"{where}: expected observation[{key!r}] to be a Discrete or a one-entry Box, "
            f"got {entry}"
        )
    if not isinstance(env.action_space, spaces.Discrete):
        raise ObservationSpaceError(
            f"{where}: tracking the previous action needs a Discrete action space, got "
            f"{env.action_space}"
        )
    bounds = discrete_bounds(env.action_space, "the action space", where)
    if reset_action is None:
        reset_action = default_reset_action(env.action_space)
    if not bounds[0] <= int(reset_action) <= bounds[1]:
        raise ObservationSpaceError(
            f"{where}: reset_action={reset_action} is not in the action space {env.action_space}"
        )
    return True, bounds, int(reset_action)


class PreviousActionObservation(gym.Wrapper[Any, Any, Any, Any], gym.utils.RecordConstructorArgs):
    """Add the previous action (its id, as a float) to the observation.

    ## Description

    When the env's ``Dict`` observation already has a ``key`` entry (a ``Discrete`` or a
    one-entry ``Box``), that entry is turned into a float feature. Otherwise the wrapper
    remembers the action passed to each ``step`` and reports it at the next observation; at
    reset it reports ``reset_action`` (default: the stop action, id 3, when the action space has
    it, else the first action), as the robot stood still before the episode.

    ## Observation Space

    * ``Dict``: entry ``key`` is (added or replaced by) ``Box(first, last, (1,), float32)`` where
      ``first``/``last`` are the smallest and largest action id.
    * 1-D ``Box`` of ``n`` entries (tracking only): ``Box`` of ``n + 1`` float32 entries, the
      previous action last.

    ## Arguments

    * ``env`` - the env to wrap.
    * ``key`` - Dict entry of the previous action (``"prev_action"``).
    * ``source`` - ``"auto"`` (default: the observation's entry when there is one, else
      tracking), ``"observation"`` or ``"track"``.
    * ``reset_action`` - the action reported at reset when tracking.

    ## Attributes

    * ``feature_layout`` - for a Box observation, the inner layout plus ``prev_action`` (when
      the inner env has one); ``None`` otherwise.

    ## Version History

    * v0: initial version.
    """

    def __init__(
        self,
        env: gym.Env[Any, Any],
        *,
        key: str = "prev_action",
        source: Literal["auto", "observation", "track"] = "auto",
        reset_action: int | None = None,
    ) -> None:
        gym.utils.RecordConstructorArgs.__init__(
            self, key=key, source=source, reset_action=reset_action
        )
        gym.Wrapper.__init__(self, env)
        name = type(self).__name__
        self.key = key
        self.track, self.action_bounds, self.reset_action = prev_action_plan(
            env, key, source, reset_action, name
        )
        entry = spaces.Box(
            np.float32(self.action_bounds[0]),
            np.float32(self.action_bounds[1]),
            (1,),
            dtype=np.float32,
        )
        inner = env.observation_space
        self._dict = isinstance(inner, spaces.Dict)
        self.feature_layout: FeatureLayout | None = None
        if self._dict:
            entries = dict(inner.spaces)
            entries[key] = entry
            self.observation_space = spaces.Dict(entries)
        elif isinstance(inner, spaces.Box):
            box_entry(inner, "the observation", name)
            self.observation_space = spaces.Box(
                np.append(inner.low, entry.low).astype(np.float32),
                np.append(inner.high, entry.high).astype(np.float32),
                dtype=np.float32,
            )
            inner_layout = get_feature_layout(env)
            if inner_layout is not None:
                self.feature_layout = inner_layout + FeatureLayout.prev_action(
                    bounds=self.action_bounds
                )
        else:
            raise ObservationSpaceError(
                f"{name}: expected a Dict or a 1-D Box observation, got {inner}"
            )
        self._prev = float(self.reset_action)

    def reset(
        self, *, seed: int | None = None, options: dict[str, Any] | None = None
    ) -> tuple[Any, dict[str, Any]]:
        """Reset the env; when tracking, the previous action becomes ``reset_action``."""
        obs, info = self.env.reset(seed=seed, options=options)
        self._prev = float(self.reset_action)
        return self._output(obs), info

    def step(self, action: Any) -> tuple[Any, SupportsFloat, bool, bool, dict[str, Any]]:
        """Step the env; when tracking, remember ``action`` for the next observation."""
        obs, reward, terminated, truncated, info = self.env.step(action)
        self._prev = float(np.asarray(action).reshape(()))
        return self._output(obs), reward, terminated, truncated, info

    def _output(self, obs: Any) -> Any:
        if not self.track:
            value = np.asarray(obs[self.key], dtype=np.float32).reshape(1)
        else:
            value = np.array([self._prev], dtype=np.float32)
        if self._dict:
            out = dict(obs)
            out[self.key] = value
            return out
        return np.append(np.asarray(obs, dtype=np.float32), value)
