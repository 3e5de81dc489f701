"""The expert of a run: which file, and the loaded expert."""

from __future__ import annotations

import json
from pathlib import Path
from typing import Any

from msviper_gym import resources
from msviper_gym.experiments.spec import RunSpecError

__all__ = [
    "default_expert",
    "expert_env_kwargs",
    "load_run_expert",
    "manifest_env_kwargs",
    "resolve_expert_path",
]


def resolve_expert_path(
    path: str | None,
    expert: Any = None,
    *,
    error: type[RunSpecError] = RunSpecError,
    env_id: str | None = None,
) -> Path:
    """The expert file to use: ``path``, or, when ``path`` is ``None``, the shipped expert of
    ``env_id`` (:func:`default_expert`; without ``env_id`` the shipped Indoor expert); checked
    to exist unless an ``expert`` object is given (then its name stands for the path). Raises
    ``error`` (one line) for a missing file
    (:func:`msviper_gym.resources.resolve_expert_path` with the run's error class)."""
    if env_id is None or path is not None or expert is not None:
        return resources.resolve_expert_path(path, expert, error=error)
    name = default_expert(env_id)
    if name is None:
        raise error(
            f"no shipped expert for {env_id} (registry.toml names a default_expert for "
            f"{', '.join(_envs_with_experts()) or 'no env'}); pass --expert ZIP"
        )
    return resources.resolve_expert_path(None, error=error, default=name)


def default_expert(env_id: str) -> str | None:
    """The shipped expert (a folder of ``experts/``) that ``registry.toml`` names as
    ``default_expert`` of ``env_id``; ``None`` for an env it names none for, or that no
    msviper-gym registry lists."""
    from msviper_gym.registration import RegistryError, env_record

    try:
        return env_record(env_id).default_expert
    except RegistryError:
        return None


def _envs_with_experts() -> list[str]:
    from msviper_gym.registration import load_registry

    return [r.id for r in load_registry() if r.default_expert is not None]


def load_run_expert(path: Path, expert: Any = None) -> Any:
    """``expert`` as an :class:`~msviper_gym.experts.Expert` when given, else the expert
    loaded from ``path``."""
    from msviper_gym.experts import as_expert, load_expert

    return as_expert(expert) if expert is not None else load_expert(path)


def manifest_env_kwargs(
    manifest: Any, path: Path, *, error: type[Exception] = RunSpecError
) -> dict[str, Any]:
    """The ``env_kwargs`` of an expert's parsed ``manifest.json`` (``{}`` without a manifest or
    the key): the env the expert was trained in, e.g. ``{"action_set": "standard"}``. Raises
    ``error`` naming ``path`` when the entry is not a mapping."""
    if not isinstance(manifest, dict):
        return {}
    kwargs = manifest.get("env_kwargs") or {}
    if not isinstance(kwargs, dict):
        raise error(f"{path}: env_kwargs must be a mapping (a JSON object), got {kwargs!r}")
    return dict(kwargs)


def expert_env_kwargs(
    expert_path: Path, *, error: type[Exception] = RunSpecError
) -> dict[str, Any]:
    """The ``env_kwargs`` the expert was trained with, read from the ``manifest.json`` beside
    its ``.zip``, so a tree is distilled and tested in the expert's action set; ``{}`` without a
    manifest. Raises ``error`` for a manifest that is not valid JSON."""
    manifest = Path(expert_path).with_name("manifest.json")
    if not manifest.is_file():
        return {}
    try:
        data = json.loads(manifest.read_text(encoding="utf-8"))
    except ValueError as exc:
        raise error(f"{manifest}: not valid JSON ({exc})") from None
    return manifest_env_kwargs(data, manifest, error=error)
