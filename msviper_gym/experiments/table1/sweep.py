"""The capacity sweep: each method's tree refit at other capacities on the data it collected.

Re-running every distillation at every capacity is the exact experiment, and is several times
the cost of Table I itself. The sweep is cheaper and says so: for each method and seed it takes
the dataset D the method collected **at the default capacity** up to its selected iteration,
draws D' from it exactly as that iteration did (the method's own rule: stage weights, sample
size, hold-out, Q-DAgger weights, resampling, seed), and fits CART at each capacity of the
sweep with the method's other CART settings (VIPER keeps its depth cap). At the default
capacity this reproduces the selected tree node for node (checked by :func:`refit_trees`).

What this does *not* measure: how a DAgger method's data would change had its students been
smaller or larger (the states D holds were visited by trees of the default capacity), nor a
different selection among iterations. The sweep is a refit, not a re-run of DAgger.
"""

from __future__ import annotations

from collections.abc import Sequence
from pathlib import Path
from typing import Any

import numpy as np

from msviper_gym.errors import MsviperError
from msviper_gym.experiments.table1.data import load_dataset

__all__ = ["RefitMismatchError", "refit_trees"]


class RefitMismatchError(MsviperError, RuntimeError):
    """The refit at the default capacity is not the selected tree (the protocol is broken)."""


def refit_trees(distiller: Any, run_dir: str | Path, capacities: Sequence[int]) -> dict[int, Any]:
    """The selected iteration's D' of ``distiller`` (fitted, with run directory ``run_dir``)
    refit at each of ``capacities``: ``{max_leaf_nodes: DecisionTree}``.

    Each tree is :meth:`~msviper_gym.distill.Distiller.refit` of the selected iteration: the
    distiller's own draw with that iteration's seeds, so the tree at the distiller's own
    (fixed) capacity equals ``distiller.tree_``; a difference raises
    :class:`RefitMismatchError`.
    """
    d = distiller
    best = int(d.best_index_)
    dataset = load_dataset(run_dir, upto=best)
    selected = d.tree_
    out: dict[int, Any] = {int(c): d.refit(dataset, int(c), iteration=best) for c in capacities}
    own = d.max_leaf_nodes
    if isinstance(own, int) and own in out:
        mine = out[own]
        same = mine.node_count == selected.node_count and all(
            np.array_equal(getattr(mine, k), getattr(selected, k))
            for k in ("feature", "left", "right", "action")
        ) and np.allclose(mine.threshold, selected.threshold)
        if not same:
            raise RefitMismatchError(
                f"the refit at max_leaf_nodes={own} ({mine.node_count} nodes) is not the selected "
                f"tree ({selected.node_count} nodes) of seed {d.seed}: the sweep's draw no longer "
                "matches the distiller's"
            )
    return out
