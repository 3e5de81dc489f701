"""The exception hierarchy of msviper-gym.

Every error the library raises on purpose derives from :class:`MsviperError`, so that callers
(and the CLI) can tell a user mistake from a bug. Subclasses also derive from the matching
built-in (``ValueError`` ...) so ordinary ``except ValueError`` code keeps working.
"""

from __future__ import annotations

import difflib
from collections.abc import Iterable

__all__ = ["MsviperError", "did_you_mean"]


class MsviperError(Exception):
    """Base class of the errors msviper-gym raises for bad input."""


def did_you_mean(name: str, valid: Iterable[str]) -> str:
    """Return ``" Did you mean 'x'?"`` for the closest valid name, or ``""`` when none is close."""
    match = difflib.get_close_matches(name, list(valid), n=1, cutoff=0.5)
    return f" Did you mean {match[0]!r}?" if match else ""
