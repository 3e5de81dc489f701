"""Info keys under the names the pipeline reads.

The evaluation runner and the metrics read ``info["collision"]`` and ``info["is_success"]``;
other envs name these flags their own way (highway-env: ``crashed``). A scenario set's
``[info]`` table maps one to the other and :class:`InfoAliases` copies the env's value under
our name at every reset and step. (Gymnasium has no wrapper that renames info keys.)
"""

from __future__ import annotations

from collections.abc import Mapping
from typing import Any

import gymnasium as gym

__all__ = ["InfoAliases"]


class InfoAliases(gym.Wrapper):
    """Sets ``info[ours] = info[theirs]`` for each ``ours: theirs`` of ``aliases`` wherever the
    env's info has ``theirs`` (a key the env sets itself is left as the env set it)."""

    def __init__(self, env: gym.Env, aliases: Mapping[str, str]) -> None:
        super().__init__(env)
        self.aliases = dict(aliases)

    def _renamed(self, info: Mapping[str, Any]) -> dict[str, Any]:
        out = dict(info)
        for ours, theirs in self.aliases.items():
            if theirs in out and ours not in info:
                out[ours] = out[theirs]
        return out

    def reset(self, **kwargs: Any) -> Any:
        obs, info = self.env.reset(**kwargs)
        return obs, self._renamed(info)

    def step(self, action: Any) -> Any:
        obs, reward, terminated, truncated, info = self.env.step(action)
        return obs, reward, terminated, truncated, self._renamed(info)
