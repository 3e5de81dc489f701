"""Env factories: how the rollout engine gets an env for a scenario.

Everything in msviper-gym that runs episodes is env-agnostic: a *scenario* is just a name, and a
factory ``make_env(scenario, seed) -> gymnasium.Env`` turns it into an env. Any callable with
that signature works (it must be picklable, e.g. a module-level function, for the ``process``
and ``ray`` backends). :class:`GymEnvFactory` is the factory for registered Gymnasium ids:

* ``GymEnvFactory("MSViper/Indoor-v0")`` makes ``gym.make(id, scenario=name)``, and offers the
  env's own batched implementation (``vector_entry_point``) to the in-process backend;
* ``GymEnvFactory("CartPole-v1", scenarios={"short": {"max_episode_steps": 50}, "full": {}})``
  maps scenario names to ``gym.make`` keyword arguments, for envs without scenarios of their own.

An env whose observation is not a 1-D Box (a ``(5, 5)`` table, a Dict) is wrapped in
:class:`~msviper_gym.wrappers.flatten.FlatObservation`; a scenario set of several env ids is
:class:`~msviper_gym.rollouts.any_env.ScenarioSetFactory`.
"""

from __future__ import annotations

import importlib
from collections.abc import Callable, Mapping
from typing import Any

import gymnasium as gym

from msviper_gym.errors import (
    MsviperError,
    UnknownScenarioError,
    did_you_mean,
    unknown_name_message,
)
from msviper_gym.wrappers.flatten import FlatObservation, is_flat_box

__all__ = [
    "VECTORIZATIONS",
    "EnvFactory",
    "EnvFactoryError",
    "GymEnvFactory",
    "UnknownScenarioError",
    "as_env_factory",
    "describe_factory",
    "env_horizon",
]

EnvFactory = Callable[[str | None, int], gym.Env]

#: How the in-process backend batches episodes: ``auto`` uses an env's ``vector_entry_point``
#: when it has one and Gymnasium's ``SyncVectorEnv`` otherwise (batched expert inference);
#: ``native`` insists on the vector entry point; ``sync`` always uses ``SyncVectorEnv``;
#: ``none`` steps one env, episode after episode.
VECTORIZATIONS = ("auto", "native", "sync", "none")


class EnvFactoryError(MsviperError, ValueError):
    """An env factory or env id cannot produce the env asked for."""


def _split_id(env_id: str) -> str:
    """Import the module of a ``"module:Namespace/Name-vN"`` id and return the plain id."""
    if ":" in env_id:
        module, plain = env_id.split(":", 1)
        importlib.import_module(module)
        return plain
    return env_id


class GymEnvFactory:
    """``make_env`` for a registered Gymnasium id.

    Parameters
    ----------
    env_id:
        A registered id (``"MSViper/Indoor-v0"``, ``"CartPole-v1"``), or ``"module:id"``.
    scenarios:
        Optional mapping scenario name → extra ``gym.make`` keyword arguments. Without it a
        scenario name is passed as ``gym.make(env_id, scenario=name)`` (the msviper-gym env
        convention) and ``None`` passes nothing.
    vectorization:
        One of :data:`VECTORIZATIONS` (see there).
    **kwargs:
        Passed to every ``gym.make``.
    """

    def __init__(
        self,
        env_id: str,
        *,
        scenarios: Mapping[str, Mapping[str, Any]] | None = None,
        vectorization: str = "auto",
        **kwargs: Any,
    ) -> None:
        if vectorization not in VECTORIZATIONS:
            raise EnvFactoryError(unknown_name_message("vectorization", vectorization, VECTORIZATIONS))
        self.env_id = env_id
        self.scenarios = (
            {k: dict(v) for k, v in scenarios.items()} if scenarios is not None else None
        )
        self.vectorization = vectorization
        self.kwargs = dict(kwargs)

    # ------------------------------------------------------------------ spec and scenarios
    @property
    def spec(self) -> gym.envs.registration.EnvSpec:
        """The registered spec of the env (imports the module of a ``module:id``)."""
        plain = _split_id(self.env_id)
        try:
            return gym.spec(plain)
        except gym.error.Error as exc:
            known = list(gym.registry)
            raise EnvFactoryError(
                f"env id {self.env_id!r} is not registered: {exc}." + did_you_mean(plain, known)
            ) from None

    def scenario_kwargs(self, scenario: str | None) -> dict[str, Any]:
        """The ``gym.make`` keyword arguments for ``scenario``."""
        kwargs = dict(self.kwargs)
        if self.scenarios is not None:
            if scenario is None:
                return kwargs
            if scenario not in self.scenarios:
                raise UnknownScenarioError(
                    unknown_name_message("scenario", scenario, self.scenarios, context=f"for {self.env_id}")
                )
            kwargs.update(self.scenarios[scenario])
        elif scenario is not None:
            kwargs["scenario"] = scenario
        return kwargs

    def scenario_names(self) -> list[str] | None:
        """The scenarios in curriculum order, when the factory or the env declares them."""
        if self.scenarios is not None:
            return list(self.scenarios)
        from msviper_gym.registration import scenario_set

        scenarios = scenario_set(_split_id(self.env_id))
        return list(scenarios.curriculum) if scenarios is not None else None

    def horizon(self, scenario: str | None) -> int | None:
        """``max_episode_steps`` of the env made for ``scenario`` (``None`` if unbounded)."""
        kwargs = self.scenario_kwargs(scenario)
        if "max_episode_steps" in kwargs:
            return kwargs["max_episode_steps"]
        return self.spec.max_episode_steps

    # ------------------------------------------------------------------ construction
    def __call__(self, scenario: str | None, seed: int) -> gym.Env:
        """Make the env for ``scenario``; ``seed`` seeds its action space."""
        kwargs = self.scenario_kwargs(scenario)
        try:
            env = gym.make(self.env_id, **kwargs)
        except TypeError as exc:
            if "scenario" in kwargs and "scenario" in str(exc):
                raise EnvFactoryError(
                    f"{self.env_id} does not take a scenario (got scenario={scenario!r}); give "
                    "GymEnvFactory(..., scenarios={name: make_kwargs}) or use scenario None"
                ) from exc
            raise
        if not is_flat_box(env.observation_space):
            # a tree reads a vector: any flattenable space is flattened (Box of any shape,
            # Dict, Tuple), anything else is refused here, in one line, before any rollout
            env = FlatObservation(env)
        env.action_space.seed(int(seed))
        return env

    def has_native_vector(self) -> bool:
        """Whether the env id has its own batched implementation (``vector_entry_point``)."""
        return self.spec.vector_entry_point is not None

    def make_vec(
        self, scenario: str | None, num_envs: int, seed: int
    ) -> gym.vector.VectorEnv | None:
        """A vector env of ``num_envs`` copies for the in-process backend, or ``None``.

        ``None`` (``vectorization="none"``) means "step episodes one by one".
        """
        mode = self.vectorization
        if mode == "none":
            return None
        if mode in ("auto", "native") and self.has_native_vector():
            kwargs = self.scenario_kwargs(scenario)
            return gym.make_vec(
                self.env_id, num_envs=num_envs, vectorization_mode="vector_entry_point", **kwargs
            )
        if mode == "native":
            raise EnvFactoryError(
                f"{self.env_id} has no vector_entry_point; use vectorization 'auto' or 'sync'"
            )
        fns = [(lambda: self(scenario, seed)) for _ in range(num_envs)]
        return gym.vector.SyncVectorEnv(fns)

    def describe(self) -> str:
        """A stable description used to pin the env in a run directory."""
        parts = [self.env_id]
        if self.scenarios is not None:
            parts.append(f"scenarios={sorted(self.scenarios.items())!r}")
        if self.kwargs:
            parts.append(f"kwargs={sorted(self.kwargs.items())!r}")
        return " ".join(parts)

    def __repr__(self) -> str:
        return f"GymEnvFactory({self.describe()!r}, vectorization={self.vectorization!r})"


def as_env_factory(obj: Any) -> Any:
    """Return a factory for ``obj``: an env id string, the path of a scenario-set file
    (``*.toml``: a :class:`~msviper_gym.rollouts.any_env.ScenarioSetFactory`), a
    :class:`GymEnvFactory`, or a callable ``make_env(scenario, seed) -> Env``."""
    from msviper_gym.scenario_sets import is_scenario_set_file

    if is_scenario_set_file(obj):
        from msviper_gym.rollouts.any_env import ScenarioSetFactory

        return ScenarioSetFactory(obj)
    if isinstance(obj, str):
        return GymEnvFactory(obj)
    if callable(obj):
        return obj
    raise EnvFactoryError(
        f"expected an env id or a factory make_env(scenario, seed) -> gymnasium.Env, got "
        f"{type(obj).__name__}"
    )


def describe_factory(factory: Any) -> str:
    """A stable description of a factory: its ``describe()`` or its ``module:qualname``."""
    if hasattr(factory, "describe"):
        return str(factory.describe())
    module = getattr(factory, "__module__", "?")
    name = getattr(factory, "__qualname__", type(factory).__qualname__)
    return f"{module}:{name}"


def env_horizon(env: gym.Env) -> int | None:
    """The ``max_episode_steps`` of an env made by ``gym.make`` (``None`` when unknown)."""
    spec = getattr(env, "spec", None)
    return getattr(spec, "max_episode_steps", None) if spec is not None else None


def env_attr(env: Any, name: str) -> Any:
    """An attribute of an env or any of its wrappers, ``None`` when absent."""
    getter = getattr(env, "get_wrapper_attr", None)
    if getter is not None:
        try:
            return getter(name)
        except AttributeError:
            pass
    return getattr(getattr(env, "unwrapped", env), name, None)
