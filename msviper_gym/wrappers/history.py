"""``GridHistoryObservation``: the last ``history`` occupancy grids, lag 0 first."""

from __future__ import annotations

from typing import Any, SupportsFloat

import gymnasium as gym
import numpy as np
from gymnasium import spaces

from msviper_gym.layout import FeatureLayout, get_feature_layout
from msviper_gym.wrappers._spaces import ObservationSpaceError, box_entry, dict_key

__all__ = ["GridHistoryObservation"]


class GridHistoryObservation(gym.Wrapper[Any, Any, Any, Any], gym.utils.RecordConstructorArgs):
    """Stack the current grid with the grids of the previous ``history - 1`` steps.

    ## Description

    The grid (or any 1-D Box feature vector) of the last ``history`` steps, flattened lag-major:
    ``[lag 0 | lag 1 | ... | lag history-1]``, where lag 0 is the current step's grid and lag
    ``l`` the grid ``l`` steps earlier. With the default 70-cell grid and ``history=3`` the
    cell (lag, ring, sector) is entry ``lag * 70 + ring * 10 + sector``.

    **At reset** every lag holds the first grid, as if the robot and the world had been still
    before the episode began. Zeros would be the other choice, but they would tell the policy
    (and the paper's freezing and oscillation detectors, which look for cells that change across
    lags) that every obstacle in view had just appeared.

    ## Observation Space

    * A 1-D ``Box`` of ``n`` entries becomes a ``Box`` of ``history * n`` entries, same dtype,
      the bounds repeated per lag.
    * A ``Dict`` has its ``key`` entry (default ``"grid"``) stacked the same way; the other
      entries pass through.

    ## Arguments

    * ``env`` - the env to wrap, typically an
      :class:`~msviper_gym.wrappers.OccupancyGridObservation`.
    * ``history`` - number of steps kept (default 3, the paper's).
    * ``key`` - the Dict entry to stack.

    ## Attributes

    * ``feature_layout`` - the inner env's layout repeated per lag, when the observation is a
      flat Box and the inner env has a layout; else ``None``.

    ## Version History

    * v0: initial version.
    """

    def __init__(self, env: gym.Env[Any, Any], history: int = 3, *, key: str = "grid") -> None:
        gym.utils.RecordConstructorArgs.__init__(self, history=history, key=key)
        gym.Wrapper.__init__(self, env)
        name = type(self).__name__
        if isinstance(history, bool) or not isinstance(history, (int, np.integer)) or history < 1:
            raise ObservationSpaceError(f"{name}: history must be an int >= 1, got {history!r}")
        self.history = int(history)
        self.key = key
        inner = env.observation_space
        self._dict = isinstance(inner, spaces.Dict)
        if self._dict:
            entry = box_entry(dict_key(inner, key, name), f"observation[{key!r}]", name)
        elif isinstance(inner, spaces.Box):
            entry = box_entry(inner, "the observation", name)
        else:
            raise ObservationSpaceError(
                f"{name}: expected a 1-D Box or a Dict with a {key!r} entry, got {inner}"
            )
        stacked = spaces.Box(
            np.tile(entry.low, self.history), np.tile(entry.high, self.history), dtype=entry.dtype
        )
        self._buffer = np.zeros((self.history, entry.shape[0]), dtype=entry.dtype)
        self.feature_layout: FeatureLayout | None = None
        if self._dict:
            self.observation_space = spaces.Dict(
                {k: (stacked if k == key else v) for k, v in inner.spaces.items()}
            )
        else:
            self.observation_space = stacked
            inner_layout = get_feature_layout(env)
            if inner_layout is not None:
                self.feature_layout = inner_layout.stacked(self.history)

    def reset(
        self, *, seed: int | None = None, options: dict[str, Any] | None = None
    ) -> tuple[Any, dict[str, Any]]:
        """Reset the env and fill every lag with its first grid."""
        obs, info = self.env.reset(seed=seed, options=options)
        self._buffer[:] = self._entry(obs)
        return self._output(obs), info

    def step(self, action: Any) -> tuple[Any, SupportsFloat, bool, bool, dict[str, Any]]:
        """Step the env, shift every lag by one and put the new grid at lag 0."""
        obs, reward, terminated, truncated, info = self.env.step(action)
        self._buffer[1:] = self._buffer[:-1].copy()
        self._buffer[0] = self._entry(obs)
        return self._output(obs), reward, terminated, truncated, info

    def _entry(self, obs: Any) -> Any:
        return obs[self.key] if self._dict else obs

    def _output(self, obs: Any) -> Any:
        flat = self._buffer.reshape(-1).copy()
        if not self._dict:
            return flat
        return {k: (flat if k == self.key else v) for k, v in obs.items()}
