"""How D' is drawn from D: per-scenario weights w_e, the hold-out split, the gap weights.

Stage weights (``stage_weights``)
---------------------------------
The paper's divergence bound (its appendix) replaces VIPER's Q-function by a weighted sum over
the training scenarios, ``Q̂(s, a) = Σ_e w_e Q_e(s, a)`` with ``Σ_e w_e = 1``, and leaves the
rule ``w_e = f(R^e, T^e)`` open. We apply ``w_e`` where it acts on the tree: the share of D'
drawn from stage ``e``'s samples. Rules:

============== =================================================================================
rule           share of D' drawn from the samples of stage ``p`` (0-based position in E)
============== =================================================================================
``linear``     ``w_p ∝ p + 1``: later (harder) stages weigh more, the final stage most; with the
               Indoor curriculum (empty, static, pedestrians, crowd) 0.1, 0.2, 0.3, 0.4.
               **The default of the MSVIPER preset.**
``uniform``    ``w_p = 1 / |E|``: every stage the same share
``data``       no stage weights: D' is drawn uniformly from D, so a stage's share is its share
               of the samples (the behaviour before stage weights existed)
a sequence     one positive number per stage of E, normalised to sum to 1
============== =================================================================================

Why ``linear`` is the default (fixed before any Table I run): the trees are tested on the
final stage, and the appendix's sampling argument credits the earlier stages only with visiting
critical states *also found in the final stage* more easily; it never asks the tree to serve
the earlier stages for their own sake. So the final stage gets the largest share, and the
earlier ones keep a share that grows with their difficulty (their index in the curriculum),
so a capped tree does not spend its leaves on ``empty``'s states. While a run is still in an
early stage, the weights are renormalised over the stages that have samples.

Within a stage, rows are drawn uniformly (``weight_application="sample_weight"``, the gap
weights then go to CART) or in proportion to their gap weight (``"resample"``, as VIPER's
reference code draws). With stage weights, D' is drawn with replacement.

Hold-out (``holdout_fraction``)
-------------------------------
Of each iteration's trajectories, ``round(holdout_fraction * M)`` (at least one when the
fraction is > 0 and M >= 2) are held out, chosen by a seed derived from the run's seed and
the iteration: trees never train on them, and a candidate's *fidelity* is its agreement with the
expert on them, weighted as the training rows are (stage weight x gap weight). Fidelity picks
the capacity when ``max_leaf_nodes="auto"``. These are training rollouts: test seeds are never
involved.
"""

from __future__ import annotations

from collections.abc import Sequence
from dataclasses import dataclass
from typing import Any

import numpy as np
from numpy.typing import NDArray

from msviper_gym.distill.dataset import AggregatedDataset
from msviper_gym.errors import MsviperError

__all__ = [
    "STAGE_WEIGHT_RULES",
    "Draw",
    "StageWeightError",
    "check_stage_weights",
    "draw_training_set",
    "holdout_mask",
    "stage_weights",
]

#: Named stage-weight rules (a sequence of positive numbers is accepted too).
STAGE_WEIGHT_RULES = ("linear", "uniform", "data")
_STREAM_HOLDOUT = 5  # a seed stream of its own (the distiller uses 1-4)


class StageWeightError(MsviperError, ValueError):
    """A ``stage_weights`` value that is neither a rule nor one positive weight per stage."""


def _expected() -> str:
    return (
        f"expected one of {list(STAGE_WEIGHT_RULES)} or a list of positive numbers, "
        "one per stage of E"
    )


def check_stage_weights(value: Any, n_stages: int | None = None) -> None:
    """Raise :class:`StageWeightError` (one line, naming the parameter) unless ``value`` is a
    rule of :data:`STAGE_WEIGHT_RULES` or ``n_stages`` positive numbers."""
    if isinstance(value, str):
        if value not in STAGE_WEIGHT_RULES:
            from msviper_gym.errors import did_you_mean

            raise StageWeightError(
                f"stage_weights={value!r} is not valid; {_expected()}."
                + did_you_mean(value, STAGE_WEIGHT_RULES)
            )
        return
    try:
        values = [float(v) for v in value]
    except (TypeError, ValueError):
        raise StageWeightError(f"stage_weights={value!r} is not valid; {_expected()}") from None
    if not values or any(not np.isfinite(v) or v <= 0 for v in values):
        raise StageWeightError(f"stage_weights={value!r} is not valid; {_expected()}")
    if n_stages is not None and len(values) != n_stages:
        raise StageWeightError(
            f"stage_weights has {len(values)} weights but E has {n_stages} stages; {_expected()}"
        )


def stage_weights(rule: Any, n_stages: int) -> NDArray[np.float64] | None:
    """The normalised weight of each stage of E under ``rule`` (``None`` for ``data``)."""
    check_stage_weights(rule, n_stages)
    if isinstance(rule, str):
        if rule == "data":
            return None
        linear = rule == "linear"
        raw = np.arange(1.0, n_stages + 1) if linear else np.ones(n_stages)
    else:
        raw = np.asarray([float(v) for v in rule], dtype=np.float64)
    return raw / raw.sum()


def holdout_mask(
    dataset: AggregatedDataset, fraction: float, seed: int, iterations: Sequence[int]
) -> NDArray[np.bool_]:
    """Per row of D: ``True`` for rows of held-out trajectories (see the module docstring).

    ``iterations[c]`` is the iteration that produced chunk ``c``; the choice depends only on
    ``(seed, iteration)`` and the chunk's episode count, so a resumed run makes the same split.
    """
    from msviper_gym.seeds import derive_seed

    parts = []
    for c, chunk in enumerate(dataset):
        episode = np.asarray(chunk.columns["episode"])
        n_eps = len(chunk.episodes.get("seed", ())) or (
            int(episode.max()) + 1 if len(episode) else 0
        )
        k = 0 if fraction <= 0 or n_eps < 2 else min(n_eps - 1, max(1, round(fraction * n_eps)))
        if k == 0:
            parts.append(np.zeros(len(chunk), dtype=bool))
            continue
        rng = np.random.default_rng(derive_seed(seed, _STREAM_HOLDOUT, int(iterations[c])))
        held = rng.choice(n_eps, size=k, replace=False)
        parts.append(np.isin(episode, held))
    return np.concatenate(parts) if parts else np.zeros(0, dtype=bool)


@dataclass
class Draw:
    """D' and what the hold-out needs: rows, sample weights, per-stage counts."""

    rows: NDArray[np.int64] | None  # global rows of D drawn (None: every training row, in order)
    sample_weight: NDArray[np.float64] | None
    holdout_rows: NDArray[np.int64]
    holdout_weight: NDArray[np.float64]
    stages: list[dict[str, Any]]


def draw_training_set(
    *,
    stage_of_row: NDArray[np.int64],
    n_stages: int,
    scenarios: Sequence[Any],
    weights: NDArray[np.float64] | None,
    gap_weights: NDArray[np.float64] | None,
    held_out: NDArray[np.bool_],
    n_draw: int | None,
    resample: bool,
    rng: np.random.Generator,
) -> Draw:
    """Draw D' (see the module docstring) and weight the hold-out rows as D' is weighted.

    ``weights`` are the stage weights (``None``: rule ``data``), ``gap_weights`` the per-row
    gap weights (``None``: no weighting), ``n_draw`` the size of D' (``None``, or more than
    there are: the number of training rows, as VIPER's reference draws ``min(max_samples, |D|)``).
    """
    n = stage_of_row.shape[0]
    train = np.flatnonzero(~held_out)
    hold = np.flatnonzero(held_out)
    size = len(train) if n_draw is None else min(int(n_draw), len(train))
    g = np.ones(n) if gap_weights is None else np.asarray(gap_weights, dtype=np.float64)
    present = np.unique(stage_of_row[train]) if len(train) else np.zeros(0, np.int64)
    if weights is None:
        # rule "data": uniform over the training rows (gap-proportional when resampling)
        if resample and gap_weights is not None:
            p = g[train] / g[train].sum()
            rows = train[np.sort(rng.choice(len(train), size=size, replace=True, p=p))]
        elif size >= len(train):
            rows = None
        else:
            rows = train[np.sort(rng.choice(len(train), size=size, replace=False))]
        sw = None if gap_weights is None or resample else g[train if rows is None else rows]
        share = {int(s): float(np.mean(stage_of_row[train] == s)) for s in present}
        hw = g[hold].copy()
    else:
        w = np.zeros(n_stages)
        w[present] = weights[present]
        w = w / w.sum() if w.sum() > 0 else w
        within = g if resample else np.ones(n)
        p_row = np.zeros(n)
        for s in present:
            rs = train[stage_of_row[train] == s]
            p_row[rs] = w[s] * within[rs] / within[rs].sum()
        p = p_row[train] / p_row[train].sum()
        rows = train[np.sort(rng.choice(len(train), size=size, replace=True, p=p))]
        sw = None if gap_weights is None or resample else g[rows]
        share = {int(s): float(w[s]) for s in present}
        hw = np.zeros(len(hold))
        for s in np.unique(stage_of_row[hold]) if len(hold) else ():
            if s not in share:
                continue
            pos = np.flatnonzero(stage_of_row[hold] == s)
            hw[pos] = w[s] * g[hold[pos]] / g[hold[pos]].sum()
    drawn_stage = stage_of_row[train] if rows is None else stage_of_row[rows]
    stages = []
    for s in range(n_stages):
        n_s = int(np.sum(stage_of_row == s))
        if n_s == 0:
            continue
        stages.append(
            {
                "stage": s,
                "scenario": scenarios[s],
                "weight": share.get(s, 0.0),
                "samples": n_s,
                "train_samples": int(np.sum(stage_of_row[train] == s)),
                "holdout_samples": int(np.sum(stage_of_row[hold] == s)),
                "drawn": int(np.sum(drawn_stage == s)),
            }
        )
    return Draw(
        rows=rows,
        sample_weight=sw,
        holdout_rows=hold.astype(np.int64),
        holdout_weight=hw,
        stages=stages,
    )
