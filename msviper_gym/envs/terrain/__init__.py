"""``MSViper/Terrain-v0``: a Clearpath Husky driving to a goal over uneven terrain, in pybullet.

The family's parts:

* :mod:`.scenarios` - load and validate ``envs/terrain.toml`` into a :class:`ScenarioSet`;
* :mod:`.heightfield` - draw a seeded procedural :class:`Heightfield` and a goal;
* :mod:`.physics` - :class:`HuskyWorld`, one private pybullet ``DIRECT`` client with the
  heightfield, the Husky's differential drive, its IMU and the height-scan ray casts;
* :mod:`.env` - :class:`TerrainEnv`, the Gymnasium env (flat observation, ``feature_layout``);
* :mod:`.vector` - :func:`make_terrain_vector_env`, envs in worker processes;
* :mod:`.render` - the top-down heightmap picture.

:class:`TerrainEnv` and :func:`make_terrain_vector_env` are the registered entry points.
"""

from __future__ import annotations

from msviper_gym.envs.terrain.env import (
    TerrainActionError,
    TerrainEnv,
    TerrainOptionsError,
    TerrainPhysicsError,
    terrain_layout,
)
from msviper_gym.envs.terrain.heightfield import Heightfield, sample_goal, sample_heightfield
from msviper_gym.envs.terrain.physics import HuskyState, HuskyWorld, PhysicsClosedError
from msviper_gym.envs.terrain.scenarios import (
    Scenario,
    ScenarioSet,
    TerrainScenarioError,
    UnknownScenarioError,
    load_scenarios,
)
from msviper_gym.envs.terrain.vector import make_terrain_vector_env

__all__ = [
    "Heightfield",
    "HuskyState",
    "HuskyWorld",
    "PhysicsClosedError",
    "Scenario",
    "ScenarioSet",
    "TerrainActionError",
    "TerrainEnv",
    "TerrainOptionsError",
    "TerrainPhysicsError",
    "TerrainScenarioError",
    "UnknownScenarioError",
    "load_scenarios",
    "make_terrain_vector_env",
    "sample_goal",
    "sample_heightfield",
    "terrain_layout",
]
