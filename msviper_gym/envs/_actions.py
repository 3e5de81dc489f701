"""The action checks of the lidar-navigation envs: one id per step, or one per env of a batch.

A wrong action is refused with an :class:`InvalidActionError` naming what was received (value,
type or shape) and the valid range of ids.
"""

from __future__ import annotations

from typing import Any

import numpy as np
from numpy.typing import NDArray

from msviper_gym.errors import MsviperError, short_repr

__all__ = ["InvalidActionError", "check_action", "check_actions"]


class InvalidActionError(MsviperError, ValueError):
    """An action that is not an id of the env's action table (a float, a string, NaN, out of
    range, the wrong shape, or the wrong number of actions for a vector env)."""


def _describe(value: Any) -> str:
    """What was received, for an error message: the value (cut short) and its type/shape."""
    kind = type(value).__name__
    if isinstance(value, np.ndarray):
        kind = f"{value.dtype} array of shape {value.shape}"
    elif isinstance(value, np.generic):
        kind = f"numpy {value.dtype}"
    return f"{short_repr(value, 80)} ({kind})"


def check_action(action: Any, n_actions: int, table: str = "") -> int:
    """The one validation of a single env's action: an ``int`` id in ``0..n_actions-1``.

    Python ints, numpy integer scalars and 0-d integer arrays are accepted; floats (even
    ``2.0``), strings, bools, ``None``, NaN, infinities, lists and arrays of another shape are
    refused with an :class:`InvalidActionError` naming what was received and the valid range.
    """
    where = f" of the {table!r} action set" if table else ""
    expected = f"expected an integer action id in 0..{n_actions - 1}{where}"
    value = action
    if isinstance(value, np.ndarray) and value.shape == ():
        value = value[()]
    if isinstance(value, bool | np.bool_) or not isinstance(value, int | np.integer):
        raise InvalidActionError(f"invalid action {_describe(action)}; {expected}")
    if not 0 <= int(value) < n_actions:
        raise InvalidActionError(f"action {int(value)} is out of range; {expected}")
    return int(value)


def check_actions(actions: Any, n_actions: int, num_envs: int, table: str = "") -> NDArray[np.int64]:
    """The vector form of :func:`check_action`: ``num_envs`` integer ids, one per env.

    Accepts a sequence or an integer array of shape ``(num_envs,)``; refuses another count,
    another shape and non-integer values, naming the env, the value and the valid range.
    """
    where = f" of the {table!r} action set" if table else ""
    expected = f"expected integer action ids in 0..{n_actions - 1}{where}"
    try:
        arr = np.asarray(actions)
    except (ValueError, TypeError):  # ragged nesting
        raise InvalidActionError(
            f"invalid actions {_describe(actions)}; expected {num_envs} actions, one per env"
        ) from None
    if arr.shape != (num_envs,):
        got = f"{arr.shape[0]} actions" if arr.ndim == 1 else f"shape {arr.shape}"
        raise InvalidActionError(
            f"expected {num_envs} actions (one per env, shape ({num_envs},)), got {got}: "
            f"{_describe(actions)}"
        )
    if arr.dtype == np.bool_ or not np.issubdtype(arr.dtype, np.integer):
        if arr.dtype == object:  # a list of mixed items: name the first bad one
            for i, item in enumerate(arr):
                try:
                    check_action(item, n_actions, table)
                except InvalidActionError as exc:
                    raise InvalidActionError(f"env {i}: {exc}") from None
            arr = arr.astype(np.int64)
        else:
            raise InvalidActionError(
                f"invalid actions {_describe(actions)}: {arr.dtype} values; {expected}"
            )
    bad = np.flatnonzero((arr < 0) | (arr >= n_actions))
    if bad.size:
        i = int(bad[0])
        raise InvalidActionError(f"env {i}: action {int(arr[i])} is out of range; {expected}")
    return arr.astype(np.int64, copy=False)
