"""Scenario-set env factories: stages of any env ids, flattened and named; the highway family."""

from __future__ import annotations

from pathlib import Path

import gymnasium as gym
import numpy as np
import pytest

from msviper_gym.errors import UnknownScenarioError
from msviper_gym.layout import get_feature_layout
from msviper_gym.rollouts import (
    EnvFactoryError,
    GymEnvFactory,
    ScenarioSetFactory,
    as_env_factory,
    env_factory,
    probe_env,
)

HIGHWAY = str(Path(__file__).resolve().parents[2] / "envs" / "highway.toml")


def test_stages_are_scenarios_with_their_kwargs_and_horizons() -> None:
    factory = ScenarioSetFactory(
        [("CartPole-v1", {"max_episode_steps": 30}), ("Acrobot-v1", {})], vectorization="none"
    )
    assert factory.scenario_names() == ["CartPole-v1", "Acrobot-v1"]
    assert factory.horizon("CartPole-v1") == 30 and factory.horizon("Acrobot-v1") == 500
    env = factory("CartPole-v1", 0)
    assert env.spec.max_episode_steps == 30 and env.observation_space.dtype == np.float32
    env.close()
    assert factory.make_vec("CartPole-v1", 2, 0) is None
    with pytest.raises(UnknownScenarioError, match="Did you mean 'Acrobot-v1'"):
        factory("Acrobot", 0)
    with pytest.raises(EnvFactoryError, match="not valid for a scenario set"):
        ScenarioSetFactory([("CartPole-v1", {})], vectorization="native")


def test_the_probe_refuses_scenarios_with_different_spaces() -> None:
    factory = ScenarioSetFactory([("CartPole-v1", {}), ("Acrobot-v1", {})])
    with pytest.raises(Exception, match="scenario 'Acrobot-v1' has observation space Box"):
        probe_env(factory, factory.scenario_names())


def test_env_factory_reads_ids_and_scenario_set_files(tmp_path) -> None:
    assert isinstance(env_factory("CartPole-v1"), GymEnvFactory)
    with pytest.raises(EnvFactoryError, match="not registered"):
        env_factory("CartPole-v9")
    path = tmp_path / "set.toml"
    path.write_text(
        'schema_version = 1\n[layout]\nnames = ["a", "b", "c", "d"]\n'
        '[[stages]]\nname = "s"\nenv_id = "CartPole-v1"\nkwargs = {max_episode_steps = 9}\n'
    )
    factory = as_env_factory(str(path))
    assert isinstance(factory, ScenarioSetFactory) and factory.scenario_names() == ["s"]
    env = factory(None, 0)  # None: the first stage
    assert get_feature_layout(env).names == ("a", "b", "c", "d")
    env.close()
    assert isinstance(env_factory(str(path)), ScenarioSetFactory)


@pytest.mark.slow
def test_the_highway_family_shares_one_observation_and_action_space() -> None:
    pytest.importorskip("highway_env")
    factory = env_factory(HIGHWAY)  # checks every stage's spaces
    info = probe_env(factory, factory.scenario_names())
    assert info.scenarios == ("highway", "merge", "roundabout", "intersection")
    for scenario in info.scenarios:
        env = factory(scenario, 0)
        try:
            assert env.original_observation_space.shape == (5, 5)
            assert env.observation_space.shape == (25,) and env.action_space.n == 5
            obs, _ = env.reset(seed=0)
            for _ in range(3):
                obs, _reward, terminated, truncated, _ = env.step(1)  # IDLE
                assert obs.shape == (25,) and np.isfinite(obs).all()
                if terminated or truncated:
                    break
            assert obs[0] == 1.0  # ego.presence
        finally:
            env.close()
    layout = info.layout
    assert layout.index("ego.y") == 2 and layout.index("vehicle[2].vx") == 13
    assert layout.indices(group="vehicle").tolist() == list(range(5, 25))


def test_a_scenario_set_factory_pickles_for_the_process_backends() -> None:
    import pickle

    factory = ScenarioSetFactory([("CartPole-v1", {"max_episode_steps": 30})])
    copy = pickle.loads(pickle.dumps(factory))
    assert copy.describe() == factory.describe()
    env = copy("CartPole-v1", 0)
    assert env.spec.max_episode_steps == 30
    env.close()


def test_info_aliases_copy_the_envs_flag_under_the_pipelines_name() -> None:
    from msviper_gym.scenario_sets import read_scenario_set
    from msviper_gym.wrappers.info_aliases import InfoAliases

    class Flagging(gym.Wrapper):
        def step(self, action):
            obs, reward, terminated, truncated, info = self.env.step(action)
            return obs, reward, terminated, truncated, {**info, "crashed": terminated}

    inner = InfoAliases(Flagging(gym.make("CartPole-v1")), {"collision": "crashed"})
    inner.reset(seed=0)
    terminated, info = False, {}
    while not terminated:
        _, _, terminated, _, info = inner.step(1)
    assert info["collision"] is True and info["crashed"] is True
    inner.close()
    # the factory wraps its envs when the set has an [info] table
    data = {"schema_version": 1, "info": {"collision": "crashed"},
            "stages": [{"name": "pole", "env_id": "CartPole-v1"}]}
    env = ScenarioSetFactory(read_scenario_set(data))("pole", 0)
    wrapper, found = env, False
    while hasattr(wrapper, "env"):
        found |= isinstance(wrapper, InfoAliases)
        wrapper = wrapper.env
    assert found
    env.close()
