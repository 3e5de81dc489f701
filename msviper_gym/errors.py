"""The exception hierarchy of msviper-gym, and the one way to word "unknown name" errors.

Every error the library raises on purpose derives from :class:`MsviperError`, so that callers
(and the CLI) can tell a user mistake from a bug. Subclasses also derive from the matching
built-in (``ValueError``, ``KeyError`` ...) so ordinary ``except ValueError`` code keeps working.

Each class is defined once, here or in the module that owns the idea; a class that several
modules raise (:class:`UnknownScenarioError`, :class:`UnknownOptionError`,
:class:`SpaceMismatchError`, :class:`RegistryError`) lives here and is re-exported where it has
always been importable from.

A bad name is reported the same way everywhere, by :func:`unknown_name_message`::

    >>> unknown_name_message("backend", "numbra", ["numpy", "numba"])
    "unknown backend 'numbra'; expected one of ['numpy', 'numba']. Did you mean 'numba'?"

Values are shown with :func:`short_repr`, so that a huge value pasted by mistake gives one
readable line (its head and its length) rather than a wall of text.
"""

from __future__ import annotations

import difflib
from collections.abc import Iterable
from typing import Any

__all__ = [
    "MAX_VALUE_CHARS",
    "MsviperError",
    "RegistryError",
    "SpaceMismatchError",
    "UnknownOptionError",
    "UnknownScenarioError",
    "did_you_mean",
    "short_repr",
    "unknown_name_message",
]

#: Longest ``repr`` of a received value that an error message shows in full.
MAX_VALUE_CHARS = 200
#: How many valid names a message lists before it elides the rest.
MAX_LISTED = 40


class MsviperError(Exception):
    """Base class of the errors msviper-gym raises for bad input."""


class _ReadableKeyError(KeyError):
    """A ``KeyError`` whose message prints as written (``KeyError`` would quote it)."""

    def __str__(self) -> str:
        return str(self.args[0]) if self.args else ""


class RegistryError(MsviperError, ValueError):
    """``registry.toml`` (or a registry given by the user) is malformed, or clashes with Gymnasium's."""


class UnknownScenarioError(MsviperError, _ReadableKeyError):
    """A scenario name that the scenario file (or an env factory) does not define."""


class UnknownOptionError(MsviperError, _ReadableKeyError):
    """An option nothing declares: an env's reset option, or a plugin option that neither the
    detector nor the modifier knows."""


class SpaceMismatchError(MsviperError, ValueError):
    """An observation or action space does not fit what uses it (an expert, a tree, an env)."""


def short_repr(value: Any, limit: int = MAX_VALUE_CHARS) -> str:
    """``repr(value)``, cut to ``limit`` characters with the full length said when longer."""
    text = repr(value)
    if len(text) <= limit:
        return text
    return f"{text[:limit]}... ({len(text)} chars)"


def did_you_mean(name: Any, valid: Iterable[Any]) -> str:
    """Return ``" Did you mean 'x'?"`` for the closest valid name, or ``""`` when none is close."""
    text = str(name)
    if len(text) > MAX_VALUE_CHARS:  # nothing that long is a typo of a name
        return ""
    match = difflib.get_close_matches(text, [str(v) for v in valid], n=1, cutoff=0.5)
    return f" Did you mean {match[0]!r}?" if match else ""


def _listing(valid: list[Any]) -> str:
    if len(valid) <= MAX_LISTED:
        return repr(valid)
    head = ", ".join(repr(v) for v in valid[:MAX_LISTED])
    return f"[{head}, ... ({len(valid)} in all)]"


def unknown_name_message(
    kind: str,
    value: Any,
    valid: Iterable[Any],
    *,
    where: str | None = None,
    context: str | None = None,
    expected: str = "one of",
    hint: bool = True,
) -> str:
    """The one wording of "this name is not one of those": what was received, what was
    expected, and the nearest valid name.

    Parameters
    ----------
    kind:
        What the name names ("backend", "scenario", "reset option"); ``""`` for none.
    value:
        The name received (shown with :func:`short_repr`).
    valid:
        The names accepted, in the order they are listed.
    where:
        A location put first (``"indoor.toml: [scenarios.empty]"``).
    context:
        Words after the value (``"for MSViper/Indoor-v0"``).
    expected:
        ``"one of"`` (a single name is wanted) or ``"some of"`` (each of several names).
    hint:
        Add :func:`did_you_mean`'s suggestion.

    Examples
    --------
    >>> unknown_name_message("reset option", "scenaro", ["scenario", "layout"], expected="some of")
    "unknown reset option 'scenaro'; expected some of ['scenario', 'layout']. Did you mean 'scenario'?"
    """
    valid = list(valid)
    subject = f"unknown {kind} " if kind else "unknown "
    text = subject + short_repr(value)
    if context:
        text += f" {context}"
    text += f"; expected {expected} {_listing(valid)}."
    if where:
        text = f"{where}: {text}"
    if hint:
        text += did_you_mean(value, valid)
    return text
