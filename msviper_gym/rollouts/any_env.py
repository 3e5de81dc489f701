"""Any Gymnasium env as a distillation target: scenario sets of (env id, kwargs) stages, flat
observations, and experts trained on the unflattened observations.

* :class:`ScenarioSetFactory` makes the env of each stage of a
  :class:`~msviper_gym.scenario_sets.ScenarioSet` (``gym.make(env_id, **kwargs)``), flattened
  and named by :class:`~msviper_gym.wrappers.flatten.FlatObservation`; its ``scenario_names()``
  are the set's curriculum, and :meth:`ScenarioSetFactory.check_spaces` makes one env per stage
  and refuses, in one line, stages whose observation or action spaces differ.
* :func:`env_factory` turns what a user types after ``--env`` into a factory: a scenario-set
  file (``envs/highway.toml``) or a registered env id.
* :func:`adapt_expert` lets an expert trained on the env's own observations (a ``(5, 5)`` Box,
  a Dict) act on the flat vectors the tree is trained on: each batch row is unflattened with
  ``gymnasium.spaces.unflatten`` before the expert sees it.
"""

from __future__ import annotations

from collections.abc import Iterable, Mapping, Sequence
from pathlib import Path
from typing import Any

import gymnasium as gym
import numpy as np
from gymnasium import spaces
from numpy.typing import ArrayLike, NDArray

from msviper_gym.errors import SpaceMismatchError
from msviper_gym.experts import Expert
from msviper_gym.rollouts.envs import VECTORIZATIONS, EnvFactoryError, GymEnvFactory
from msviper_gym.scenario_sets import (
    ScenarioSet,
    is_scenario_set_file,
    load_scenario_set,
)
from msviper_gym.wrappers.class_state import ClassStateIsolation, known_class_state
from msviper_gym.wrappers.flatten import FlatObservation, is_flat_box, space_name
from msviper_gym.wrappers.info_aliases import InfoAliases

__all__ = [
    "FlatInputExpert",
    "ScenarioSetFactory",
    "adapt_expert",
    "env_factory",
    "space_signature",
]


def space_signature(space: Any) -> str:
    """What must agree between scenarios for one tree to drive them all: a Box's shape (not its
    bounds), a Discrete's size, the structure of composite spaces."""
    return space_name(space)


class ScenarioSetFactory:
    """``make_env(scenario, seed)`` for the stages of a scenario set.

    Parameters
    ----------
    scenario_set:
        A :class:`~msviper_gym.scenario_sets.ScenarioSet`, the path of a scenario-set file, or a
        list of ``(env id, gym.make kwargs)`` pairs.
    vectorization:
        ``"auto"``/``"sync"``: Gymnasium's ``SyncVectorEnv`` batches a scenario's episodes (one
        expert call per step); ``"none"``: episodes one by one. (Stages have no native vector
        envs, so ``"native"`` is refused.)

    ``make_env(None, seed)`` makes the first stage of the curriculum.
    """

    def __init__(
        self,
        scenario_set: ScenarioSet | str | Path | Iterable[tuple[str, Mapping[str, Any] | None]],
        *,
        vectorization: str = "auto",
    ) -> None:
        if isinstance(scenario_set, ScenarioSet):
            self.scenario_set = scenario_set
        elif isinstance(scenario_set, str | Path):
            self.scenario_set = load_scenario_set(scenario_set)
        else:
            self.scenario_set = ScenarioSet.from_pairs(scenario_set)
        if vectorization not in VECTORIZATIONS or vectorization == "native":
            raise EnvFactoryError(
                f"vectorization {vectorization!r} is not valid for a scenario set; expected one "
                "of 'auto', 'sync', 'none'"
            )
        self.vectorization = vectorization
        self.scenario_set.import_modules()

    @property
    def env_id(self) -> str:
        """The first stage's env id (what single-env callers print)."""
        return self.scenario_set.stage(self.scenario_set.curriculum[0]).env_id

    def _stage(self, scenario: str | None) -> Any:
        return self.scenario_set.stage(scenario or self.scenario_set.curriculum[0])

    def scenario_kwargs(self, scenario: str | None) -> dict[str, Any]:
        """The ``gym.make`` keyword arguments of ``scenario``'s stage."""
        return self._stage(scenario).make_kwargs()

    def scenario_names(self) -> list[str]:
        """The curriculum (stage names in training order, repetition allowed)."""
        return list(self.scenario_set.curriculum)

    def horizon(self, scenario: str | None) -> int | None:
        """``max_episode_steps`` of ``scenario``'s env."""
        stage = self._stage(scenario)
        if "max_episode_steps" in stage.kwargs:
            return int(stage.kwargs["max_episode_steps"])
        return GymEnvFactory(stage.env_id).spec.max_episode_steps

    def __call__(self, scenario: str | None, seed: int) -> gym.Env:
        """Make ``scenario``'s env, flattened and named; ``seed`` seeds its action space."""
        stage = self._stage(scenario)
        kwargs = stage.make_kwargs()
        # again here: a factory unpickled in a worker process or Ray task skipped __init__, and
        # the worker has not imported the modules that register the ids (a no-op once imported)
        self.scenario_set.import_modules()
        try:
            env = gym.make(stage.env_id, **kwargs)
        except gym.error.Error as exc:
            # an unknown id: GymEnvFactory's error names the nearest registered one
            _ = GymEnvFactory(stage.env_id).spec
            raise EnvFactoryError(f"stage {stage.name!r}: {exc}") from None
        leaking = known_class_state(env)
        if leaking:
            # highway-env's intersection sets vehicle-class attributes in reset: without this,
            # an episode depends on which scenarios ran before it in the same process
            env = ClassStateIsolation(env, leaking)
        if self.scenario_set.info_aliases:
            env = InfoAliases(env, self.scenario_set.info_aliases)
        env = FlatObservation(env, layout=self.scenario_set.layout)
        env.action_space.seed(int(seed))
        return env

    def make_vec(self, scenario: str | None, num_envs: int, seed: int) -> gym.vector.VectorEnv | None:
        """A ``SyncVectorEnv`` of ``num_envs`` copies, or ``None`` for ``"none"``."""
        if self.vectorization == "none":
            return None
        return gym.vector.SyncVectorEnv([(lambda: self(scenario, seed)) for _ in range(num_envs)])

    def check_spaces(self, seed: int = 0) -> tuple[gym.Space[Any], gym.Space[Any]]:
        """Make one env per stage and return their common ``(observation, action)`` spaces; a
        stage whose spaces differ from the first's is a one-line
        :class:`~msviper_gym.errors.SpaceMismatchError` naming both stages and spaces."""
        first: tuple[str, Any, Any] | None = None
        for name in self.scenario_set.names:
            env = self(name, seed)
            try:
                obs = env.original_observation_space
                act = env.action_space
            finally:
                env.close()
            if first is None:
                first = (name, obs, act)
                continue
            for what, mine, theirs in (("observation", obs, first[1]), ("action", act, first[2])):
                if space_signature(mine) != space_signature(theirs):
                    raise SpaceMismatchError(
                        f"scenario set {self.scenario_set.source or ''}: stage {name!r} has "
                        f"{what} space {space_signature(mine)} but stage {first[0]!r} has "
                        f"{space_signature(theirs)}; one tree needs the same spaces in every "
                        "stage (give the stages one shared observation/action config)"
                    )
        assert first is not None
        return first[1], first[2]

    def describe(self) -> str:
        """A stable description used to pin the env in a run directory."""
        return self.scenario_set.describe()

    def __repr__(self) -> str:
        return f"ScenarioSetFactory({self.describe()!r})"


def env_factory(env: Any, *, vectorization: str = "auto") -> Any:
    """A factory for what follows ``--env``: a scenario-set file (``*.toml``) becomes a
    :class:`ScenarioSetFactory` (its stages' spaces checked), an env id a
    :class:`~msviper_gym.rollouts.GymEnvFactory` (an unknown id fails here, naming the nearest)."""
    if is_scenario_set_file(env):
        factory = ScenarioSetFactory(env, vectorization=vectorization)
        factory.check_spaces()
        return factory
    factory = GymEnvFactory(str(env), vectorization=vectorization)
    _ = factory.spec
    return factory


# ---------------------------------------------------------------------------- experts
class FlatInputExpert(Expert):
    """An expert trained on unflattened observations, fed the flat vectors a tree reads: each
    row is ``gymnasium.spaces.unflatten``-ed into the expert's own observation space first."""

    def __init__(self, expert: Expert) -> None:
        self.expert = expert
        self.original_space = expert.observation_space
        self.observation_space = (
            spaces.flatten_space(self.original_space) if self.original_space is not None else None
        )
        self.action_space = expert.action_space
        self.name = f"{expert.name} (flat input)"

    def _unflatten(self, obs: ArrayLike) -> Any:
        arr = np.asarray(obs, dtype=np.float64)
        if arr.ndim == 1:
            arr = arr[None]
        space = self.original_space
        if isinstance(space, spaces.Box):
            return arr.reshape((arr.shape[0], *space.shape)).astype(space.dtype)
        rows = [spaces.unflatten(space, row.astype(np.float32)) for row in arr]
        if isinstance(space, spaces.Dict):
            return {k: np.stack([r[k] for r in rows]) for k in space.spaces}
        return rows

    def act(self, obs: ArrayLike) -> NDArray[np.int64]:
        return self.expert.act(self._unflatten(obs))

    def log_probs(self, obs: ArrayLike) -> NDArray[np.float64]:
        return self.expert.log_probs(self._unflatten(obs))

    def q_values(self, obs: ArrayLike) -> NDArray[np.float64]:
        return self.expert.q_values(self._unflatten(obs))

    @property
    def has_log_probs(self) -> bool:
        return self.expert.has_log_probs

    @property
    def has_q_values(self) -> bool:
        return self.expert.has_q_values

    def fingerprint(self) -> str:
        return self.expert.fingerprint()


def adapt_expert(expert: Expert, observation_space: Any) -> Expert:
    """``expert`` as is, or wrapped in :class:`FlatInputExpert` when it was trained on an
    unflattened space whose flat size is the env's (flat) observation size."""
    own = getattr(expert, "observation_space", None)
    if own is None or is_flat_box(own) or not is_flat_box(observation_space):
        return expert
    try:
        size = int(spaces.flatdim(own))
    except (NotImplementedError, ValueError):
        return expert
    return FlatInputExpert(expert) if size == int(observation_space.shape[0]) else expert


def feature_names_layout(names: Sequence[str] | None, n_features: int, layout: Any) -> Any:
    """The layout a tree gets: the env's ``layout`` when it has one (``names``, if given, must
    then be its names), else one built from ``names`` (group ``"obs"``), else ``None``."""
    from msviper_gym.layout import FeatureLayout

    if names is None:
        return layout
    names = [str(n) for n in names]
    if len(names) != n_features or len(set(names)) != len(names):
        raise SpaceMismatchError(
            f"feature_names has {len(names)} names ({len(set(names))} distinct); the env's "
            f"observations have {n_features} features: expected {n_features} distinct names"
        )
    if layout is not None and list(layout.names) != names:
        first = next(i for i, (a, b) in enumerate(zip(layout.names, names, strict=True)) if a != b)
        raise SpaceMismatchError(
            f"the env already names its features (feature {first} is {layout.names[first]!r}, "
            f"feature_names says {names[first]!r}); drop feature_names to use the env's layout"
        )
    return layout if layout is not None else FeatureLayout.from_names(names, "obs")
