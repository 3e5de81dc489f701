"""``make_terrain_vector_env``: many terrain envs stepped in parallel worker processes.

Each env owns a pybullet client and does its physics in C++, so the way to use several cores is
one env per process: this is Gymnasium's :class:`~gymnasium.vector.AsyncVectorEnv` (shared
memory observations, ``NEXT_STEP`` autoreset) over :class:`~msviper_gym.envs.terrain.TerrainEnv`
workers. ``asynchronous=False`` gives a :class:`~gymnasium.vector.SyncVectorEnv` in this
process instead (no start-up cost; for tests and small batches).

By default (``asynchronous=None``) the choice follows the machine: worker processes when there
are at least two envs and no more envs than CPUs, else the envs step in this process. More
processes than cores only add start-up and messaging cost: the evaluation runner asks
``gym.make_vec`` for one sub-env per episode (50 or 100 at a time), which as 100 processes on 2
cores ran several times slower than stepping them in one. The observations are the same either
way (every env owns its own pybullet client).
"""

from __future__ import annotations

import os
from functools import partial
from typing import Any

import gymnasium as gym

from msviper_gym.envs.terrain.env import TerrainEnv, TerrainOptionsError
from msviper_gym.errors import short_repr

__all__ = ["make_terrain_vector_env", "use_processes"]


def use_processes(num_envs: int, cpus: int | None = None) -> bool:
    """Whether ``num_envs`` terrain envs should step in worker processes: when there are at
    least two of them and no more than ``cpus`` (default: the CPUs this process may use)."""
    if cpus is None:
        cpus = len(os.sched_getaffinity(0)) if hasattr(os, "sched_getaffinity") else os.cpu_count() or 1
    return 2 <= num_envs <= cpus


def make_terrain_vector_env(
    num_envs: int = 1, *, asynchronous: bool | None = None, context: str | None = None, **kwargs: Any
) -> gym.vector.VectorEnv:
    """``num_envs`` :class:`TerrainEnv` (built with ``kwargs``) behind one vector env.

    Parameters
    ----------
    num_envs:
        Number of envs (worker processes when ``asynchronous``).
    asynchronous:
        ``True``: :class:`~gymnasium.vector.AsyncVectorEnv`, one process per env;
        ``False``: :class:`~gymnasium.vector.SyncVectorEnv` in this process; ``None``
        (default): :func:`use_processes` decides.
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
    if asynchronous is None:
        asynchronous = use_processes(num_envs)
    if asynchronous:
        venv: gym.vector.VectorEnv = gym.vector.AsyncVectorEnv(fns, context=context)
    else:
        venv = gym.vector.SyncVectorEnv(fns)
    # the control period, as the single env and Indoor's vector env give it (episode times in
    # seconds, not steps, for the evaluation runner)
    venv.dt = float(venv.get_attr("dt")[0])
    return venv
