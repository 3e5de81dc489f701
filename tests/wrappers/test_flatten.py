"""FlatObservation: any flattenable observation as a named float32 vector."""

from __future__ import annotations

import gymnasium as gym
import numpy as np
import pytest
from gymnasium import spaces

from msviper_gym.errors import SpaceMismatchError
from msviper_gym.layout import FeatureLayout, get_feature_layout
from msviper_gym.wrappers.flatten import FlatObservation, flat_space


def test_names_and_flat_vectors() -> None:
    env = FlatObservation(gym.make("CartPole-v1"), feature_names=["x", "v", "theta", "omega"])
    obs, _ = env.reset(seed=0)
    assert obs.dtype == np.float32 and obs.shape == (4,)
    assert get_feature_layout(env).names == ("x", "v", "theta", "omega")
    assert FlatObservation(gym.make("CartPole-v1")).feature_layout is None
    with pytest.raises(SpaceMismatchError, match="names 2 features, but the flattened"):
        FlatObservation(gym.make("CartPole-v1"), layout=FeatureLayout.from_names(["a", "b"], "g"))


def test_dicts_flatten_and_sequences_are_refused() -> None:
    space = spaces.Dict({"a": spaces.Box(0, 1, (2, 2)), "b": spaces.Discrete(3)})
    assert flat_space(space).shape == (7,)
    with pytest.raises(SpaceMismatchError) as err:
        flat_space(spaces.Dict({"p": spaces.Sequence(spaces.Box(0, 1, (2,)))}))
    assert "Dict('p': Sequence)" in str(err.value) and "\n" not in str(err.value)
