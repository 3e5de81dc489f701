"""Locate the data files that ship with msviper-gym: ``registry.toml``, ``envs/*.toml`` and the
trained experts in ``experts/<name>/`` (``expert.zip`` plus its ``manifest.json``).

In a wheel they live in ``msviper_gym/_data`` (force-included at build time, see
``pyproject.toml``). In a source checkout or an editable install they live at the top of the
repository, beside ``pyproject.toml``; that location is used when the packaged copy is absent.
"""

from __future__ import annotations

import os
from pathlib import Path
from typing import Any

_PACKAGE_DIR = Path(__file__).resolve().parent

__all__ = [
    "DEFAULT_EXPERT",
    "data_dir",
    "expert_path",
    "registry_path",
    "resolve_expert_path",
    "scenario_path",
    "shipped_experts",
]

#: The shipped expert used when a run names none (trained on ``MSViper/Indoor-v0``).
DEFAULT_EXPERT = "indoor"


def data_dir() -> Path:
    """Return the directory that holds ``registry.toml`` and ``envs/``."""
    packaged = _PACKAGE_DIR / "_data"
    if (packaged / "registry.toml").is_file():
        return packaged
    source = _PACKAGE_DIR.parent
    if (source / "registry.toml").is_file():
        return source
    raise FileNotFoundError(
        f"msviper-gym data files not found: looked for registry.toml in {packaged} "
        f"(installed wheel) and {source} (source checkout); the installation is incomplete"
    )


def registry_path() -> Path:
    """Return the path of the env index ``registry.toml``."""
    return data_dir() / "registry.toml"


def scenario_path(name: str) -> Path:
    """Return the path of the scenario file ``envs/<name>`` (``.toml`` added when missing)."""
    if not name.endswith(".toml"):
        name = f"{name}.toml"
    path = data_dir() / "envs" / name
    if not path.is_file():
        known = sorted(p.name for p in (data_dir() / "envs").glob("*.toml"))
        raise FileNotFoundError(f"no scenario file {name!r} in {path.parent}; known: {known}")
    return path


def spec_path(name: str) -> Path:
    """Return the path of the shipped property file ``specs/<name>`` (``.toml`` added when
    missing), e.g. ``spec_path("indoor-safety")``."""
    if not name.endswith(".toml"):
        name = f"{name}.toml"
    path = data_dir() / "specs" / name
    if not path.is_file():
        known = sorted(p.name for p in (data_dir() / "specs").glob("*.toml"))
        raise FileNotFoundError(f"no shipped spec {name!r} in {path.parent}; known: {known}")
    return path


def shipped_experts() -> list[str]:
    """Names of the experts that ship with the package (folders of ``experts/``)."""
    root = data_dir() / "experts"
    return sorted(p.name for p in root.iterdir() if (p / "expert.zip").is_file()) if root.is_dir() else []


def expert_path(name: str) -> Path:
    """Return the path of the shipped expert ``experts/<name>/expert.zip``."""
    path = data_dir() / "experts" / name / "expert.zip"
    if not path.is_file():
        from msviper_gym.errors import unknown_name_message

        raise FileNotFoundError(
            unknown_name_message("shipped expert", name, shipped_experts(), context=f"(looked for {path})")
        )
    return path


def resolve_expert_path(
    path: str | os.PathLike[str] | None,
    expert: Any = None,
    *,
    error: type[Exception] = FileNotFoundError,
    default: str = DEFAULT_EXPERT,
) -> Path:
    """The expert file a run uses: ``path``, or the shipped expert ``default`` when ``path`` is
    ``None``.

    The file is checked to exist unless an ``expert`` object is given (then ``path``, or the
    object's ``name``, only labels it). A missing file raises ``error`` with one line that says
    what was looked for and how to give another expert (``--expert ZIP``).
    """
    if path is not None:
        if expert is None and not Path(path).is_file():
            raise error(
                f"expert file {os.fspath(path)!r} does not exist; expected an SB3 model .zip "
                "(--expert ZIP)"
            )
        return Path(path)
    if expert is not None:
        return Path(str(getattr(expert, "name", "expert")))
    try:
        return expert_path(default)
    except FileNotFoundError as exc:
        raise error(f"{str(exc).rstrip('.')}; pass --expert ZIP to use another expert") from None
