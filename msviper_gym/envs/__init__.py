"""The environment families of msviper-gym.

Each family lives in its own subpackage (``msviper_gym.envs.indoor``,
``msviper_gym.envs.findfollow``, ``msviper_gym.envs.terrain``) with the same parts:
the env, its scenario loader and world generator, the batched vector env and the renderer.
Subpackages load lazily, so importing one family does not pull in the others' dependencies.
"""

from __future__ import annotations

import importlib
from typing import Any

_INDOOR = ["IndoorEnv", "IndoorVectorEnv", "make_indoor_env", "make_indoor_vector_env"]
_FINDFOLLOW = ["FindFollowEnv", "FindFollowVectorEnv", "make_findfollow_env",
               "make_findfollow_vector_env"]
_TERRAIN = ["TerrainEnv", "make_terrain_vector_env"]
__all__ = _INDOOR + _FINDFOLLOW + _TERRAIN

_LAZY = {name: "msviper_gym.envs.indoor" for name in _INDOOR}
_LAZY.update({name: "msviper_gym.envs.findfollow" for name in _FINDFOLLOW})
_LAZY.update({name: "msviper_gym.envs.terrain" for name in _TERRAIN})


def __getattr__(name: str) -> Any:
    if name in _LAZY:
        return getattr(importlib.import_module(_LAZY[name]), name)
    raise AttributeError(f"module 'msviper_gym.envs' has no attribute {name!r}")


def __dir__() -> list[str]:
    return sorted(list(globals()) + __all__)
