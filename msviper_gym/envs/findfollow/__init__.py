"""``MSViper/FindFollow-v0``: leave a room, find a person walking through a warehouse, follow them.

The family reuses the indoor env's kernels (its world batch and step kernel, the social-force
crowd, the exact lidar ray cast, the rasteriser) and adds:

* :mod:`.scenarios` - load and validate ``envs/findfollow.toml`` into a :class:`ScenarioSet`;
* :mod:`.generator` - draw a random, connected :class:`WarehouseLayout` of a stage;
* :mod:`.sim` - the batched simulation: target detector, goal rule, following, pauses,
  per-stage rewards and episode ends;
* :mod:`.env` - :class:`FindFollowEnv`, the Gymnasium env (raw ``Dict`` observation);
* :mod:`.vector` - :class:`FindFollowVectorEnv`, ``N`` warehouses per kernel call;
* :mod:`.render` - the frame: rooms, shelves, boxes, the person and their route, the view cone.

:func:`make_findfollow_env` and :func:`make_findfollow_vector_env` are the registered entry
points: the 213-feature observation by default, the raw ``Dict`` with ``observation="raw"``.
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
from msviper_gym.envs.findfollow.env import FindFollowEnv
from msviper_gym.envs.findfollow.generator import GenerationError, WarehouseLayout, sample_layout
from msviper_gym.envs.findfollow.scenarios import (
    STAGES,
    Scenario,
    ScenarioError,
    ScenarioSet,
    UnknownScenarioError,
    load_scenarios,
)
from msviper_gym.envs.findfollow.sim import GOAL_SOURCES
from msviper_gym.envs.findfollow.vector import FindFollowVectorEnv

__all__ = [
    "GOAL_SOURCES",
    "OBSERVATION_MODES",
    "STAGES",
    "FindFollowEnv",
    "FindFollowVectorEnv",
    "GenerationError",
    "Scenario",
    "ScenarioError",
    "ScenarioSet",
    "UnknownObservationModeError",
    "UnknownScenarioError",
    "WarehouseLayout",
    "load_scenarios",
    "make_findfollow_env",
    "make_findfollow_vector_env",
    "sample_layout",
]


def make_findfollow_env(
    observation: str = "features", feature_kwargs: dict[str, Any] | None = None, **kwargs: Any
) -> gym.Env:
    """Create a :class:`FindFollowEnv`, by default with the 213-feature observation.

    ``observation="features"`` (default) wraps it in
    :class:`~msviper_gym.wrappers.NavigationFeatureObservation` (the same features and
    ``feature_layout`` as ``MSViper/Indoor-v0``); ``"raw"`` keeps the ``Dict``.
    ``feature_kwargs`` go to the wrapper, ``kwargs`` to :class:`FindFollowEnv`.
    """
    check_observation_mode(observation)
    return with_observation(FindFollowEnv(**kwargs), observation, feature_kwargs)


def make_findfollow_vector_env(
    num_envs: int = 1,
    observation: str = "features",
    feature_kwargs: dict[str, Any] | None = None,
    **kwargs: Any,
) -> gym.vector.VectorEnv:
    """Create a :class:`FindFollowVectorEnv` of ``num_envs``, by default with 213 features each."""
    check_observation_mode(observation)
    return with_vector_observation(FindFollowVectorEnv(num_envs, **kwargs), observation, feature_kwargs)
