"""Robustness certificates: how far a state can be perturbed before the tree's action changes.

For a valid observation ``x`` (:mod:`msviper_gym.verify.domain`) with action ``a``, two exact
certificates, both read off the leaf boxes:

**L∞ radius of the continuous features.** With the grid cells and ``prev_action`` held fixed,
``radius`` is the L∞ distance from ``x`` to the nearest leaf box with an action other than
``a`` (over the real features, within their valid ranges). Every float32 state closer than
``radius`` keeps action ``a`` — it lies in some leaf box, and any box with another action is at
least ``radius`` away — and ``nearest`` (``x`` moved into that box, at distance exactly
``radius``) gets another action. So ``radius`` is the largest ``ρ`` with "every perturbation
``‖δ‖∞ < ρ`` keeps the action", and it is attained. ``inf``: no perturbation of these features
alone changes the action.

**Cell flips.** With every non-cell feature held fixed, ``flips`` is the smallest number of
occupancy cells (0 ↔ 1) whose change gives another action: the fewest cells on which ``x``
disagrees with a leaf box of another action. Fewer flips never change the action; ``nearest``
(those cells flipped) does. ``None``: no set of flips changes it.

:func:`certify_states` computes both for a dataset (vectorised over leaves, chunked over
states) and :func:`plot_robustness` draws their distributions.
"""

from __future__ import annotations

import math
from dataclasses import dataclass
from pathlib import Path
from typing import Any

import numpy as np
from numpy.typing import ArrayLike, NDArray

from msviper_gym.layout import FeatureLayout
from msviper_gym.verify.domain import BINARY, REAL, Domain
from msviper_gym.verify.engine import LeafBoxes
from msviper_gym.verify.errors import VerifyError

__all__ = [
    "Certificate",
    "RobustnessSummary",
    "certify",
    "certify_states",
    "plot_robustness",
]


@dataclass(frozen=True)
class Certificate:
    """The two certificates of one state (see the module docstring)."""

    leaf: int
    action: int
    radius: float
    radius_state: NDArray[np.float32] | None
    radius_leaf: int | None
    flips: int | None
    flip_state: NDArray[np.float32] | None
    flip_leaf: int | None
    flipped: tuple[int, ...] = ()

    def to_dict(self, layout: FeatureLayout | None = None) -> dict[str, Any]:
        """JSON-ready form (flipped cells by name when a layout is given)."""
        names = layout.names if layout is not None else None
        return {
            "leaf": self.leaf,
            "action": self.action,
            "linf_radius": None if math.isinf(self.radius) else self.radius,
            "linf_nearest_leaf": self.radius_leaf,
            "cell_flips": self.flips,
            "flip_nearest_leaf": self.flip_leaf,
            "flipped_cells": [names[i] if names else i for i in self.flipped],
        }


@dataclass(frozen=True)
class RobustnessSummary:
    """Certificates of many states: ``radius`` (float, ``inf`` where unbounded) and ``flips``
    (int, ``-1`` where no flips change the action), one per state."""

    radius: NDArray[np.float64]
    flips: NDArray[np.int64]
    actions: NDArray[np.int64]

    def to_dict(self) -> dict[str, Any]:
        """Quantiles of both, JSON-ready."""
        fin = self.radius[np.isfinite(self.radius)]
        fl = self.flips[self.flips >= 0]

        def q(a: NDArray[Any]) -> dict[str, float] | None:
            if not a.size:
                return None
            return {
                k: float(np.quantile(a, p))
                for k, p in (("min", 0.0), ("q25", 0.25), ("median", 0.5), ("q75", 0.75),
                             ("max", 1.0))
            }

        return {
            "n_states": int(self.radius.shape[0]),
            "linf_radius": q(fin),
            "linf_unbounded": int((~np.isfinite(self.radius)).sum()),
            "cell_flips": q(fl),
            "cell_flips_share_1": float(np.mean(self.flips == 1)) if self.flips.size else None,
            "cell_flips_never": int((self.flips < 0).sum()),
        }


def _prepare(tree: Any, layout: FeatureLayout | None) -> tuple[Domain, LeafBoxes]:
    if layout is None:
        if tree.layout is None:
            raise VerifyError(
                "robustness certificates need the tree's feature layout (which features are "
                "cells, which continuous); the tree has none"
            )
        layout = FeatureLayout.from_list(tree.layout)
    dom = Domain.of(layout)
    return dom, LeafBoxes.of(tree, dom)


def _states(X: ArrayLike, dom: Domain) -> NDArray[np.float64]:
    X = np.asarray(X, dtype=np.float32).astype(np.float64)
    if X.ndim == 1:
        X = X[None, :]
    if X.ndim != 2 or X.shape[1] != dom.n_features:
        raise VerifyError(
            f"expected states of shape (n, {dom.n_features}), got {np.shape(X)}"
        )
    bad = ~dom.contains_rows(X)
    if bad.any():
        i = int(np.flatnonzero(bad)[0])
        raise VerifyError(
            f"state {i} is not a valid observation of the layout (cells must be 0/1, "
            "prev_action an integer, values within the feature bounds)"
        )
    return X


def _chunk_certify(
    X: NDArray[np.float64], dom: Domain, boxes: LeafBoxes, tree: Any
) -> tuple[NDArray[np.float64], NDArray[np.int64], NDArray[np.int64], NDArray[np.int64],
           NDArray[np.int64], NDArray[np.int64]]:
    """Radius, radius leaf row, flips, flip leaf row, own leaf, own action for states ``X``."""
    real = dom.kind == REAL
    cells = dom.kind == BINARY
    other = ~real & ~cells  # integer features: held fixed by both certificates
    leaves = np.asarray(tree.apply(X.astype(np.float32)))
    acts = np.asarray(tree.action)[leaves]
    BL, BU = boxes.lo, boxes.hi
    diff_action = boxes.actions[None, :] != acts[:, None]  # (n, L)

    def admits(mask: NDArray[np.bool_]) -> NDArray[np.bool_]:
        idx = np.flatnonzero(mask)
        ok = np.ones((X.shape[0], len(boxes)), dtype=bool)
        for f in idx:
            ok &= (BL[None, :, f] <= X[:, f, None]) & (X[:, f, None] <= BU[None, :, f])
        return ok

    fixed_other = admits(other)
    # cell mismatches: a cell at 0 in a box that forces 1, or at 1 in a box that forces 0
    ci = np.flatnonzero(cells)
    force1 = (BL[:, ci] >= 1).astype(np.float64)  # (L, c)
    force0 = (BU[:, ci] <= 0).astype(np.float64)
    xc = X[:, ci]
    mism = (1.0 - xc) @ force1.T + xc @ force0.T  # (n, L)
    mism = np.rint(mism).astype(np.int64)
    # L-inf distance over the real features
    dist = np.zeros((X.shape[0], len(boxes)))
    for f in np.flatnonzero(real):
        d = np.maximum(BL[None, :, f] - X[:, f, None], X[:, f, None] - BU[None, :, f])
        dist = np.maximum(dist, np.maximum(d, 0.0))
    big = np.inf
    cand_r = diff_action & fixed_other & (mism == 0)
    rd = np.where(cand_r, dist, big)
    r_row = np.argmin(rd, axis=1)
    radius = rd[np.arange(X.shape[0]), r_row]
    cand_f = diff_action & fixed_other & (dist == 0)
    fd = np.where(cand_f, mism, np.iinfo(np.int64).max)
    f_row = np.argmin(fd, axis=1)
    flips = fd[np.arange(X.shape[0]), f_row]
    flips = np.where(flips == np.iinfo(np.int64).max, -1, flips)
    r_row = np.where(np.isfinite(radius), r_row, -1)
    f_row = np.where(flips >= 0, f_row, -1)
    return radius, r_row, flips, f_row, leaves, acts


def certify(tree: Any, x: ArrayLike, *, layout: FeatureLayout | None = None) -> Certificate:
    """Both certificates of state ``x`` with their nearest action-changing states (checked by
    running the tree on them)."""
    dom, boxes = _prepare(tree, layout)
    X = _states(x, dom)
    radius, r_row, flips, f_row, leaves, acts = _chunk_certify(X, dom, boxes, tree)
    x0 = X[0]
    r_state = f_state = None
    r_leaf = f_leaf = None
    flipped: tuple[int, ...] = ()
    if r_row[0] >= 0:
        k = int(r_row[0])
        y = x0.copy()
        real = dom.kind == REAL
        y[real] = np.clip(x0[real], boxes.lo[k, real], boxes.hi[k, real])
        r_state, r_leaf = y.astype(np.float32), int(boxes.leaves[k])
    if f_row[0] >= 0:
        k = int(f_row[0])
        y = x0.copy()
        ci = dom.kind == BINARY
        y[ci] = np.clip(x0[ci], boxes.lo[k, ci], boxes.hi[k, ci])
        flipped = tuple(int(i) for i in np.flatnonzero(y != x0))
        f_state, f_leaf = y.astype(np.float32), int(boxes.leaves[k])
    for state, leaf in ((r_state, r_leaf), (f_state, f_leaf)):
        if state is not None:
            reached = int(tree.apply(state[None, :])[0])
            if reached != leaf or int(tree.action[reached]) == int(acts[0]):
                raise AssertionError(  # a bug, never user error
                    f"nearest state reaches leaf {reached}, expected {leaf} with another action"
                )
    return Certificate(
        leaf=int(leaves[0]), action=int(acts[0]), radius=float(radius[0]), radius_state=r_state,
        radius_leaf=r_leaf, flips=None if flips[0] < 0 else int(flips[0]), flip_state=f_state,
        flip_leaf=f_leaf, flipped=flipped,
    )


def certify_states(
    tree: Any, X: ArrayLike, *, layout: FeatureLayout | None = None, chunk: int = 128
) -> RobustnessSummary:
    """Both certificates for every row of ``X`` (see the module docstring)."""
    dom, boxes = _prepare(tree, layout)
    X = _states(X, dom)
    rad, fl, ac = [], [], []
    for s in range(0, X.shape[0], chunk):
        radius, _, flips, _, _, acts = _chunk_certify(X[s : s + chunk], dom, boxes, tree)
        rad.append(radius)
        fl.append(flips)
        ac.append(acts)
    cat = np.concatenate
    if not rad:
        return RobustnessSummary(np.zeros(0), np.zeros(0, dtype=np.int64),
                                 np.zeros(0, dtype=np.int64))
    return RobustnessSummary(cat(rad), cat(fl).astype(np.int64), cat(ac).astype(np.int64))


def plot_robustness(
    summaries: dict[str, RobustnessSummary], path: str | Path, *, title: str | None = None
) -> Path:
    """Draw the distributions of both certificates (one line per named summary) to ``path``.

    Left: the empirical CDF of the L∞ radius (log scale); right: the share of states whose
    action changes with at most ``k`` cell flips.
    """
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    fig, (ax1, ax2) = plt.subplots(1, 2, figsize=(10, 3.8))
    for label, s in summaries.items():
        r = np.sort(s.radius)
        n = max(len(r), 1)
        fin = r[np.isfinite(r)]
        if fin.size:
            ax1.step(np.maximum(fin, 1e-6), np.arange(1, fin.size + 1) / n, where="post",
                     label=label)
        fl = s.flips
        ks = np.arange(0, 11)
        share = [(np.sum((fl >= 0) & (fl <= k)) / max(len(fl), 1)) for k in ks]
        ax2.step(ks, share, where="post", label=label)
    ax1.set_xscale("log")
    ax1.set_xlabel("L∞ radius of the continuous features (goal distance m, angle rad)")
    ax1.set_ylabel("share of states whose action changes within it")
    ax2.set_xlabel("cell flips")
    ax2.set_ylabel("share of states whose action changes")
    for ax in (ax1, ax2):
        ax.grid(alpha=0.3)
        ax.set_ylim(0, 1.02)
    ax2.legend(fontsize=8, loc="lower right")
    if title:
        fig.suptitle(title)
    fig.tight_layout()
    out = Path(path)
    fig.savefig(out, dpi=110)
    plt.close(fig)
    return out
