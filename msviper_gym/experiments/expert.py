"""The expert of a run: which file, and the loaded expert."""

from __future__ import annotations

from pathlib import Path
from typing import Any

from msviper_gym.experiments.spec import RunSpecError

__all__ = ["load_run_expert", "resolve_expert_path"]


def resolve_expert_path(
    path: str | None, expert: Any = None, *, error: type[RunSpecError] = RunSpecError
) -> Path:
    """The expert file to use: ``path``, or the shipped Indoor expert when ``path`` is ``None``;
    checked to exist unless an ``expert`` object is given (then its name stands for the path).
    Raises ``error`` (one line) for a missing file."""
    if path is not None:
        if expert is None and not Path(path).is_file():
            raise error(
                f"expert file {path!r} does not exist; expected an SB3 model .zip (--expert ZIP)"
            )
        return Path(path)
    if expert is not None:
        return Path(str(getattr(expert, "name", "expert")))
    from msviper_gym.resources import expert_path as shipped

    try:
        return shipped("indoor")
    except FileNotFoundError as exc:
        raise error(f"{exc}; pass --expert ZIP to use another expert") from None


def load_run_expert(path: Path, expert: Any = None) -> Any:
    """``expert`` as an :class:`~msviper_gym.experts.Expert` when given, else the expert
    loaded from ``path``."""
    from msviper_gym.experts import as_expert, load_expert

    return as_expert(expert) if expert is not None else load_expert(path)
