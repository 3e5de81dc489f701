"""The argument checks every env family shares: ``reset(options=...)`` and ``render_size``.

A mistake is one line naming what was given and what is valid (the nearest key for a typo).
"""

from __future__ import annotations

from collections.abc import Mapping
from typing import Any

import numpy as np

from msviper_gym.errors import MsviperError, UnknownOptionError, short_repr, unknown_name_message

__all__ = ["InvalidOptionsError", "RenderSizeError", "check_options", "check_render_size"]


class InvalidOptionsError(MsviperError, TypeError):
    """``reset(options=...)`` that is not a dict."""


class RenderSizeError(MsviperError, ValueError):
    """A ``render_size`` that is not a positive number of pixels."""


def check_render_size(render_size: Any) -> int:
    """Return ``render_size`` as an ``int`` after refusing anything but a positive integer."""
    if isinstance(render_size, bool) or not isinstance(render_size, int | np.integer):
        raise RenderSizeError(
            f"render_size must be a positive integer (pixels), got {short_repr(render_size)}"
        )
    if not 16 <= int(render_size) <= 8192:
        raise RenderSizeError(
            f"render_size must be between 16 and 8192 pixels, got {int(render_size)}"
        )
    return int(render_size)


def check_options(
    options: dict[str, Any] | None,
    valid: tuple[str, ...],
    *,
    example: str = "{'scenario': 'crowd'}",
    error: type[Exception] = InvalidOptionsError,
) -> dict[str, Any]:
    """Return ``options`` (``{}`` for None) after rejecting a non-dict (``error``, showing
    ``example``) and unknown keys (:class:`~msviper_gym.errors.UnknownOptionError`)."""
    if options is None:
        return {}
    if not isinstance(options, Mapping):
        raise error(
            f"reset options must be a dict such as {example}, got "
            f"{short_repr(options)} ({type(options).__name__}); valid keys: {list(valid)}"
        )
    for key in options:
        if key not in valid:
            raise UnknownOptionError(
                unknown_name_message("reset option", key, valid, expected="some of")
            )
    return options
