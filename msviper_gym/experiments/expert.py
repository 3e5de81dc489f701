"""The expert of a run: which file, and the loaded expert."""

from __future__ import annotations

from pathlib import Path
from typing import Any

from msviper_gym import resources
from msviper_gym.experiments.spec import RunSpecError

__all__ = ["load_run_expert", "resolve_expert_path"]


def resolve_expert_path(
    path: str | None, expert: Any = None, *, error: type[RunSpecError] = RunSpecError
) -> Path:
    """The expert file to use: ``path``, or the shipped Indoor expert when ``path`` is ``None``;
    checked to exist unless an ``expert`` object is given (then its name stands for the path).
    Raises ``error`` (one line) for a missing file
    (:func:`msviper_gym.resources.resolve_expert_path` with the run's error class)."""
    return resources.resolve_expert_path(path, expert, error=error)


def load_run_expert(path: Path, expert: Any = None) -> Any:
    """``expert`` as an :class:`~msviper_gym.experts.Expert` when given, else the expert
    loaded from ``path``."""
    from msviper_gym.experts import as_expert, load_expert

    return as_expert(expert) if expert is not None else load_expert(path)
