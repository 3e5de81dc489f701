"""Checks shared by the settings dataclasses of the demo and the experiments."""

from __future__ import annotations

from collections.abc import Iterable
from typing import Any

__all__ = ["check_positive_ints"]


def check_positive_ints(
    settings: Any,
    names: Iterable[str],
    error: type[Exception],
    *,
    optional: Iterable[str] = (),
) -> None:
    """Raise ``error`` unless every attribute in ``names`` is an int >= 1 and every one in
    ``optional`` is such an int or ``None``."""
    for name in names:
        value = getattr(settings, name)
        if isinstance(value, bool) or not isinstance(value, int) or value < 1:
            raise error(f"{name} must be a positive integer, got {value!r}")
    for name in optional:
        value = getattr(settings, name)
        if value is not None and (not isinstance(value, int) or value < 1):
            raise error(f"{name} must be a positive integer or None, got {value!r}")
