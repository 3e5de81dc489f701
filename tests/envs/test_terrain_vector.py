"""The terrain env in worker processes (Gymnasium's AsyncVectorEnv) and in-process."""

from __future__ import annotations

import gymnasium as gym
import numpy as np
import pytest

import msviper_gym  # noqa: F401
from msviper_gym.envs.terrain import TerrainEnv, TerrainOptionsError, make_terrain_vector_env
from msviper_gym.envs.terrain.vector import use_processes


@pytest.mark.parametrize("asynchronous", [True, False])
def test_vector_envs_match_single_envs(asynchronous: bool) -> None:
    vec = make_terrain_vector_env(2, asynchronous=asynchronous, scenario="bumps")
    assert vec.single_observation_space.shape == (63,)
    obs, _ = vec.reset(seed=[3, 4])
    steps = [vec.step(np.array([2, 4]))[0] for _ in range(5)]
    vec.close()
    for i, (seed, action) in enumerate(((3, 2), (4, 4))):
        env = TerrainEnv("bumps")
        single = [env.reset(seed=seed)[0]] + [env.step(action)[0] for _ in range(5)]
        env.close()
        for batch, one in zip([obs, *steps], single, strict=True):
            assert np.array_equal(batch[i], one)


def test_make_vec_uses_the_vector_entry_point() -> None:
    vec = gym.make_vec("MSViper/Terrain-v0", num_envs=2, vectorization_mode="vector_entry_point")
    kind = gym.vector.AsyncVectorEnv if use_processes(2) else gym.vector.SyncVectorEnv
    assert isinstance(vec, kind)
    obs, info = vec.reset(seed=0)
    assert obs.shape == (2, 63) and "vibration" in info
    vec.close()


@pytest.mark.parametrize("asynchronous", [True, False])
def test_vector_envs_give_the_control_period(asynchronous: bool) -> None:
    """Episode times in seconds: the evaluation runner reads dt from the vector env."""
    from msviper_gym.rollouts.envs import env_attr

    vec = make_terrain_vector_env(2, asynchronous=asynchronous, scenario="flat")
    env = TerrainEnv("flat")
    assert env_attr(vec, "dt") == env.dt == 0.1
    env.close()
    vec.close()


def test_processes_only_up_to_the_cpus() -> None:
    """Worker processes for 2..cpus envs; one env, or more envs than CPUs, step in-process
    (100 processes on 2 cores, one per evaluation episode, were several times slower)."""
    assert [use_processes(n, cpus=2) for n in (1, 2, 3, 50)] == [False, True, False, False]
    assert use_processes(16, cpus=16) and not use_processes(17, cpus=16)
    vec = make_terrain_vector_env(3, scenario="flat") if not use_processes(3) else None
    if vec is not None:
        assert isinstance(vec, gym.vector.SyncVectorEnv)
        vec.close()


def test_bad_num_envs() -> None:
    with pytest.raises(TerrainOptionsError, match="num_envs"):
        make_terrain_vector_env(0)
