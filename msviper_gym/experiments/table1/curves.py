"""Tree size against samples, on the same target-stage states for every method.

The paper's figure plots the size of the tree each method fits against the samples it used.
Compared along a run, MSVIPER's early trees are fit on states of the earlier stages (on
Indoor-v0 ``empty``/``static``, which need few nodes) and SSVIPER's on final-stage states, so
"smaller at equal samples" says more about the states than about the method. Here every point is fit on states of the **final
stage only**: for each method and seed, ``n`` rows drawn (uniformly, without replacement,
seeded by ``(seed, n)``) from the final-stage rows of the D the method collected, labelled by
the expert, fit by CART grown to purity (no capacity, no depth cap, no sample weights: the
same fit for every method). What differs between methods is only which final-stage states
their rollouts visited.
"""

from __future__ import annotations

from collections.abc import Sequence
from pathlib import Path
from typing import Any

import numpy as np

from msviper_gym.experiments.table1.data import load_dataset, stage_of_rows

__all__ = ["CURVE_STREAM", "final_stage_rows", "size_against_samples"]

#: Seed stream of the curve's draws (the distiller uses 1-5).
CURVE_STREAM = 11


def final_stage_rows(distiller: Any, run_dir: str | Path) -> tuple[Any, Any]:
    """``(X, y)``: every final-stage row of the whole D of ``distiller``'s run."""
    dataset = load_dataset(run_dir)
    stage = stage_of_rows(dataset, distiller.history_)
    rows = np.flatnonzero(stage == len(distiller.scenarios_) - 1)
    X, y, _ = dataset.take(rows)
    return X, y


def size_against_samples(
    X: Any, y: Any, sample_counts: Sequence[int], seed: int
) -> list[dict[str, Any]]:
    """Nodes and depth of CART grown to purity on ``n`` rows of ``(X, y)`` for each ``n`` of
    ``sample_counts`` that ``X`` has (larger counts are left out)."""
    from sklearn.tree import DecisionTreeClassifier

    from msviper_gym.seeds import derive_seed

    out = []
    for n in sample_counts:
        if n > len(y):
            continue
        rng = np.random.default_rng(derive_seed(seed, CURVE_STREAM, int(n)))
        rows = np.sort(rng.choice(len(y), size=int(n), replace=False))
        clf = DecisionTreeClassifier(random_state=derive_seed(seed, CURVE_STREAM, int(n), 1))
        clf.fit(X[rows], y[rows])
        out.append(
            {"samples": int(n), "nodes": int(clf.tree_.node_count), "depth": int(clf.get_depth())}
        )
    return out
