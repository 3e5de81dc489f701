"""ClassStateIsolation: an env that sets class attributes in reset no longer changes the episodes
of the other envs of the process (highway-env's intersection-v0 and IDMVehicle)."""

from __future__ import annotations

import gymnasium as gym
import numpy as np
import pytest
from gymnasium import spaces

from msviper_gym.wrappers.class_state import ClassStateIsolation, known_class_state


class Car:
    """A class whose attribute configures every env that uses it."""

    GAP = 5.0


class ToyRoad(gym.Env):
    """Observes ``Car.GAP``; ``tight=True`` sets it on the class in reset, as intersection-v0 does."""

    observation_space = spaces.Box(-np.inf, np.inf, (1,), np.float64)
    action_space = spaces.Discrete(2)

    def __init__(self, tight: bool = False) -> None:
        self.tight = tight

    def reset(self, *, seed=None, options=None):
        super().reset(seed=seed)
        if self.tight:
            Car.GAP = 1.0
        return np.array([Car.GAP]), {}

    def step(self, action):
        return np.array([Car.GAP]), 0.0, False, False, {}


ATTRS = {f"{__name__}:Car": ("GAP",)}


@pytest.fixture(autouse=True)
def _restore_car():
    yield
    Car.GAP = 5.0


def test_without_the_wrapper_the_class_attribute_leaks() -> None:
    loose, tight = ToyRoad(), ToyRoad(tight=True)
    loose.reset(seed=0)
    tight.reset(seed=0)
    assert loose.step(0)[0][0] == 1.0  # the reason for the wrapper


def test_each_env_keeps_its_own_values_interleaved() -> None:
    loose = ClassStateIsolation(ToyRoad(), ATTRS)
    tight = ClassStateIsolation(ToyRoad(tight=True), ATTRS)
    assert loose.reset(seed=0)[0][0] == 5.0
    assert tight.reset(seed=0)[0][0] == 1.0
    for _ in range(3):
        assert loose.step(0)[0][0] == 5.0
        assert tight.step(0)[0][0] == 1.0
    # a later reset of the loose env starts from the class's own value again
    assert loose.reset(seed=1)[0][0] == 5.0


def test_an_inherited_attribute_is_removed_again_not_pinned() -> None:
    class Sub(Car):
        pass

    class SubRoad(ToyRoad):
        def reset(self, *, seed=None, options=None):
            gym.Env.reset(self, seed=seed)
            if self.tight:
                Sub.GAP = 2.0
            return np.array([Sub.GAP]), {}

    globals()["_Sub"] = Sub
    try:
        attrs = {f"{__name__}:_Sub": ("GAP",)}
        tight = ClassStateIsolation(SubRoad(tight=True), attrs)
        loose = ClassStateIsolation(SubRoad(), attrs)
        tight.reset(seed=0)
        assert "GAP" in Sub.__dict__
        loose.reset(seed=0)
        assert "GAP" not in Sub.__dict__  # inherited from Car again
        assert Sub.GAP == Car.GAP
    finally:
        del globals()["_Sub"]


def test_only_known_packages_are_named() -> None:
    assert known_class_state(ToyRoad()) is None


@pytest.mark.slow
def test_a_merge_episode_no_longer_depends_on_an_earlier_intersection_episode() -> None:
    pytest.importorskip("highway_env")
    from msviper_gym.resources import scenario_path
    from msviper_gym.rollouts.any_env import ScenarioSetFactory

    factory = ScenarioSetFactory(scenario_path("highway.toml"))

    def run(scenario: str, seed: int, steps: int) -> np.ndarray:
        env = factory(scenario, seed)
        obs, _ = env.reset(seed=seed)
        seen = [obs]
        for _ in range(steps):
            obs, _, terminated, truncated, _ = env.step(1)
            seen.append(obs)
            if terminated or truncated:
                break
        env.close()
        return np.array(seen)

    before = run("merge", 7, 15)
    run("intersection", 3, 3)
    after = run("merge", 7, 15)
    np.testing.assert_array_equal(before, after)
