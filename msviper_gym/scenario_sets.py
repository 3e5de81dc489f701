"""Scenario sets of any Gymnasium env: a curriculum of ``(env id, keyword arguments)`` stages.

Our own envs declare their scenarios in their own TOML files (``envs/indoor.toml``). A scenario
set lets any registered env (CartPole, highway-env, your own) be distilled over several
scenarios: each *stage* names an env id and the keyword arguments ``gym.make`` gets for it, and
the stages, in order, are the curriculum. Build one in code::

    ScenarioSet.from_pairs([("CartPole-v1", {"max_episode_steps": 100}),
                            ("CartPole-v1", {})], names=["short", "full"])

or write a scenario-set file and read it with :func:`load_scenario_set` (``envs/highway.toml``
is one)::

    schema_version = 1
    description = "..."                # optional
    imports = ["highway_env"]          # optional: modules whose import registers the env ids
    curriculum = ["a", "b", "a"]       # optional: stage order, repetition allowed
                                       # (default: the [[stages]] in file order)

    [shared]                           # optional: merged into every stage's kwargs
    max_episode_steps = 40             # (tables merged key by key, the stage wins)
    [shared.config]                    # ``config`` is a kwarg like any other:
    action = {type = "DiscreteMetaAction"}   # gym.make(env_id, config={...})

    [info]                             # optional: info keys the pipeline reads, taken from
    collision = "crashed"              # the env's own (highway-env says crashed), so that
                                       # collision rates are measured; copied every step

    [layout]                           # optional: names of the flat observation's features
    names = ["x", "v"]                 # one per feature, and optionally
    groups = ["pos", "vel"]            # their groups (default "obs"); or, for a 2-D
    # rows = ["ego", "vehicle[1]"]     # observation flattened row by row, rows x columns
    # columns = ["x", "vx"]            # named "<row>.<column>", grouped by
    # row_groups = ["ego", "vehicle"]  # row_groups (default: the row names)

    [[stages]]
    name = "a"                         # unique; what Distiller(scenarios=...) names
    env_id = "MyEnv-v0"
    timesteps = 100000                 # optional: the expert's training budget here
    kwargs = {max_episode_steps = 50}  # optional: gym.make keyword arguments
    config = {lanes_count = 3}         # optional: shorthand for kwargs.config

Every key is validated: an unknown key, a value of the wrong type or an unknown stage name is
an error naming what was received and the nearest valid name. The stages' observation and
action spaces are checked for agreement when envs are made
(:class:`~msviper_gym.rollouts.ScenarioSetFactory`).
"""

from __future__ import annotations

import copy
import importlib
import sys
from collections.abc import Iterable, Mapping, Sequence
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

from msviper_gym.errors import MsviperError, unknown_name_message
from msviper_gym.layout import Feature, FeatureLayout

if sys.version_info >= (3, 11):
    import tomllib
else:  # pragma: no cover - exercised on Python 3.10 only
    import tomli as tomllib

__all__ = [
    "SCHEMA_VERSION",
    "ScenarioSet",
    "ScenarioSetError",
    "Stage",
    "is_scenario_set_file",
    "load_scenario_set",
    "table_layout",
]

#: The schema version this reader understands.
SCHEMA_VERSION = 1

_TOP = (
    "schema_version", "description", "imports", "curriculum", "shared", "info", "layout", "stages",
)
_STAGE = ("name", "env_id", "timesteps", "kwargs", "config")
_LAYOUT = ("names", "groups", "rows", "columns", "row_groups")


class ScenarioSetError(MsviperError, ValueError):
    """A malformed scenario set: bad key, value, stage name or layout."""


def merge(base: Mapping[str, Any], override: Mapping[str, Any]) -> dict[str, Any]:
    """``base`` updated by ``override``; tables present in both are merged key by key."""
    out = copy.deepcopy(dict(base))
    for key, value in override.items():
        if isinstance(value, Mapping) and isinstance(out.get(key), Mapping):
            out[key] = merge(out[key], value)
        else:
            out[key] = copy.deepcopy(value)
    return out


def table_layout(
    rows: Sequence[str], columns: Sequence[str], row_groups: Sequence[str] | None = None
) -> FeatureLayout:
    """The layout of a 2-D observation flattened row by row (C order): feature
    ``rows[i] * len(columns) + j`` is named ``"<rows[i]>.<columns[j]>"`` and belongs to group
    ``row_groups[i]`` (default: the row's name)."""
    groups = list(row_groups) if row_groups is not None else list(rows)
    if len(groups) != len(rows):
        raise ScenarioSetError(
            f"layout: {len(groups)} row_groups for {len(rows)} rows; expected one group per row"
        )
    return FeatureLayout(
        Feature(name=f"{row}.{col}", group=group)
        for row, group in zip(rows, groups, strict=True)
        for col in columns
    )


@dataclass(frozen=True)
class Stage:
    """One stage of a scenario set: ``gym.make(env_id, **kwargs)``."""

    name: str
    env_id: str
    kwargs: Mapping[str, Any] = field(default_factory=dict)
    timesteps: int | None = None

    def make_kwargs(self) -> dict[str, Any]:
        """A fresh copy of the ``gym.make`` keyword arguments."""
        return copy.deepcopy(dict(self.kwargs))


@dataclass(frozen=True)
class ScenarioSet:
    """Stages (unique names), their curriculum order and the observation's feature layout."""

    stages: tuple[Stage, ...]
    curriculum: tuple[str, ...] = ()
    imports: tuple[str, ...] = ()
    layout: FeatureLayout | None = None
    description: str = ""
    source: str | None = None
    #: ``{our info key: the env's info key}`` (e.g. ``{"collision": "crashed"}``).
    info_aliases: Mapping[str, str] = field(default_factory=dict)

    def __post_init__(self) -> None:
        where = f"{self.source}: " if self.source else ""
        if not self.stages:
            raise ScenarioSetError(f"{where}a scenario set needs at least one stage")
        names = [s.name for s in self.stages]
        dup = sorted({n for n in names if names.count(n) > 1})
        if dup:
            raise ScenarioSetError(f"{where}stage name(s) {dup} are listed twice; names must be unique")
        if not self.curriculum:
            object.__setattr__(self, "curriculum", tuple(names))
        for name in self.curriculum:
            if name not in names:
                raise ScenarioSetError(
                    unknown_name_message("stage", name, names, where=f"{where}curriculum".strip())
                )

    # ------------------------------------------------------------------ building
    @classmethod
    def from_pairs(
        cls,
        pairs: Iterable[tuple[str, Mapping[str, Any] | None]],
        *,
        names: Sequence[str] | None = None,
        feature_names: Sequence[str] | None = None,
        imports: Sequence[str] = (),
    ) -> ScenarioSet:
        """A scenario set from ``(env id, gym.make kwargs)`` pairs, in curriculum order. Stage
        names default to the env id, suffixed ``#k`` when an id repeats."""
        pairs = [(str(env_id), dict(kwargs or {})) for env_id, kwargs in pairs]
        if names is None:
            ids = [p[0] for p in pairs]
            names = [
                e if ids.count(e) == 1 else f"{e}#{ids[:k].count(e)}" for k, e in enumerate(ids)
            ]
        elif len(names) != len(pairs):
            raise ScenarioSetError(f"{len(names)} names for {len(pairs)} (env id, kwargs) pairs")
        layout = FeatureLayout.from_names(feature_names, "obs") if feature_names else None
        return cls(
            stages=tuple(Stage(str(n), e, k) for n, (e, k) in zip(names, pairs, strict=True)),
            imports=tuple(imports),
            layout=layout,
        )

    # ------------------------------------------------------------------ questions
    @property
    def names(self) -> tuple[str, ...]:
        """The stage names, in file order."""
        return tuple(s.name for s in self.stages)

    @property
    def timesteps(self) -> tuple[int | None, ...]:
        """The training budget of each curriculum entry (``None`` where not given)."""
        return tuple(self.stage(n).timesteps for n in self.curriculum)

    def stage(self, name: str) -> Stage:
        """The stage called ``name``; an unknown name names the nearest one."""
        for s in self.stages:
            if s.name == name:
                return s
        from msviper_gym.errors import UnknownScenarioError

        raise UnknownScenarioError(
            unknown_name_message("scenario", name, self.names, context=self._context())
        )

    def _context(self) -> str:
        return f"in scenario set {self.source}" if self.source else "in the scenario set"

    def import_modules(self) -> None:
        """Import the modules that register the stages' env ids (``imports``)."""
        for module in self.imports:
            try:
                importlib.import_module(module)
            except ImportError as exc:
                raise ScenarioSetError(
                    f"{self.source or 'scenario set'}: imports {module!r}, which cannot be "
                    f"imported ({exc}); install it (e.g. pip install {module.replace('_', '-')})"
                ) from None

    def describe(self) -> str:
        """A stable description (pins the env of a distillation run)."""
        parts = [f"{s.name}={s.env_id}{sorted(s.kwargs.items())!r}" for s in self.stages]
        text = "scenario-set " + " ".join(parts) + f" curriculum={list(self.curriculum)!r}"
        if self.info_aliases:
            text += f" info={sorted(self.info_aliases.items())!r}"
        return text


# ---------------------------------------------------------------------------- reading
def is_scenario_set_file(text: Any) -> bool:
    """Whether ``text`` names a scenario-set file (a path ending in ``.toml``)."""
    return isinstance(text, str | Path) and str(text).endswith(".toml")


def _str_list(value: Any, what: str) -> tuple[str, ...]:
    if not isinstance(value, list) or not all(isinstance(v, str) and v for v in value):
        raise ScenarioSetError(f"{what} must be a list of non-empty strings, got {value!r}")
    return tuple(value)


def _table(value: Any, what: str) -> dict[str, Any]:
    if not isinstance(value, Mapping):
        raise ScenarioSetError(f"{what} must be a table, got {type(value).__name__} {value!r}")
    return dict(value)


def _read_layout(data: Mapping[str, Any], where: str) -> FeatureLayout:
    unknown = sorted(set(data) - set(_LAYOUT))
    if unknown:
        raise ScenarioSetError(
            unknown_name_message("key", unknown[0], _LAYOUT, where=f"{where}[layout]", expected="some of")
        )
    if "names" in data and ("rows" in data or "columns" in data):
        raise ScenarioSetError(f"{where}[layout]: give names (and groups) or rows and columns, not both")
    if "names" in data:
        names = _str_list(data["names"], f"{where}[layout] names")
        groups = _str_list(data["groups"], f"{where}[layout] groups") if "groups" in data else None
        if groups is not None and len(groups) != len(names):
            raise ScenarioSetError(
                f"{where}[layout]: {len(groups)} groups for {len(names)} names; expected one each"
            )
        return FeatureLayout(
            Feature(name=n, group=g) for n, g in zip(names, groups or ["obs"] * len(names), strict=True)
        )
    if "rows" in data and "columns" in data:
        row_groups = data.get("row_groups")
        return table_layout(
            _str_list(data["rows"], f"{where}[layout] rows"),
            _str_list(data["columns"], f"{where}[layout] columns"),
            _str_list(row_groups, f"{where}[layout] row_groups") if row_groups is not None else None,
        )
    raise ScenarioSetError(f"{where}[layout]: expected names = [...] or rows = [...] and columns = [...]")


def read_scenario_set(data: Mapping[str, Any], source: str | None = None) -> ScenarioSet:
    """Validate a parsed scenario-set document (the TOML file as a dict)."""
    where = f"{source}: " if source else ""
    unknown = sorted(set(data) - set(_TOP))
    if unknown:
        raise ScenarioSetError(
            unknown_name_message("key", unknown[0], _TOP, where=where.rstrip(": ") or None, expected="some of")
        )
    version = data.get("schema_version")
    if version != SCHEMA_VERSION:
        raise ScenarioSetError(
            f"{where}schema_version = {version!r}; this reader understands {SCHEMA_VERSION}"
        )
    shared = _table(data.get("shared", {}), f"{where}[shared]")
    stages = data.get("stages")
    if not isinstance(stages, list) or not stages:
        raise ScenarioSetError(f"{where}expected one or more [[stages]] tables, got {stages!r}")
    out = []
    for i, table in enumerate(stages):
        at = f"{where}[[stages]] #{i + 1}"
        table = _table(table, at)
        bad = sorted(set(table) - set(_STAGE))
        if bad:
            raise ScenarioSetError(unknown_name_message("key", bad[0], _STAGE, where=at, expected="some of"))
        for key in ("name", "env_id"):
            if not isinstance(table.get(key), str) or not table[key]:
                raise ScenarioSetError(f"{at}: {key} must be a non-empty string, got {table.get(key)!r}")
        steps = table.get("timesteps")
        if steps is not None and (isinstance(steps, bool) or not isinstance(steps, int) or steps < 1):
            raise ScenarioSetError(f"{at} ({table['name']}): timesteps must be an integer >= 1, got {steps!r}")
        kwargs = _table(table.get("kwargs", {}), f"{at} ({table['name']}) kwargs")
        if "config" in table:
            if "config" in kwargs:
                raise ScenarioSetError(f"{at} ({table['name']}): config is given twice (config and kwargs.config)")
            kwargs["config"] = _table(table["config"], f"{at} ({table['name']}) config")
        out.append(Stage(table["name"], table["env_id"], merge(shared, kwargs), steps))
    info = _table(data.get("info", {}), f"{where}[info]")
    for key, value in info.items():
        if not isinstance(value, str) or not value or value == key:
            raise ScenarioSetError(
                f"{where}[info] {key}: expected the name of another key of the env's info "
                f"(a non-empty string), got {value!r}"
            )
    description = data.get("description", "")
    if not isinstance(description, str):
        raise ScenarioSetError(f"{where}description must be a string, got {description!r}")
    return ScenarioSet(
        stages=tuple(out),
        curriculum=_str_list(data["curriculum"], f"{where}curriculum") if "curriculum" in data else (),
        imports=_str_list(data["imports"], f"{where}imports") if "imports" in data else (),
        layout=_read_layout(_table(data["layout"], f"{where}[layout]"), where) if "layout" in data else None,
        description=description,
        source=source,
        info_aliases=info,
    )


def load_scenario_set(path: str | Path) -> ScenarioSet:
    """Read and validate a scenario-set file (see the module docstring for its format)."""
    p = Path(path)
    if not p.is_file():
        raise ScenarioSetError(f"scenario-set file {str(p)!r} does not exist")
    try:
        data = tomllib.loads(p.read_text(encoding="utf-8"))
    except tomllib.TOMLDecodeError as exc:
        raise ScenarioSetError(f"{p}: not valid TOML: {exc}") from None
    return read_scenario_set(data, str(p))
