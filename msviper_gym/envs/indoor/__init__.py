"""``MSViper/Indoor-v0``: robot navigation among static obstacles and walking pedestrians.

The family's parts (Jumanji's layout: env, scenario generator, types, viewer):

* :mod:`.scenarios` - load and validate ``envs/indoor.toml`` into a :class:`ScenarioSet`;
* :mod:`.generator` - draw a random :class:`WorldLayout` of a scenario;
* :mod:`.world` - world state as struct-of-arrays with a batch dimension, the step kernel;
* :mod:`.crowd` - the pedestrians' social-force kernel;
* :mod:`.lidar` - exact ray casting;
* :mod:`.sim` - the batched simulation with episode bookkeeping (rewards, limits, info);
* :mod:`.env` - :class:`IndoorEnv`, the Gymnasium env (raw ``Dict`` observation);
* :mod:`.vector` - :class:`IndoorVectorEnv`, ``N`` worlds per kernel call;
* :mod:`.render` - the numpy rasteriser and the pygame window.

:func:`make_indoor_env` and :func:`make_indoor_vector_env` are the registered entry points:
they give the paper's 213-feature observation by default and the raw ``Dict`` with
``observation="raw"``.
"""

from __future__ import annotations

from typing import Any

import gymnasium as gym

from msviper_gym.envs._navigation import (
    OBSERVATION_MODES,
    UnknownObservationModeError,
    check_observation_mode,
    with_observation,
    with_vector_observation,
)
from msviper_gym.envs.indoor.env import IndoorEnv
from msviper_gym.envs.indoor.generator import sample_layout
from msviper_gym.envs.indoor.scenarios import (
    Scenario,
    ScenarioError,
    ScenarioSet,
    UnknownScenarioError,
    load_scenarios,
)
from msviper_gym.envs.indoor.vector import IndoorVectorEnv
from msviper_gym.envs.indoor.world import WorldLayout

__all__ = [
    "OBSERVATION_MODES",
    "IndoorEnv",
    "IndoorVectorEnv",
    "Scenario",
    "ScenarioError",
    "ScenarioSet",
    "UnknownObservationModeError",
    "UnknownScenarioError",
    "WorldLayout",
    "load_scenarios",
    "make_indoor_env",
    "make_indoor_vector_env",
    "sample_layout",
]

def make_indoor_env(
    observation: str = "features", feature_kwargs: dict[str, Any] | None = None, **kwargs: Any
) -> gym.Env:
    """Create an :class:`IndoorEnv`, by default with the 213-feature observation.

    Parameters
    ----------
    observation:
        ``"features"`` (default): wrap in
        :class:`~msviper_gym.wrappers.NavigationFeatureObservation` (grid history, goal polar,
        previous action; ``feature_layout`` attribute). ``"raw"``: the ``Dict`` observation.
    feature_kwargs:
        Extra arguments of ``NavigationFeatureObservation`` (``grid_spec``, ``history``, ...).
    **kwargs:
        Arguments of :class:`IndoorEnv` (``scenario``, ``action_set``, ``render_mode``, ...).
    """
    check_observation_mode(observation)
    return with_observation(IndoorEnv(**kwargs), observation, feature_kwargs)


def make_indoor_vector_env(
    num_envs: int = 1,
    observation: str = "features",
    feature_kwargs: dict[str, Any] | None = None,
    **kwargs: Any,
) -> gym.vector.VectorEnv:
    """Create an :class:`IndoorVectorEnv` of ``num_envs``, by default with 213 features per env.

    ``observation="features"`` wraps it in
    :class:`~msviper_gym.wrappers.NavigationFeatureVectorObservation` (the same features as
    :func:`make_indoor_env` gives each single env); ``"raw"`` keeps the batched ``Dict``.
    """
    check_observation_mode(observation)
    return with_vector_observation(IndoorVectorEnv(num_envs, **kwargs), observation, feature_kwargs)
