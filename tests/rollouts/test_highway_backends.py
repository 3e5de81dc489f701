"""highway-env rollouts give the same dataset on every backend (serial, process, Ray).

Episode ``k`` of a collection is reset with ``seed + k`` wherever it runs, and the expert labels
the observations afterwards in the driver process, so a highway scenario set's observations,
expert labels, actions, rewards, flags and weighting gaps must agree array for array between
the in-process backend, worker processes and Ray tasks. The sizes are small (highway-env steps
at tens per second on a loaded machine); worker start-up (highway-env imported in every
worker) dominates.
"""

from __future__ import annotations

from pathlib import Path

import numpy as np
import pytest

from msviper_gym.rollouts import RolloutEngine, ScenarioSetFactory, collect

pytest.importorskip("highway_env")

HIGHWAY = str(Path(__file__).resolve().parents[2] / "envs" / "highway.toml")
STAGES = ("highway", "merge")
FIELDS = ("obs", "labels", "actions", "episode", "step", "reward", "terminated", "truncated")


def assert_same(a, b, where: str) -> None:
    for name in FIELDS:
        np.testing.assert_array_equal(getattr(a, name), getattr(b, name), err_msg=f"{where} {name}")
    for key in a.episodes:
        np.testing.assert_array_equal(a.episodes[key], b.episodes[key], err_msg=f"{where} {key}")
    np.testing.assert_array_equal(a.gap, b.gap, err_msg=f"{where} gap")


@pytest.fixture(scope="module")
def expert():
    """A small seeded (untrained) SB3 PPO on the flat 25 highway features: deterministic labels
    with log-probabilities, and an expert that has to be shipped to the workers."""
    from stable_baselines3 import PPO

    env = ScenarioSetFactory(HIGHWAY)("highway", 0)
    try:
        return PPO("MlpPolicy", env, seed=0, device="cpu", policy_kwargs={"net_arch": [16]})
    finally:
        env.close()


def _collect(expert, factory, engine=None, backend="inprocess", n_workers=None):
    return {
        stage: collect(
            expert, factory, stage, 3, 4, seed=7, weighting="logprob_gap", engine=engine,
            backend=backend, n_workers=n_workers,
        )
        for stage in STAGES
    }


@pytest.mark.slow
def test_a_highway_scenario_set_gives_the_same_dataset_on_every_backend(expert) -> None:
    factory = ScenarioSetFactory(HIGHWAY)
    serial = _collect(expert, factory)
    for data in serial.values():
        assert data.obs.shape[1:] == (25,) and data.n_episodes == 3
        assert data.episodes["seed"].tolist() == [7, 8, 9]
        assert len(data) > 3  # the episodes moved
    # different stages are different roads: the datasets are not trivially equal
    assert not np.array_equal(serial["highway"].obs[:3], serial["merge"].obs[:3])
    # episodes one at a time (no SyncVectorEnv) give the same arrays as the batched serial run
    one_by_one = _collect(expert, ScenarioSetFactory(HIGHWAY, vectorization="none"))
    for stage in STAGES:
        assert_same(serial[stage], one_by_one[stage], f"sequential/{stage}")
    with RolloutEngine("process", 2) as engine:
        processes = _collect(expert, factory, engine)
    for stage in STAGES:
        assert_same(serial[stage], processes[stage], f"process/{stage}")
    ray = pytest.importorskip("ray")
    ray.init(num_cpus=1, include_dashboard=False, log_to_driver=False)
    try:
        on_ray = _collect(expert, factory, backend="ray", n_workers=1)
    finally:
        ray.shutdown()
    for stage in STAGES:
        assert_same(serial[stage], on_ray[stage], f"ray/{stage}")
