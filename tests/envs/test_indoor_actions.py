"""One action-validation step for the single and the vector Indoor env (issue 14's cases)."""

from __future__ import annotations

import gymnasium as gym
import numpy as np
import pytest

from msviper_gym.envs.indoor import IndoorEnv, IndoorVectorEnv
from msviper_gym.envs.indoor.env import InvalidOptionsError, RenderSizeError
from msviper_gym.envs.indoor.sim import InvalidActionError, check_action, check_actions


@pytest.fixture()
def env() -> IndoorEnv:
    env = IndoorEnv("empty")
    env.reset(seed=0)
    return env


@pytest.mark.parametrize("action", [2, np.int64(2), np.int8(2), np.uint16(2), np.array(2)])
def test_integer_ids_numpy_scalars_and_0d_arrays_are_accepted(env: IndoorEnv, action) -> None:
    reference = IndoorEnv("empty")
    reference.reset(seed=0)
    expected = reference.step(2)
    got = env.step(action)
    np.testing.assert_array_equal(got[0]["scan"], expected[0]["scan"])
    assert got[1] == expected[1] and got[0]["prev_action"] == 2


@pytest.mark.parametrize(
    ("action", "shown"),
    [
        (3.7, "3.7 (float)"),
        (2.0, "2.0 (float)"),
        (np.float32(1.5), "numpy float32"),
        ("2", "'2' (str)"),
        (float("nan"), "nan"),
        (float("inf"), "inf"),
        (None, "None"),
        ([2], "[2] (list)"),
        (np.array([1, 2]), "int64 array of shape (2,)"),
        (True, "True (bool)"),
    ],
)
def test_non_integer_actions_are_refused_naming_the_value_and_range(
    env: IndoorEnv, action, shown: str
) -> None:
    with pytest.raises(InvalidActionError) as info:
        env.step(action)
    message = str(info.value)
    assert "action" in message and shown in message
    assert "0..14" in message and "'expanded' action set" in message


@pytest.mark.parametrize("action", [2**70, 15, -1, np.int64(99)])
def test_out_of_range_ids_are_refused(env: IndoorEnv, action) -> None:
    with pytest.raises(InvalidActionError, match=rf"action {int(action)} is out of range.*0\.\.14"):
        env.step(action)


def test_the_registered_env_refuses_through_its_wrappers() -> None:
    env = gym.make("MSViper/Indoor-v0")
    env.reset(seed=1)
    with pytest.raises(InvalidActionError, match=r"3\.7 \(float\).*0\.\.14"):
        env.step(3.7)


def test_a_refused_action_leaves_the_episode_untouched(env: IndoorEnv) -> None:
    before = env.world
    with pytest.raises(InvalidActionError):
        env.step(np.nan)
    after = env.world
    np.testing.assert_array_equal(before.robot, after.robot)


def test_vector_step_checks_count_shape_and_values() -> None:
    venv = IndoorVectorEnv(4, "empty")
    venv.reset(seed=0)
    with pytest.raises(InvalidActionError, match=r"expected 4 actions.*got 3 actions"):
        venv.step([1, 2, 3])
    with pytest.raises(InvalidActionError, match=r"expected 4 actions.*shape \(4, 1\)"):
        venv.step(np.zeros((4, 1), dtype=np.int64))
    with pytest.raises(InvalidActionError, match=r"float64 values.*0\.\.14"):
        venv.step([1.0, 2.0, 3.0, 4.0])
    with pytest.raises(InvalidActionError, match=r"env 2: action 15 is out of range"):
        venv.step([0, 1, 15, 2])
    with pytest.raises(InvalidActionError, match=r"env 1: invalid action None"):
        venv.step([0, None, 1, 2])
    with pytest.raises(InvalidActionError, match=r"env 3: action 1180591620717411303424 is out"):
        venv.step([0, 1, 2, 2**70])
    with pytest.raises(InvalidActionError, match=r"<U1 values"):
        venv.step(["1", "2", "3", "4"])
    obs, reward, *_ = venv.step(np.array([0, 1, 2, 3], dtype=np.int32))
    assert reward.shape == (4,)
    np.testing.assert_array_equal(obs["prev_action"], [0, 1, 2, 3])


def test_helpers_return_plain_ints() -> None:
    assert check_action(np.array(4), 6) == 4 and type(check_action(np.int16(4), 6)) is int
    assert check_actions([1, 2], 6, 2).dtype == np.int64


def test_reset_options_must_be_a_dict() -> None:
    env = IndoorEnv("empty")
    with pytest.raises(InvalidOptionsError, match=r"must be a dict.*got 'crowd' \(str\)"):
        env.reset(options="crowd")
    venv = IndoorVectorEnv(2, "empty")
    with pytest.raises(InvalidOptionsError, match="must be a dict"):
        venv.reset(options=["scenario"])
    env.reset(options={})  # an empty dict is fine


@pytest.mark.parametrize("size", [0, -10, 2.5, "480", True, 10**6])
def test_render_size_must_be_a_sensible_positive_integer(size) -> None:
    with pytest.raises(RenderSizeError, match="render_size"):
        IndoorEnv("empty", render_mode="rgb_array", render_size=size)
    with pytest.raises(RenderSizeError, match="render_size"):
        IndoorVectorEnv(2, "empty", render_mode="rgb_array", render_size=size)
