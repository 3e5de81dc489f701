"""Register the envs listed in ``registry.toml`` with Gymnasium, and answer questions about them.

Gymnasium 1.x no longer discovers env entry points by itself, so ``import msviper_gym`` calls
:func:`register_envs`. Registration is idempotent: an id that is already registered with the
same specification is left alone, so importing twice (or calling this again) changes nothing.

The registry is the one source of an env's configuration. Its ``scenario_file`` is handed to the
entry point as the ``scenario_file`` keyword (so ``gym.make`` builds the env from the file the
registry names), and :func:`scenario_set` reads the same file with the env family's own reader
(the ``load_scenarios`` of the entry point's module) for anyone who needs the scenario names,
the curriculum or its budgets without building an env::

    scenario_set("MSViper/Indoor-v0").curriculum   # ('empty', 'static', 'pedestrians', 'crowd')
"""

from __future__ import annotations

import importlib
import sys
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

import gymnasium as gym

from msviper_gym.errors import RegistryError, unknown_name_message
from msviper_gym.resources import registry_path

if sys.version_info >= (3, 11):
    import tomllib
else:  # pragma: no cover - exercised on Python 3.10 only
    import tomli as tomllib

__all__ = ["EnvRecord", "RegistryError", "env_record", "load_registry", "register_envs", "scenario_set"]

_REQUIRED = ("id", "entry_point")
_OPTIONAL = (
    "vector_entry_point",
    "max_episode_steps",
    "scenario_file",
    "default_scenario",
    "default_expert",
    "kwargs",
    "notes",
)


@dataclass(frozen=True)
class EnvRecord:
    """One ``[[env]]`` table of ``registry.toml``."""

    id: str
    entry_point: str
    vector_entry_point: str | None = None
    max_episode_steps: int | None = None
    scenario_file: str | None = None
    default_scenario: str | None = None
    default_expert: str | None = None
    kwargs: dict[str, Any] = field(default_factory=dict)
    notes: str = ""

    def spec_kwargs(self) -> dict[str, Any]:
        """Keyword arguments handed to the entry point by ``gym.make``: ``kwargs``, plus
        ``scenario_file`` and ``scenario`` (the default) when the record names them."""
        kwargs = dict(self.kwargs)
        if self.scenario_file is not None:
            kwargs.setdefault("scenario_file", self.scenario_file)
        if self.default_scenario is not None:
            kwargs.setdefault("scenario", self.default_scenario)
        return kwargs

    def scenarios(self) -> Any:
        """The parsed ``scenario_file``, read by the ``load_scenarios`` of the entry point's
        module (the reader the env itself uses); ``None`` when the record names no file."""
        if self.scenario_file is None:
            return None
        module = importlib.import_module(self.entry_point.partition(":")[0])
        reader = getattr(module, "load_scenarios", None)
        if reader is None:
            raise RegistryError(
                f"{self.id}: names scenario_file {self.scenario_file!r} but its entry point's "
                f"module {module.__name__} has no load_scenarios(path) to read it"
            )
        return reader(self.scenario_file)


def load_registry(path: str | Path | None = None) -> list[EnvRecord]:
    """Read and validate a registry file (default: the packaged ``registry.toml``)."""
    path = Path(path) if path is not None else registry_path()
    try:
        data = tomllib.loads(path.read_text(encoding="utf-8"))
    except tomllib.TOMLDecodeError as exc:
        raise RegistryError(f"{path}: not valid TOML: {exc}") from exc
    unknown_top = set(data) - {"env"}
    if unknown_top:
        raise RegistryError(f"{path}: unknown top-level keys {sorted(unknown_top)}; expected [[env]]")
    tables = data.get("env", [])
    if not isinstance(tables, list):
        raise RegistryError(f"{path}: 'env' must be an array of tables ([[env]]), got {type(tables).__name__}")
    records: list[EnvRecord] = []
    seen: set[str] = set()
    for i, table in enumerate(tables):
        where = f"{path}: [[env]] #{i + 1}"
        missing = [k for k in _REQUIRED if k not in table]
        if missing:
            raise RegistryError(f"{where}: missing required key(s) {missing}")
        unknown = sorted(set(table) - set(_REQUIRED) - set(_OPTIONAL))
        if unknown:
            raise RegistryError(
                unknown_name_message(
                    "key", unknown[0], _REQUIRED + _OPTIONAL, where=f"{where} ({table['id']})",
                    expected="some of",
                )
            )
        for key in ("entry_point", "vector_entry_point"):
            value = table.get(key)
            if value is not None and (not isinstance(value, str) or ":" not in value):
                raise RegistryError(f"{where} ({table['id']}): {key} must be 'module:Name', got {value!r}")
        if table["id"] in seen:
            raise RegistryError(f"{where}: id {table['id']!r} is listed twice")
        seen.add(table["id"])
        records.append(EnvRecord(**table))
    return records


#: The records registered so far, by id (filled by :func:`register_envs`).
_RECORDS: dict[str, EnvRecord] = {}


def register_envs(path: str | Path | None = None) -> list[str]:
    """Register every env of a registry file with Gymnasium; return the ids it lists.

    Calling it again with the same file is a no-op. An id already registered by someone else
    with a different entry point is an error rather than a silent overwrite.
    """
    ids = []
    for record in load_registry(path):
        existing = gym.registry.get(record.id)
        if existing is not None:
            if existing.entry_point != record.entry_point:
                raise RegistryError(
                    f"env id {record.id!r} is already registered with entry point "
                    f"{existing.entry_point!r}; msviper-gym's registry wants {record.entry_point!r}"
                )
            _RECORDS.setdefault(record.id, record)
            ids.append(record.id)
            continue
        _RECORDS[record.id] = record
        gym.register(
            id=record.id,
            entry_point=record.entry_point,
            vector_entry_point=record.vector_entry_point,
            max_episode_steps=record.max_episode_steps,
            kwargs=record.spec_kwargs(),
        )
        ids.append(record.id)
    return ids


def env_record(env_id: str) -> EnvRecord:
    """The registry record of ``env_id`` (registered from ``registry.toml`` or a user registry);
    an id that no registry lists raises :class:`RegistryError` with the nearest one."""
    if not _RECORDS:
        register_envs()
    plain = env_id.rpartition(":")[2]  # gym.make's "module:id" form
    try:
        return _RECORDS[plain]
    except KeyError:
        raise RegistryError(
            unknown_name_message("env id", env_id, sorted(_RECORDS), context="in msviper-gym's registry")
        ) from None


def scenario_set(env_id: str) -> Any:
    """The scenario set of a registered env (its names, ``curriculum``, ``timesteps`` ...), read
    from the registry's ``scenario_file`` without building an env; ``None`` for an id that no
    msviper-gym registry lists or whose record names no scenario file.

    The path of a scenario-set file (``*.toml``: stages of any env ids with their ``gym.make``
    keyword arguments, e.g. ``envs/highway.toml``) is read by
    :func:`msviper_gym.scenario_sets.load_scenario_set`."""
    from msviper_gym.scenario_sets import is_scenario_set_file, load_scenario_set

    if is_scenario_set_file(env_id):
        return load_scenario_set(env_id)
    if not _RECORDS:
        register_envs()
    record = _RECORDS.get(env_id.rpartition(":")[2])
    return record.scenarios() if record is not None else None
