"""Rollouts: run episodes with the expert, the student or a mixture, and label them (DAgger).

>>> from msviper_gym.rollouts import collect
>>> data = collect(expert, "CartPole-v1", n_trajectories=10, max_steps=500)  # doctest: +SKIP
>>> data.obs.shape, data.labels.shape, data.summary()["mean_return"]           # doctest: +SKIP

See :mod:`msviper_gym.rollouts.engine` for the backends and the determinism guarantee.
"""

from msviper_gym.rollouts.actors import Actor, BetaMixture, ExpertActor, StudentActor, as_actor
from msviper_gym.rollouts.any_env import (
    FlatInputExpert,
    ScenarioSetFactory,
    adapt_expert,
    env_factory,
)
from msviper_gym.rollouts.engine import (
    BACKENDS,
    BackendError,
    RolloutEngine,
    RolloutError,
    Rollouts,
    check_backend,
    collect,
    label,
)
from msviper_gym.rollouts.envs import (
    VECTORIZATIONS,
    EnvFactoryError,
    GymEnvFactory,
    UnknownScenarioError,
    as_env_factory,
    describe_factory,
    env_attr,
    env_horizon,
)
from msviper_gym.rollouts.probe import DEFAULT_MAX_STEPS, EnvInfo, EnvInfoError, probe_env
from msviper_gym.rollouts.runner import (
    Episode,
    StepRecording,
    actor_rng,
    run_sequential,
    run_vectorized,
    world_snapshot,
)

__all__ = [
    "BACKENDS",
    "DEFAULT_MAX_STEPS",
    "VECTORIZATIONS",
    "Actor",
    "BackendError",
    "BetaMixture",
    "EnvFactoryError",
    "EnvInfo",
    "EnvInfoError",
    "Episode",
    "ExpertActor",
    "FlatInputExpert",
    "GymEnvFactory",
    "RolloutEngine",
    "RolloutError",
    "Rollouts",
    "ScenarioSetFactory",
    "StepRecording",
    "StudentActor",
    "UnknownScenarioError",
    "actor_rng",
    "adapt_expert",
    "as_actor",
    "as_env_factory",
    "check_backend",
    "collect",
    "describe_factory",
    "env_attr",
    "env_factory",
    "env_horizon",
    "label",
    "probe_env",
    "run_sequential",
    "run_vectorized",
    "world_snapshot",
]
