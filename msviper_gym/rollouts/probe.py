"""The env-info probe: what callers need to know about an env, read once from its factory.

Measuring a policy, distilling a tree or fixing one needs a few facts about the env before
any episode runs: its spaces, its action table (each action's linear and angular speed
fractions), the feature layout of its observations, its horizon per scenario, its control
period ``dt`` and the scenarios it declares. :func:`probe_env` builds one env per scenario
from an env factory, reads them, closes the envs, and returns an :class:`EnvInfo`; callers
pass that object down instead of building envs of their own.

>>> from msviper_gym.rollouts import probe_env
>>> info = probe_env("MSViper/Indoor-v0", ["empty", "pedestrians"])  # doctest: +SKIP
>>> info.horizon("pedestrians"), info.n_actions, len(info.layout)     # doctest: +SKIP
(1000, 15, 213)
"""

from __future__ import annotations

from collections.abc import Iterable, Mapping
from dataclasses import dataclass
from types import MappingProxyType
from typing import Any

from msviper_gym.errors import MsviperError
from msviper_gym.rollouts.envs import as_env_factory, env_attr, env_horizon

__all__ = ["DEFAULT_MAX_STEPS", "EnvInfo", "EnvInfoError", "probe_env"]

#: The step cap of an episode when neither the caller nor the env gives one.
DEFAULT_MAX_STEPS = 1000


class EnvInfoError(MsviperError, KeyError):
    """A question about a scenario the probe did not see."""

    def __str__(self) -> str:  # KeyError quotes its message; keep it readable
        return str(self.args[0]) if self.args else ""


@dataclass(frozen=True, eq=False)
class EnvInfo:
    """Facts about an env, read from the envs a factory made (see :func:`probe_env`).

    Attributes
    ----------
    observation_space, action_space:
        The spaces of the first probed scenario's env.
    action_table:
        The env's ``action_table`` (an :class:`~msviper_gym.actions.ActionTable`, or ``None``
        when the env has none).
    layout:
        The :class:`~msviper_gym.layout.FeatureLayout` of the observations, or ``None``.
    dt:
        Simulated seconds per step (the env's ``dt``), or ``None``.
    horizons:
        ``max_episode_steps`` per probed scenario (``None`` where unbounded).
    spaces:
        ``(observation_space, action_space)`` per probed scenario.
    scenario_names:
        The scenarios the factory declares, in curriculum order (``None`` when it declares none).
    episode_info_keys:
        The ``info`` entries the env declares in ``metadata["episode_info_keys"]``: values that
        measure the whole episode so far (e.g. a share of its steps), kept per episode by the
        evaluation runner; ``()`` when it declares none.
    """

    observation_space: Any
    action_space: Any
    action_table: Any
    layout: Any
    dt: float | None
    horizons: Mapping[str | None, int | None]
    spaces: Mapping[str | None, tuple[Any, Any]]
    scenario_names: tuple[str, ...] | None = None
    episode_info_keys: tuple[str, ...] = ()

    @property
    def scenarios(self) -> tuple[str | None, ...]:
        """The probed scenarios, in the order they were probed."""
        return tuple(self.horizons)

    @property
    def n_actions(self) -> int | None:
        """Size of a discrete action space (``None`` for other spaces)."""
        n = getattr(self.action_space, "n", None)
        return None if n is None else int(n)

    @property
    def action_names(self) -> list[str] | None:
        """The action table's names, or ``None``."""
        names = getattr(self.action_table, "names", None)
        return list(names) if names is not None else None

    @property
    def feature_names(self) -> list[str] | None:
        """The layout's feature names, or ``None``."""
        names = getattr(self.layout, "names", None)
        return list(names) if names is not None else None

    def _check(self, scenario: str | None) -> None:
        if scenario not in self.horizons:
            raise EnvInfoError(
                f"scenario {scenario!r} was not probed; the probe saw {list(self.horizons)} "
                "(pass every scenario you will run to probe_env)"
            )

    def horizon(self, scenario: str | None) -> int | None:
        """``max_episode_steps`` of ``scenario``'s env (``None`` when unbounded)."""
        self._check(scenario)
        return self.horizons[scenario]

    def max_steps(self, scenario: str | None, max_steps: int | None = None) -> int:
        """The step cap of an episode in ``scenario``: ``max_steps`` if given, else the
        horizon, else :data:`DEFAULT_MAX_STEPS`."""
        if max_steps:
            return int(max_steps)
        return int(self.horizon(scenario) or DEFAULT_MAX_STEPS)


def _scenario_list(scenarios: Any) -> list[str | None]:
    if scenarios is None or isinstance(scenarios, str):
        return [scenarios]
    out = list(dict.fromkeys(scenarios))
    return out or [None]


def _check_same_spaces(spaces: Mapping[str | None, tuple[Any, Any]]) -> None:
    """One policy acts in every probed scenario: their observation and action spaces must agree
    (a Box's shape and dtype, a Discrete's size; bounds may differ)."""
    from gymnasium.spaces import Box, Discrete

    from msviper_gym.errors import SpaceMismatchError

    def key(space: Any) -> Any:
        if isinstance(space, Box):
            return ("Box", tuple(space.shape), str(space.dtype))
        if isinstance(space, Discrete):
            return ("Discrete", int(space.n), int(space.start))
        return (type(space).__name__, repr(space))

    items = list(spaces.items())
    first, (obs0, act0) = items[0]
    for scenario, (obs, act) in items[1:]:
        for what, mine, theirs in (("observation", obs, obs0), ("action", act, act0)):
            if key(mine) != key(theirs):
                raise SpaceMismatchError(
                    f"scenario {scenario!r} has {what} space {_brief(mine)} but scenario "
                    f"{first!r} has {_brief(theirs)}; one policy needs the same spaces in every "
                    "scenario it runs in"
                )


def _brief(space: Any) -> str:
    shape = getattr(space, "shape", None)
    n = getattr(space, "n", None)
    return f"{type(space).__name__}({n if n is not None else shape})"


def probe_env(
    make_env: Any, scenarios: str | Iterable[str | None] | None = None, *, seed: int = 0
) -> EnvInfo:
    """Build one env per distinct scenario (in order), read it and close it.

    Making each env checks every scenario name before any work. The first scenario's env gives
    the spaces, the action table, the layout and ``dt``; every env gives its horizon and
    spaces.

    Parameters
    ----------
    make_env:
        An env id or a factory ``make_env(scenario, seed) -> Env``.
    scenarios:
        A scenario name, ``None`` (the env's default), or several of them.
    seed:
        What the factory receives.
    """
    from msviper_gym.layout import get_feature_layout

    factory = as_env_factory(make_env)
    horizons: dict[str | None, int | None] = {}
    spaces: dict[str | None, tuple[Any, Any]] = {}
    first: dict[str, Any] = {}
    for scenario in _scenario_list(scenarios):
        env = factory(scenario, int(seed))
        try:
            horizons[scenario] = env_horizon(env)
            spaces[scenario] = (env.observation_space, env.action_space)
            if not first:
                dt = env_attr(env, "dt")
                try:
                    dt = float(dt) if dt is not None else None
                except (TypeError, ValueError):
                    dt = None
                first = dict(
                    action_table=env_attr(env, "action_table"),
                    layout=get_feature_layout(env),
                    dt=dt,
                    episode_info_keys=_episode_info_keys(env),
                )
        finally:
            env.close()
    _check_same_spaces(spaces)
    names_of = getattr(factory, "scenario_names", None)
    names = names_of() if callable(names_of) else None
    obs_space, act_space = next(iter(spaces.values()))
    return EnvInfo(
        observation_space=obs_space,
        action_space=act_space,
        action_table=first["action_table"],
        layout=first["layout"],
        dt=first["dt"],
        horizons=MappingProxyType(horizons),
        spaces=MappingProxyType(spaces),
        scenario_names=tuple(names) if names else None,
        episode_info_keys=first["episode_info_keys"],
    )


def _episode_info_keys(env: Any) -> tuple[str, ...]:
    """``metadata["episode_info_keys"]`` of ``env``, checked to be a sequence of key names."""
    keys = (getattr(env, "metadata", None) or {}).get("episode_info_keys", ())
    if isinstance(keys, str) or not all(isinstance(k, str) for k in keys):
        raise EnvInfoError(
            f"metadata['episode_info_keys'] must be a sequence of info key names, got {keys!r}"
        )
    return tuple(keys)
