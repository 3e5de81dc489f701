"""Tree capacity: one parameter, ``max_leaf_nodes``, for every preset; ``"auto"`` picks it.

=================== ==============================================================================
``max_leaf_nodes``  the tree
=================== ==============================================================================
an integer >= 2     at most that many leaves (CART grown best-first, scikit-learn's
                    ``max_leaf_nodes``): ``2 * L - 1`` nodes at most. **Every preset: 128** (255
                    nodes; the paper's MSVIPER tree has 411), decided before any Table I run
``None``            grown to purity (the behaviour before capacities existed)
``"auto"``          per candidate, one tree per value of ``capacity_grid`` (default
                    :data:`CAPACITY_GRID` = 16, 32, 64, 128, 192 leaves) is fitted on the same
                    D'; the one with the highest *fidelity* (agreement with the expert on the
                    held-out training trajectories, weighted as the training rows are; see
                    :mod:`msviper_gym.distill.sampling`) is kept, ties going to the smaller
=================== ==============================================================================

Why a leaf cap: our experts' labels are noisy to a CART (near-duplicate actions between which the
expert is undecided), and a tree grown to purity memorises that noise with thousands of leaves
while agreeing with the expert *less* on new states; a capped tree is readable and fixable by
hand. The grid stops at 192 leaves (383 nodes) so that even ``auto`` stays within the paper's
411 nodes.
"""

from __future__ import annotations

from collections.abc import Sequence
from typing import Any

import numpy as np
from numpy.typing import NDArray

from msviper_gym.errors import MsviperError

__all__ = [
    "CAPACITY_GRID",
    "DEFAULT_MAX_LEAF_NODES",
    "CapacityError",
    "check_capacity",
    "check_capacity_grid",
    "fidelity",
]

#: The default capacity of every preset (leaves).
DEFAULT_MAX_LEAF_NODES = 128
#: The leaf counts ``max_leaf_nodes="auto"`` chooses from.
CAPACITY_GRID = (16, 32, 64, 128, 192)


class CapacityError(MsviperError, ValueError):
    """A ``max_leaf_nodes`` or ``capacity_grid`` value that is not valid."""


def _is_int(value: Any, minimum: int) -> bool:
    return (
        not isinstance(value, bool) and isinstance(value, int | np.integer) and value >= minimum
    )


def check_capacity(value: Any) -> None:
    """Raise :class:`CapacityError` (one line) unless ``value`` is a valid ``max_leaf_nodes``."""
    if value is None or value == "auto" or _is_int(value, 2):
        return
    raise CapacityError(
        f"max_leaf_nodes={value!r} is not valid; expected an integer >= 2 (leaves), None (grown "
        f"to purity) or 'auto' (chosen from capacity_grid by hold-out fidelity)"
    )


def check_capacity_grid(grid: Any) -> list[int]:
    """The grid as a sorted list of distinct leaf counts; :class:`CapacityError` if invalid."""
    try:
        values = list(grid)
    except TypeError:
        values = None
    if not values or not all(_is_int(v, 2) for v in values):
        raise CapacityError(
            f"capacity_grid={grid!r} is not valid; expected a non-empty list of integers >= 2 "
            f"(leaf counts), e.g. {list(CAPACITY_GRID)}"
        )
    return sorted({int(v) for v in values})


def fidelity(
    predicted: NDArray[Any], labels: NDArray[Any], weights: NDArray[np.float64] | None
) -> float | None:
    """Weighted agreement of ``predicted`` with the expert's ``labels`` (``None`` without rows)."""
    predicted = np.asarray(predicted)
    labels = np.asarray(labels)
    if labels.size == 0:
        return None
    agree = (predicted == labels).astype(np.float64)
    if weights is None:
        return float(agree.mean())
    w = np.asarray(weights, dtype=np.float64)
    total = w.sum()
    return float((agree * w).sum() / total) if total > 0 else float(agree.mean())


def candidates(value: Any, grid: Sequence[int]) -> list[int | None]:
    """The capacities to fit for one candidate: the grid for ``auto``, else ``[value]``."""
    return list(check_capacity_grid(grid)) if value == "auto" else [value]
