"""The machinery every env family's scenario file shares (``envs/<family>.toml``).

Each family (indoor, find-and-follow, terrain) keeps its own records, its own feasibility checks
and its own error class; what they have in common lives here once:

* :class:`ValueReader` - the value checkers of TOML tables (typed numbers with ranges, counts,
  ``[low, high]`` ranges, strings, choices, name lists) and :meth:`ValueReader.table`, which
  refuses unknown keys with the nearest valid name. A reader raises the family's error class.
* :class:`ScenarioSetChecks` - the part of a ``ScenarioSet`` every family has: the checks of
  :meth:`~ScenarioSetChecks.check_scenarios` (at least one scenario, each filed under its own
  name, the curriculum's ``order`` and ``stress`` names defined, one training budget per stage),
  :attr:`~ScenarioSetChecks.names` and :meth:`~ScenarioSetChecks.get`.
* :func:`check_header`, :func:`read_curriculum`, :func:`read_toml` and
  :func:`resolve_scenario_file` - the top-level keys and schema version, the ``[curriculum]``
  table, reading the file and finding a packaged one by name.

Every message names the file (or ``<code>``), the key, what was found and what was expected.
"""

from __future__ import annotations

import math
import sys
from collections.abc import Callable, Iterable, Mapping
from pathlib import Path
from typing import Any

from msviper_gym.errors import UnknownScenarioError, unknown_name_message
from msviper_gym.resources import scenario_path

if sys.version_info >= (3, 11):
    import tomllib
else:  # pragma: no cover - exercised on Python 3.10 only
    import tomli as tomllib

__all__ = [
    "Checker",
    "Count",
    "Range",
    "ScenarioSetChecks",
    "ValueReader",
    "check_header",
    "merge_scenario",
    "read_curriculum",
    "read_toml",
    "resolve_scenario_file",
]

Range = tuple[float, float]
Count = tuple[int, int]
#: A value checker: takes (where, value) and returns the normalised value or raises.
Checker = Callable[[str, Any], Any]


def _type_name(value: Any) -> str:
    return type(value).__name__


class ValueReader:
    """The value checkers of a scenario file, raising ``error`` (the family's error class).

    Each checker takes ``(where, value)`` - ``where`` is the file and key, as the message
    starts with it - and returns the normalised value; the factories (:meth:`float_`,
    :meth:`int_`, ...) build a checker for the given bounds.
    """

    def __init__(self, error: type[Exception]) -> None:
        self.error = error

    def number(self, where: str, value: Any) -> float:
        """Any int or float (not a bool), as a float."""
        if isinstance(value, bool) or not isinstance(value, (int, float)):
            raise self.error(f"{where}: expected a number, got {value!r} ({_type_name(value)})")
        return float(value)

    def float_(
        self,
        low: float | None = None,
        high: float | None = None,
        *,
        finite: bool = True,
        strict: bool = False,
    ) -> Checker:
        """A number within ``[low, high]`` (``(low, high]`` when ``strict``); never NaN, and
        never infinite when ``finite``."""

        def check(where: str, value: Any) -> float:
            x = self.number(where, value)
            if math.isnan(x) or (finite and math.isinf(x)):
                raise self.error(f"{where}: expected a finite number, got {value!r}")
            if low is not None and (x <= low if strict else x < low):
                raise self.error(f"{where}: expected a number {'>' if strict else '>='} {low}, got {value!r}")
            if high is not None and x > high:
                raise self.error(f"{where}: expected a number <= {high}, got {value!r}")
            return x

        return check

    def positive(self, finite: bool = True) -> Checker:
        """A number > 0 (``inf`` allowed unless ``finite``)."""
        base = self.float_(finite=finite)

        def check(where: str, value: Any) -> float:
            x = base(where, value)
            if not x > 0:
                raise self.error(f"{where}: expected a number > 0, got {value!r}")
            return x

        return check

    def int_(self, low: int | None = None) -> Checker:
        """An integer (not a bool) >= ``low``."""

        def check(where: str, value: Any) -> int:
            if isinstance(value, bool) or not isinstance(value, int):
                raise self.error(f"{where}: expected an integer, got {value!r} ({_type_name(value)})")
            if low is not None and value < low:
                raise self.error(f"{where}: expected an integer >= {low}, got {value!r}")
            return int(value)

        return check

    def int_list(self, where: str, value: Any) -> tuple[int, ...]:
        """A list of integers >= 1 (training budgets)."""
        if not isinstance(value, (list, tuple)):
            raise self.error(f"{where}: expected a list of integers, got {value!r} ({_type_name(value)})")
        return tuple(self.int_(1)(f"{where}[{i}]", v) for i, v in enumerate(value))

    def range_(self, low: float | None = None, high: float | None = None) -> Checker:
        """A number or ``[low, high]`` of numbers within the bounds, as a ``(low, high)`` pair."""
        bound = self.float_(low, high)

        def check(where: str, value: Any) -> Range:
            if isinstance(value, (list, tuple)):
                if len(value) != 2:
                    raise self.error(f"{where}: expected a number or [low, high], got {value!r}")
                lo, hi = (bound(where, v) for v in value)
            else:
                lo = hi = bound(where, value)
            if lo > hi:
                raise self.error(f"{where}: expected [low, high] with low <= high, got {value!r}")
            return (lo, hi)

        return check

    def count(self, where: str, value: Any) -> Count:
        """An integer >= 0 or ``[low, high]`` of them, as a ``(low, high)`` pair."""
        if isinstance(value, (list, tuple)):
            if len(value) != 2:
                raise self.error(f"{where}: expected an integer or [low, high], got {value!r}")
            lo, hi = (self.int_(0)(where, v) for v in value)
        else:
            lo = hi = self.int_(0)(where, value)
        if lo > hi:
            raise self.error(f"{where}: expected [low, high] with low <= high, got {value!r}")
        return (lo, hi)

    def pair(self, where: str, value: Any) -> tuple[float, float]:
        """``[x, y]`` of positive numbers (a size)."""
        if not isinstance(value, (list, tuple)) or len(value) != 2:
            raise self.error(f"{where}: expected [x, y], got {value!r}")
        return (self.positive()(where, value[0]), self.positive()(where, value[1]))

    def bool_(self, where: str, value: Any) -> bool:
        """``true`` or ``false``."""
        if not isinstance(value, bool):
            raise self.error(f"{where}: expected true or false, got {value!r}")
        return value

    def str_(self, where: str, value: Any) -> str:
        """A string."""
        if not isinstance(value, str):
            raise self.error(f"{where}: expected a string, got {value!r}")
        return value

    def choice(self, *options: str) -> Checker:
        """One of ``options`` (an unknown one names the nearest)."""

        def check(where: str, value: Any) -> str:
            text = self.str_(where, value)
            if text not in options:
                raise self.error(unknown_name_message("value", value, options, where=where))
            return text

        return check

    def names(self, where: str, value: Any) -> tuple[str, ...]:
        """A list of scenario names."""
        if not isinstance(value, list) or not all(isinstance(v, str) for v in value):
            raise self.error(f"{where}: expected a list of scenario names, got {value!r}")
        return tuple(value)

    def table(self, where: str, value: Any, schema: Mapping[str, Checker], required: bool = False) -> dict:
        """Check a TOML table against ``schema`` (key -> checker); return the checked values.

        An unknown key names the nearest valid one; with ``required``, every key must be given.
        """
        if not isinstance(value, Mapping):
            raise self.error(f"{where}: expected a table, got {value!r} ({_type_name(value)})")
        for key in value:
            if key not in schema:
                raise self.error(unknown_name_message("key", key, schema, where=where, expected="some of"))
        if required:
            missing = [k for k in schema if k not in value]
            if missing:
                raise self.error(f"{where}: missing key(s) {missing}")
        return {k: schema[k](f"{where}.{k}", v) for k, v in value.items()}

    def scenario_table(self, where: str, table: Any, scalars: Mapping[str, Checker],
                       tables: Mapping[str, Mapping[str, Checker]]) -> dict[str, Any]:
        """Check one ``[scenarios.<name>]`` (or ``[defaults]``) table: its scalar keys with
        ``scalars``, its sub-tables with ``tables`` (key -> schema); an unknown key names the
        nearest valid one."""
        if not isinstance(table, Mapping):
            raise self.error(f"{where}: expected a table, got {table!r} ({_type_name(table)})")
        checked: dict[str, Any] = {}
        for key, value in table.items():
            if key in scalars:
                checked[key] = scalars[key](f"{where}.{key}", value)
            elif key in tables:
                checked[key] = self.table(f"{where}.{key}", value, tables[key])
            else:
                raise self.error(
                    unknown_name_message("key", key, [*scalars, *tables], where=where, expected="some of")
                )
        return checked


def merge_scenario(defaults: Mapping[str, Any], own: Mapping[str, Any], scalars: Iterable[str],
                   tables: Mapping[str, type]) -> dict[str, Any]:
    """The keyword arguments of a scenario from its checked ``own`` table over the checked
    ``[defaults]``: a scalar from ``own`` else ``defaults``; a sub-table (key -> record class)
    given in either, key by key, as its record (a sub-table given in neither keeps the
    scenario's default)."""
    merged: dict[str, Any] = {}
    for key in scalars:
        if key in own:
            merged[key] = own[key]
        elif key in defaults:
            merged[key] = defaults[key]
    for key, cls in tables.items():
        if key in defaults or key in own:
            merged[key] = cls(**{**defaults.get(key, {}), **own.get(key, {})})
    return merged


def check_header(data: Mapping[str, Any], source: str, top: Iterable[str], version: int,
                 error: type[Exception]) -> None:
    """Refuse top-level keys outside ``top`` and a ``schema_version`` other than ``version``."""
    top = tuple(top)
    for key in data:
        if key not in top:
            raise error(unknown_name_message("top-level key", key, top, where=source, expected="some of"))
    found = data.get("schema_version", version)
    if found != version:
        raise error(f"{source}: schema_version {found!r} is not supported; expected {version}")


def read_curriculum(data: Mapping[str, Any], source: str, reader: ValueReader) -> dict[str, Any]:
    """The checked ``[curriculum]`` table: ``order`` and ``stress`` (names), ``timesteps``."""
    schema = {"order": reader.names, "stress": reader.names, "timesteps": reader.int_list}
    return reader.table(f"{source}: [curriculum]", data.get("curriculum", {}), schema)


class ScenarioSetChecks:
    """What every family's (frozen dataclass) ``ScenarioSet`` shares.

    The subclass has the fields ``scenarios`` (name -> scenario with a ``name``),
    ``curriculum``, ``stress``, ``timesteps`` and ``source``, and calls
    :meth:`check_scenarios` from its ``__post_init__``.
    """

    scenarios: Mapping[str, Any]
    curriculum: tuple[str, ...]
    stress: tuple[str, ...]
    timesteps: tuple[int, ...]
    source: str

    def check_scenarios(self, error: type[Exception],
                        each: Callable[[str, Any], None] | None = None) -> None:
        """Refuse a set without scenarios, a scenario filed under another name, curriculum
        names that are not scenarios and a number of budgets other than one per stage.

        ``each(key, scenario)``, if given, runs right after each scenario's name is checked.
        """
        if not self.scenarios:
            raise error(f"{self.source}: defines no scenarios")
        for key, scenario in self.scenarios.items():
            if key != scenario.name:
                raise error(f"{self.source}: scenario {key!r} is named {scenario.name!r}")
            if each is not None:
                each(key, scenario)
        for group, names in (("curriculum.order", self.curriculum), ("curriculum.stress", self.stress)):
            for name in names:
                if name not in self.scenarios:
                    raise error(
                        unknown_name_message("scenario", name, self.names, where=f"{self.source}: {group}")
                    )
        if self.timesteps and len(self.timesteps) != len(self.curriculum):
            raise error(
                f"{self.source}: curriculum.timesteps has {len(self.timesteps)} budgets for "
                f"{len(self.curriculum)} stages {list(self.curriculum)}; give one per stage"
            )

    @property
    def names(self) -> list[str]:
        """The scenario names in file order."""
        return list(self.scenarios)

    def get(self, name: str) -> Any:
        """The scenario called ``name``; an unknown name raises :class:`UnknownScenarioError`."""
        try:
            return self.scenarios[name]
        except (KeyError, TypeError):
            raise UnknownScenarioError(
                unknown_name_message("scenario", name, self.names, context=f"in {self.source}")
            ) from None


def read_toml(path: str, error: type[Exception]) -> dict[str, Any]:
    """The parsed TOML file at ``path``; invalid TOML raises ``error`` naming the file."""
    text = Path(path).read_text(encoding="utf-8")
    try:
        return tomllib.loads(text)
    except tomllib.TOMLDecodeError as exc:
        raise error(f"{path}: not valid TOML: {exc}") from exc


def resolve_scenario_file(path: str | Path | None, default: str) -> Path:
    """The absolute scenario file ``path`` names: ``None`` is the packaged ``default``, a bare
    name (``"indoor"``, ``"indoor.toml"``) that is not a file here is a packaged file, anything
    else a path. A missing file raises :class:`FileNotFoundError`."""
    if path is None:
        resolved = scenario_path(default)
    else:
        resolved = Path(path)
        if not resolved.is_file() and resolved.suffix in ("", ".toml") and len(resolved.parts) == 1:
            resolved = scenario_path(str(path))
    if not resolved.is_file():
        raise FileNotFoundError(f"scenario file {str(resolved)!r} does not exist")
    return resolved.resolve()
