"""The env-info probe: one env per scenario, read once, closed; the facts every caller needs."""

from __future__ import annotations

import dataclasses
from typing import ClassVar

import gymnasium as gym
import numpy as np
import pytest

import msviper_gym  # noqa: F401  (registers the envs)
from msviper_gym.actions import STANDARD_ACTIONS
from msviper_gym.rollouts import (
    DEFAULT_MAX_STEPS,
    EnvInfoError,
    GymEnvFactory,
    UnknownScenarioError,
    probe_env,
)


class Counted(gym.Env):
    observation_space = gym.spaces.Box(-1.0, 1.0, (3,), np.float32)
    action_space = gym.spaces.Discrete(6)
    action_table = STANDARD_ACTIONS
    dt = 0.25
    made: ClassVar[list[tuple[object, int]]] = []
    closed: ClassVar[int] = 0

    def __init__(self, scenario, seed) -> None:
        Counted.made.append((scenario, seed))

    def reset(self, *, seed=None, options=None):
        super().reset(seed=seed)
        return np.zeros(3, np.float32), {}

    def step(self, action):
        return np.zeros(3, np.float32), 0.0, True, False, {}

    def close(self) -> None:
        Counted.closed += 1


def test_one_env_per_distinct_scenario_built_and_closed() -> None:
    Counted.made, Counted.closed = [], 0
    info = probe_env(Counted, ["a", "b", "a", None], seed=7)
    assert Counted.made == [("a", 7), ("b", 7), (None, 7)] and Counted.closed == 3
    assert info.scenarios == ("a", "b", None)
    assert info.action_table is STANDARD_ACTIONS and info.n_actions == 6
    assert info.action_names == list(STANDARD_ACTIONS.names)
    assert info.dt == 0.25 and info.layout is None and info.feature_names is None
    assert info.horizons == {"a": None, "b": None, None: None}  # no spec: unbounded
    assert info.max_steps("a") == DEFAULT_MAX_STEPS and info.max_steps("b", 40) == 40
    assert info.scenario_names is None
    with pytest.raises(dataclasses.FrozenInstanceError):
        info.dt = 1.0  # type: ignore[misc]
    with pytest.raises(TypeError):
        info.horizons["a"] = 3  # type: ignore[index]


def test_a_scenario_that_was_not_probed_is_named() -> None:
    info = probe_env(Counted, "a")
    with pytest.raises(EnvInfoError, match=r"scenario 'z' was not probed; the probe saw \['a'\]"):
        info.horizon("z")


def test_indoor_facts() -> None:
    info = probe_env("MSViper/Indoor-v0", ["static", "pedestrians"])
    assert info.scenarios == ("static", "pedestrians")
    assert info.horizon("static") == gym.spec("MSViper/Indoor-v0").max_episode_steps
    assert info.n_actions == info.action_table.n == len(info.action_names)
    assert len(info.layout) == info.observation_space.shape[0] == len(info.feature_names)
    assert info.dt == pytest.approx(0.1)
    assert {"static", "pedestrians"} <= set(info.scenario_names)
    assert set(info.spaces) == {"static", "pedestrians"}


def test_a_plain_gym_env_has_no_table_or_layout() -> None:
    info = probe_env(GymEnvFactory("CartPole-v1"))
    assert info.action_table is None and info.layout is None and info.n_actions == 2
    assert info.horizon(None) == 500 and info.max_steps(None) == 500
    short = probe_env(GymEnvFactory("CartPole-v1", scenarios={"short": {"max_episode_steps": 9}}),
                      "short")
    assert short.horizon("short") == 9 and short.scenario_names == ("short",)


def test_unknown_scenarios_fail_before_any_work() -> None:
    factory = GymEnvFactory("CartPole-v1", scenarios={"short": {"max_episode_steps": 9}})
    with pytest.raises(UnknownScenarioError, match="shrt"):
        probe_env(factory, ["short", "shrt"])
