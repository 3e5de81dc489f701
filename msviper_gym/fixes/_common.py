"""Helpers the behaviour fixes share: boxes over binary grid cells, sides, actions."""

from __future__ import annotations

import math
from typing import Any

import numpy as np
from numpy.typing import NDArray

from msviper_gym.actions import ActionTable
from msviper_gym.fixes.contract import OptionError, PluginError
from msviper_gym.layout import FeatureLayout
from msviper_gym.tree import DecisionTree

__all__ = [
    "FindingsError",
    "OptionError",
    "admits",
    "box_is_empty",
    "ensure_action",
    "leaf_descendants",
    "live_leaves",
    "option_bool",
    "option_float",
    "option_int",
    "sector_sides",
]


class FindingsError(PluginError, ValueError):
    """A modifier got findings it cannot use (from another detector, or without its data)."""


def live_leaves(tree: DecisionTree) -> NDArray[np.int64]:
    """The ids of the tree's leaves (detached rows excluded), ascending."""
    return np.flatnonzero(tree.is_leaf).astype(np.int64)


def admits(
    lower: NDArray[np.float64], upper: NDArray[np.float64], value: float
) -> NDArray[np.bool_]:
    """Whether a box (``lower`` exclusive, ``upper`` inclusive) admits ``value`` per feature."""
    return (lower < value) & (value <= upper)


def box_is_empty(lower: NDArray[np.float64], upper: NDArray[np.float64]) -> bool:
    """Whether no observation reaches a box (``lower >= upper`` in some feature)."""
    return bool(np.any(lower >= upper))


def sector_sides(layout: FeatureLayout, group: str = "grid") -> NDArray[np.int64]:
    """Side of each sector by its centre angle: ``-1`` right (below 0), ``+1`` left, ``0`` ahead.

    Uses the sector angles recorded in the layout where the cells carry them, else the
    project's grid convention (docs/architecture.md; sector 0 is the rightmost, sectors count
    counter-clockwise and cover the field of view symmetrically).
    """
    n_sectors = layout.grid_shape(group)[2]
    try:
        edges = layout.sector_edges(group)
    except Exception:  # cells without angles: fall back to the index convention
        edges = ()
    if len(edges) == n_sectors + 1:
        centre = (np.asarray(edges[:-1]) + np.asarray(edges[1:])) / 2.0
        return np.sign(centre).astype(np.int64)
    idx = np.arange(n_sectors) + 0.5
    return np.sign(idx - n_sectors / 2.0).astype(np.int64)


def ensure_action(tree: DecisionTree, action: int, table: ActionTable) -> None:
    """Give ``tree`` action names up to ``action`` (a standard-set tree gains expanded ids).

    New names follow the tree's style: the table's names when the tree uses them, else ids.
    """
    n = tree.n_actions
    if action < n:
        return
    use_table = tuple(tree.action_names) == tuple(table.names[:n])
    for k in range(n, int(action) + 1):
        tree.add_action(table.names[k] if use_table and k < table.n else str(k))


def leaf_descendants(tree: DecisionTree, node: int) -> list[int]:
    """The leaves in the subtree of ``node`` (itself when it is a leaf)."""
    left = tree.left
    return [i for i in tree.subtree(node) if left[i] == -1]


def option_float(
    value: Any, name: str, *, low: float | None = None, high: float | None = None,
    low_open: bool = False,
) -> float:
    """``value`` as a finite float within the bounds, else :class:`OptionError`."""
    if isinstance(value, bool) or not isinstance(value, (int, float, np.number)):
        raise OptionError(f"option {name!r} must be a number, got {value!r}")
    v = float(value)
    if not math.isfinite(v):
        raise OptionError(f"option {name!r} must be finite, got {v}")
    if low is not None and (v < low or (low_open and v == low)):
        raise OptionError(f"option {name!r} must be {'>' if low_open else '>='} {low}, got {v}")
    if high is not None and v > high:
        raise OptionError(f"option {name!r} must be <= {high}, got {v}")
    return v


def option_int(value: Any, name: str, *, low: int | None = None) -> int:
    """``value`` as an int (at least ``low``), else :class:`OptionError`."""
    if isinstance(value, bool) or not isinstance(value, (int, np.integer)):
        raise OptionError(f"option {name!r} must be an integer, got {value!r}")
    if low is not None and value < low:
        raise OptionError(f"option {name!r} must be >= {low}, got {value}")
    return int(value)


def option_bool(value: Any, name: str) -> bool:
    """``value`` as a bool, else :class:`OptionError`."""
    if not isinstance(value, (bool, np.bool_)):
        raise OptionError(f"option {name!r} must be true or false, got {value!r}")
    return bool(value)
