"""The second backend: per-leaf mixed-integer feasibility with SciPy's HiGHS (``scipy.optimize.milp``).

It decides what boxes cannot express — linear constraints across features
(``goal_angle + 0.5*goal_distance <= 1``) — and, on everything else, re-decides independently
what the box engine decides, which is how the two are cross-checked (tests/verify).

For a leaf with action ``a`` the problem is: is there an ``x`` with

* ``x`` in the leaf's box and the region's bounds (closed float32 bounds as variable bounds),
  integral for integer features and 0/1 for grid cells;
* ``sum(x[c] for c in S) >= 1`` for each ``occupied = "any"`` selection ``S`` (the box engine
  splits these into disjuncts instead);
* ``x[i] == x[j]`` for the cells ``unchanged`` ties together;
* the linear rows ``A x <= b`` (``<``, ``==`` likewise);
* and, for ``same_as_previous``, ``prev_action != a`` (two half-lines chosen by a binary
  variable), or for ``never``/``always`` an action ``a`` the claim forbids.

Soundness
---------
HiGHS works in floating point with a feasibility tolerance (1e-7), and over the reals rather
than float32 numbers. So a leaf is declared safe only when the problem with every linear row
*relaxed* by a margin well above that tolerance is infeasible — a proof that no float32
observation of the leaf breaks the claim. When HiGHS finds a point, it is turned into a float32
observation (rounded into the bounds) and checked exactly (rationals, and the tree run on it);
if that fails, the rows are tightened by the margin and HiGHS is asked again; a leaf that still
yields no checked witness is *undecided*, and the property is reported ``unknown``, never
``holds``.
"""

from __future__ import annotations

from typing import Any

import numpy as np
from numpy.typing import NDArray
from scipy.optimize import Bounds, LinearConstraint, milp

from msviper_gym.verify.compile import CompiledProperty, CompiledSpec
from msviper_gym.verify.domain import REAL, Domain
from msviper_gym.verify.engine import (
    HOLDS,
    UNKNOWN,
    VIOLATED,
    LeafBoxes,
    PropertyResult,
    Violation,
    WitnessError,
    check_witness,
    meets,
)

__all__ = [
    "MARGIN",
    "interval_feasible",
    "leaf_problem",
    "lp_result",
    "lp_violations",
    "region_is_feasible",
    "vertex_witnesses",
]

#: Relative margin by which linear rows are relaxed (to prove infeasibility) or tightened (to find
#: an interior witness); well above HiGHS's 1e-7 feasibility tolerance.
MARGIN = 1e-6

FEASIBLE, INFEASIBLE = "feasible", "infeasible"


def _row_margin(A: NDArray[np.float64], b: NDArray[np.float64], lb: NDArray[np.float64],
                ub: NDArray[np.float64]) -> NDArray[np.float64]:
    mag = np.maximum(np.abs(np.where(np.isfinite(lb), lb, 0.0)),
                     np.abs(np.where(np.isfinite(ub), ub, 0.0)))
    return MARGIN * (1.0 + np.abs(b) + np.abs(A) @ np.maximum(mag, 1.0))


def _solve(
    cp: CompiledProperty, dom: Domain, lb: NDArray[np.float64], ub: NDArray[np.float64],
    action: int | None, shift: float,
) -> tuple[str, NDArray[np.float64] | None]:
    """One MILP: feasibility of the bounds ``[lb, ub]`` with the property's structure; linear
    rows moved by ``shift`` margins (``+1`` relaxes, ``-1`` tightens)."""
    if np.any(lb > ub):
        # crossed bounds, decided exactly here: they may be crossed by one float32 ulp (a
        # region "> 0.5" against a leaf "<= 0.5"), far below HiGHS's tolerance, which would
        # call such a box feasible
        return INFEASIBLE, None
    n = lb.shape[0]
    # every feature is a variable: HiGHS, not this code, decides even plain box feasibility
    # (crossed bounds, integrality) — which keeps the backend independent of the box engine
    var = np.arange(n, dtype=np.int64)
    pos = {int(f): k for k, f in enumerate(var)}
    m = len(var)
    extra = 1 if (action is not None and cp.prev_feature >= 0) else 0
    nv = m + extra
    vlb = np.concatenate([lb[var], np.zeros(extra)])
    vub = np.concatenate([ub[var], np.ones(extra)])
    integ = np.concatenate([(dom.kind[var] != REAL).astype(int), np.ones(extra, dtype=int)])
    rows: list[NDArray[np.float64]] = []
    rlo: list[float] = []
    rhi: list[float] = []
    for g in cp.any_groups:
        r = np.zeros(nv)
        r[[pos[int(i)] for i in g]] = 1.0
        rows.append(r)
        rlo.append(1.0)
        rhi.append(np.inf)
    for cls in cp.classes:
        for j in cls[1:]:
            if int(j) == int(cls[0]):
                continue
            r = np.zeros(nv)
            r[pos[int(j)]] += 1.0
            r[pos[int(cls[0])]] -= 1.0
            rows.append(r)
            rlo.append(0.0)
            rhi.append(0.0)
    if cp.A.shape[0]:
        marg = _row_margin(cp.A, cp.b, lb, ub)
        for k in range(cp.A.shape[0]):
            r = np.zeros(nv)
            r[:m] = cp.A[k, var]
            hi_k = cp.b[k] + shift * marg[k]
            lo_k = cp.b[k] - shift * marg[k] if cp.sense[k] == "==" else -np.inf
            if cp.sense[k] == "==" and shift < 0:  # an equality cannot be tightened
                lo_k, hi_k = cp.b[k] - marg[k], cp.b[k] + marg[k]
            rows.append(r)
            rlo.append(lo_k)
            rhi.append(hi_k)
    if extra:
        # prev != a:  p <= a - 1 + M z   and   p >= a + 1 - M (1 - z)
        p = pos[cp.prev_feature]
        a = float(action)  # type: ignore[arg-type]
        # large enough to switch either half-line off anywhere in [lb, ub]
        big = max(float(vub[p]) - a + 1.0, a + 1.0 - float(vlb[p]), 1.0) + 1.0
        if not np.isfinite(big):
            big = 1e6
        r1 = np.zeros(nv)
        r1[p], r1[m] = 1.0, -big
        rows.append(r1)
        rlo.append(-np.inf)
        rhi.append(a - 1.0)
        r2 = np.zeros(nv)
        r2[p], r2[m] = 1.0, -big
        rows.append(r2)
        rlo.append(a + 1.0 - big)
        rhi.append(np.inf)
    cons = [LinearConstraint(np.array(rows), np.array(rlo), np.array(rhi))] if rows else []
    res = milp(np.zeros(nv), integrality=integ, bounds=Bounds(vlb, vub), constraints=cons)
    if res.status == 2:
        return INFEASIBLE, None
    if res.status != 0 or res.x is None:
        return "error", None
    x = dom.pick(lb, ub)
    x[var] = res.x[:m]
    return FEASIBLE, _round_into(x, lb, ub, dom)


def _round_into(x: NDArray[np.float64], lb: NDArray[np.float64], ub: NDArray[np.float64],
                dom: Domain) -> NDArray[np.float64]:
    """``x`` as float32 numbers inside ``[lb, ub]`` (closed float32 bounds), integral where the
    kind says so."""
    ints = dom.kind != REAL
    x = np.where(ints, np.round(x), x)
    with np.errstate(over="ignore"):
        x = x.astype(np.float32).astype(np.float64)
    return np.clip(x, lb, ub)


def leaf_problem(
    cp: CompiledProperty, dom: Domain, leaf_lo: NDArray[np.float64], leaf_hi: NDArray[np.float64],
) -> tuple[NDArray[np.float64], NDArray[np.float64]]:
    """The variable bounds of the leaf's problem: its box ∩ the region's bounds."""
    return np.maximum(leaf_lo, cp.base_lo), np.minimum(leaf_hi, cp.base_hi)


def interval_feasible(cp: CompiledProperty, boxes: LeafBoxes, rows: NDArray[np.int64]
                      ) -> NDArray[np.bool_]:
    """For each leaf row: ``False`` where interval arithmetic proves a linear row unsatisfiable
    on the leaf's part of the region (its minimum over the box exceeds the bound by more than the
    margin), ``True`` where HiGHS must decide. A sound, vectorised pre-pass."""
    keep = np.ones(len(rows), dtype=bool)
    if not len(rows) or not cp.A.shape[0]:
        return keep
    lb = np.maximum(boxes.lo[rows], cp.base_lo)
    ub = np.minimum(boxes.hi[rows], cp.base_hi)
    for k in range(cp.A.shape[0]):
        cols = np.flatnonzero(cp.A[k])
        a = cp.A[k, cols]
        lo_t = np.where(a > 0, a * lb[:, cols], a * ub[:, cols])
        hi_t = np.where(a > 0, a * ub[:, cols], a * lb[:, cols])
        with np.errstate(invalid="ignore"):
            low = lo_t.sum(axis=1)
            high = hi_t.sum(axis=1)
        mag = np.abs(np.where(np.isfinite(lo_t), lo_t, 0)).sum(axis=1) + np.abs(
            np.where(np.isfinite(hi_t), hi_t, 0)).sum(axis=1)
        marg = MARGIN * (1.0 + abs(cp.b[k]) + mag)
        keep &= ~(low > cp.b[k] + marg)
        if cp.sense[k] == "==":
            keep &= ~(high < cp.b[k] - marg)
    return keep


def vertex_witnesses(
    tree: Any, cp: CompiledProperty, boxes: LeafBoxes, compiled: CompiledSpec,
    rows: NDArray[np.int64],
) -> tuple[list[Violation], NDArray[np.int64]]:
    """A vectorised pre-pass for one linear row over real features that nothing else ties:
    the row's minimum over the leaf's box is attained at a vertex, so setting those features to
    it in the box engine's witness gives a candidate; the candidates that pass the exact check
    are violations, the rest (``rows`` returned) go to HiGHS."""
    from msviper_gym.verify.engine import witnesses

    dom = compiled.domain
    if cp.A.shape[0] != 1 or cp.sense[0] == "==":
        return [], rows
    cols = np.flatnonzero(cp.A[0])
    tied = set(int(i) for i in cp.classes.ravel())
    for g in cp.any_groups:
        tied.update(int(i) for i in g)
    if cp.prev_feature >= 0:
        tied.add(cp.prev_feature)
    if tied & set(cols.tolist()) or np.any(dom.kind[cols] != REAL):
        return [], rows
    ok = meets(cp, boxes, rows)
    has = ok.any(axis=1)
    sub = rows[has]
    if not len(sub):
        return [], rows
    lo, hi, x = witnesses(cp, boxes, dom, sub, np.argmax(ok[has], axis=1))
    a = cp.A[0, cols]
    vert = np.where(a > 0, lo[:, cols], hi[:, cols])
    finite = np.all(np.isfinite(vert), axis=1)
    x = x.astype(np.float64)
    x[:, cols] = np.where(np.isfinite(vert), vert, x[:, cols])
    names = compiled.action_names
    cands = [
        Violation(cp.name, int(boxes.leaves[r]), int(boxes.actions[r]),
                  names[int(boxes.actions[r])], lo[k], hi[k], x[k].astype(np.float32), "lp", -1)
        for k, r in enumerate(sub.tolist())
    ]
    from msviper_gym.verify.engine import check_witnesses

    good = check_witnesses(tree, cp, dom, cands) & finite
    done = {int(r) for r, g in zip(sub.tolist(), good, strict=True) if g}
    rest = np.array([r for r in rows.tolist() if r not in done], dtype=np.int64)
    return [c for c, g in zip(cands, good, strict=True) if g], rest


def region_is_feasible(cp: CompiledProperty, dom: Domain) -> bool:
    """Whether the region may hold a valid observation (``False`` is a proof that it holds
    none: the rows are relaxed)."""
    status, _ = _solve(cp, dom, cp.base_lo.copy(), cp.base_hi.copy(), None, +1.0)
    return status != INFEASIBLE


def _f32(x: NDArray[np.float64] | None) -> NDArray[np.float32]:
    return np.zeros(0, dtype=np.float32) if x is None else x.astype(np.float32)


def _confirmed(tree: Any, cp: CompiledProperty, dom: Domain, v: Violation) -> Violation | None:
    """``v`` when its witness passes the exact check, else ``None``."""
    if v.witness.shape[0] != dom.n_features:
        return None
    try:
        check_witness(tree, cp, dom, v)
    except WitnessError:
        return None
    return v


def lp_violations(
    tree: Any, cp: CompiledProperty, boxes: LeafBoxes, compiled: CompiledSpec,
    rows: NDArray[np.int64],
) -> tuple[list[Violation], list[int]]:
    """Decide ``rows`` (leaf rows of ``boxes``) with HiGHS: the checked violations and the
    undecided leaves."""
    dom = compiled.domain
    found: list[Violation] = []
    undecided: list[int] = []
    names = compiled.action_names
    for r in rows.tolist():
        a = int(boxes.actions[r])
        leaf = int(boxes.leaves[r])
        if cp.prev_feature < 0 and not cp.forbidden[a]:
            continue
        lb, ub = leaf_problem(cp, dom, boxes.lo[r], boxes.hi[r])
        action = a if cp.prev_feature >= 0 else None
        status, x = _solve(cp, dom, lb, ub, action, +1.0)
        if status == INFEASIBLE:
            continue
        label = names[a] if a < len(names) else str(a)
        v = _confirmed(tree, cp, dom, Violation(cp.name, leaf, a, label, lb, ub, _f32(x), "lp", -1))
        if v is None and cp.A.shape[0]:
            for shift in (0.0, -1.0):  # the exact rows, then rows tightened by the margin
                status, x = _solve(cp, dom, lb, ub, action, shift)
                if status == FEASIBLE:
                    v = _confirmed(
                        tree, cp, dom, Violation(cp.name, leaf, a, label, lb, ub, _f32(x), "lp", -1)
                    )
                if v is not None:
                    break
        if v is not None:
            found.append(v)
        else:
            undecided.append(leaf)
    return found, undecided


def lp_result(
    tree: Any, cp: CompiledProperty, boxes: LeafBoxes, compiled: CompiledSpec, *,
    max_witnesses: int | None = None, check: bool = True, prefilter: bool = True,
) -> PropertyResult:
    """Decide one property with the LP backend.

    With ``prefilter`` the leaves are first narrowed, exactly, to those whose box meets the
    region without its linear rows and whose action the claim may forbid (the rows only shrink
    the region); HiGHS decides the rest.
    """
    ok = meets(cp, boxes).any(axis=1)
    meeting_box = int(ok.sum())
    if prefilter:
        cand = ok if cp.prev_feature >= 0 else ok & cp.forbidden[boxes.actions]
        rows = np.flatnonzero(cand)
        rows = rows[interval_feasible(cp, boxes, rows)]
    else:
        rows = np.arange(len(boxes))
    fast: list[Violation] = []
    if prefilter and len(rows):
        fast, rows = vertex_witnesses(tree, cp, boxes, compiled, rows)
    found, undecided = lp_violations(tree, cp, boxes, compiled, rows)
    found = fast + found
    status = VIOLATED if found else (UNKNOWN if undecided else HOLDS)
    vs = found if max_witnesses is None else found[:max_witnesses]
    return PropertyResult(
        name=cp.name, claim=cp.claim, status=status, backend="lp", n_leaves=len(boxes),
        meeting=meeting_box, violating=np.array([v.leaf for v in found], dtype=np.int64),
        violations=vs, undecided=undecided, description=cp.prop.description,
    )
