"""Register the envs listed in ``registry.toml`` with Gymnasium.

Gymnasium 1.x no longer discovers env entry points by itself, so ``import msviper_gym`` calls
:func:`register_envs`. Registration is idempotent: an id that is already registered with the
same specification is left alone, so importing twice (or calling this again) changes nothing.
"""

from __future__ import annotations

import sys
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

import gymnasium as gym

from msviper_gym.resources import registry_path

if sys.version_info >= (3, 11):
    import tomllib
else:  # pragma: no cover - exercised on Python 3.10 only
    import tomli as tomllib

__all__ = ["EnvRecord", "RegistryError", "load_registry", "register_envs"]

_REQUIRED = ("id", "entry_point")
_OPTIONAL = (
    "vector_entry_point",
    "max_episode_steps",
    "scenario_file",
    "default_scenario",
    "kwargs",
    "notes",
)


class RegistryError(ValueError):
    """``registry.toml`` (or a registry given by the user) is malformed."""


@dataclass(frozen=True)
class EnvRecord:
    """One ``[[env]]`` table of ``registry.toml``."""

    id: str
    entry_point: str
    vector_entry_point: str | None = None
    max_episode_steps: int | None = None
    scenario_file: str | None = None
    default_scenario: str | None = None
    kwargs: dict[str, Any] = field(default_factory=dict)
    notes: str = ""

    def spec_kwargs(self) -> dict[str, Any]:
        """Keyword arguments handed to the entry point by ``gym.make``."""
        kwargs = dict(self.kwargs)
        if self.default_scenario is not None:
            kwargs.setdefault("scenario", self.default_scenario)
        return kwargs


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
        unknown = set(table) - set(_REQUIRED) - set(_OPTIONAL)
        if unknown:
            raise RegistryError(
                f"{where} ({table['id']}): unknown key(s) {sorted(unknown)}; "
                f"expected some of {list(_REQUIRED + _OPTIONAL)}"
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
            ids.append(record.id)
            continue
        gym.register(
            id=record.id,
            entry_point=record.entry_point,
            vector_entry_point=record.vector_entry_point,
            max_episode_steps=record.max_episode_steps,
            kwargs=record.spec_kwargs(),
        )
        ids.append(record.id)
    return ids
