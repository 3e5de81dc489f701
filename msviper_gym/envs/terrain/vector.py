"""``make_terrain_vector_env``: many terrain envs stepped in parallel worker processes.

Each env owns a pybullet client and does its physics in C++, so the way to use several cores is
one env per process: this is Gymnasium's :class:`~gymnasium.vector.AsyncVectorEnv` (shared
memory observations, ``NEXT_STEP`` autoreset) over :class:`~msviper_gym.envs.terrain.TerrainEnv`
workers. ``asynchronous=False`` gives a :class:`~gymnasium.vector.SyncVectorEnv` in this
process instead (no start-up cost; for tests and small batches).
"""

from __future__ import annotations

from functools import partial
from typing import Any

import gymnasium as gym

from msviper_gym.envs.terrain.env import TerrainEnv, TerrainOptionsError
from msviper_gym.errors import short_repr

__all__ = ["make_terrain_vector_env"]


def make_terrain_vector_env(
    num_envs: int = 1, *, asynchronous: bool = True, context: str | None = None, **kwargs: Any
) -> gym.vector.VectorEnv:
    """``num_envs`` :class:`TerrainEnv` (built with ``kwargs``) behind one vector env.

    Parameters
    ----------
    num_envs:
        Number of envs (worker processes when ``asynchronous``).
    asynchronous:
        ``True`` (default): :class:`~gymnasium.vector.AsyncVectorEnv`, one process per env;
        ``False``: :class:`~gymnasium.vector.SyncVectorEnv` in this process.
    context:
        The multiprocessing start method of the workers (``"fork"``, ``"spawn"``,
        ``"forkserver"``; default the platform's).
    **kwargs:
        Arguments of :class:`TerrainEnv` (``scenario``, ``scenario_file``, ...); also what
        ``gym.make_vec`` passes (``max_episode_steps``).
    """
    if isinstance(num_envs, bool) or not isinstance(num_envs, int) or num_envs < 1:
        raise TerrainOptionsError(f"num_envs must be a positive integer, got {short_repr(num_envs)}")
    kwargs.pop("vectorization_mode", None)
    fns = [partial(TerrainEnv, **kwargs) for _ in range(num_envs)]
    if asynchronous:
        return gym.vector.AsyncVectorEnv(fns, context=context)
    return gym.vector.SyncVectorEnv(fns)
