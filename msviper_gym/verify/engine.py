"""The exact box engine: a property holds iff no leaf whose box meets its region breaks the claim.

An axis-aligned tree partitions the observation space into its leaf boxes, and every
observation reaches exactly one leaf, whose action the tree returns. So a property "no state of
region R gets an action in F" holds **iff** no leaf with an action in F has a box that meets R
(within the valid observations, :mod:`msviper_gym.verify.domain`). The check is exact — sound
(a "holds" is a proof) and complete (every violation is found) — because box ∩ region is a
product of closed float32 intervals per disjunct of the region, non-empty iff every interval is
(and, for ``unchanged`` cells, iff every equality class's intervals share a value); for
``same_as_previous`` a leaf with action ``a`` breaks the claim iff its part of the region admits
a ``prev_action`` other than ``a``.

All leaves are checked at once with numpy: the leaf boxes are computed once per tree
(:class:`LeafBoxes`), and a property costs a few comparisons per leaf and constrained feature.

Each violation carries the leaf, the sub-box where the claim fails (box ∩ region disjunct,
closed float32 bounds) and a witness: a valid observation in that sub-box (cells 0/1, equal
across lags where the region says nothing moved) that the tree, run on it, sends to that leaf.
:func:`verify` checks every witness it hands out by running the tree on it.
"""

from __future__ import annotations

import math
from dataclasses import dataclass, field
from typing import Any

import numpy as np
from numpy.typing import NDArray

from msviper_gym.verify.compile import (
    CompiledProperty,
    CompiledSpec,
    region_contains,
    region_mask,
)
from msviper_gym.verify.domain import Domain

__all__ = [
    "HOLDS",
    "UNKNOWN",
    "VIOLATED",
    "LeafBoxes",
    "PropertyResult",
    "VerificationResult",
    "Violation",
    "WitnessError",
    "verify_compiled",
]

HOLDS, VIOLATED, UNKNOWN = "holds", "violated", "unknown"


class WitnessError(AssertionError):
    """A witness the tree does not route as claimed: a bug in the verifier, never user error."""


@dataclass(frozen=True)
class LeafBoxes:
    """The tree's leaves that some valid observation reaches, with their boxes.

    Attributes
    ----------
    leaves:
        Node ids of the leaves (those whose box meets the domain).
    actions:
        Their actions.
    lo, hi:
        ``(n_leaves, n_features)`` closed float32 bounds of each box within the domain.
    unreachable:
        Leaves no valid observation reaches (excluded from the checks).
    lo_t, hi_t:
        The bounds feature-major (``(n_features, n_leaves)``), for fast per-feature passes.
    """

    leaves: NDArray[np.int64]
    actions: NDArray[np.int64]
    lo: NDArray[np.float64]
    hi: NDArray[np.float64]
    unreachable: NDArray[np.int64]
    lo_t: NDArray[np.float64] = field(default=None, repr=False)  # type: ignore[assignment]
    hi_t: NDArray[np.float64] = field(default=None, repr=False)  # type: ignore[assignment]

    def __post_init__(self) -> None:
        if self.lo_t is None:  # feature-major copies: one feature's bounds are contiguous
            object.__setattr__(self, "lo_t", np.ascontiguousarray(self.lo.T))
            object.__setattr__(self, "hi_t", np.ascontiguousarray(self.hi.T))

    @property
    def forced(self) -> tuple[NDArray[np.bool_], NDArray[np.bool_]]:
        """Feature-major masks: the box admits only values ``>= 1`` / only values ``<= 0``."""
        cache = self.__dict__.get("_forced")
        if cache is None:
            cache = (self.lo_t >= 1.0, self.hi_t <= 0.0)
            object.__setattr__(self, "_forced", cache)
        return cache  # type: ignore[no-any-return]

    @classmethod
    def of(cls, tree: Any, domain: Domain) -> LeafBoxes:
        """Compute the leaf boxes of ``tree`` within ``domain``."""
        leaves = np.flatnonzero(tree.is_leaf).astype(np.int64)
        lower, upper = tree.boxes()
        lo, hi = domain.box_to_closed(lower[leaves], upper[leaves])
        ok = np.all(lo <= hi, axis=1)
        return cls(
            leaves=leaves[ok],
            actions=np.asarray(tree.action)[leaves[ok]].astype(np.int64),
            lo=np.ascontiguousarray(lo[ok]),
            hi=np.ascontiguousarray(hi[ok]),
            unreachable=leaves[~ok],
        )

    def __len__(self) -> int:
        return int(self.leaves.shape[0])


@dataclass(frozen=True)
class Violation:
    """One leaf that breaks a property.

    Attributes
    ----------
    property:
        The property's name.
    leaf, action, action_name:
        The leaf, its action id and name.
    lower, upper:
        The sub-box where the claim fails: closed float32 bounds (box ∩ region disjunct, within
        the domain; for ``unchanged`` regions, the witness also keeps the equal lags).
    witness:
        A valid float32 observation in the sub-box that the tree sends to ``leaf``.
    backend:
        ``"box"`` or ``"lp"``.
    disjunct:
        Which box of the region's union (``-1`` for the LP backend, which has none).
    """

    property: str
    leaf: int
    action: int
    action_name: str
    lower: NDArray[np.float64]
    upper: NDArray[np.float64]
    witness: NDArray[np.float32]
    backend: str = "box"
    disjunct: int = 0

    def narrowed(self, domain: Domain) -> dict[str, list[float]]:
        """The sub-box on the features where it is narrower than the domain: ``{name: [lo,
        hi]}``."""
        idx = np.flatnonzero((self.lower > domain.low) | (self.upper < domain.high))
        names = domain.layout.names
        return {names[i]: [float(self.lower[i]), float(self.upper[i])] for i in idx}

    def to_dict(self, domain: Domain) -> dict[str, Any]:
        """JSON-ready form (the sub-box on its narrowed features, the witness in full)."""
        return {
            "property": self.property,
            "leaf": int(self.leaf),
            "action": int(self.action),
            "action_name": self.action_name,
            "backend": self.backend,
            "sub_box": {k: [_num(a), _num(b)] for k, (a, b) in self.narrowed(domain).items()},
            "witness": [float(v) for v in self.witness],
        }


def _num(v: float) -> float | None:
    return None if math.isinf(v) else float(v)


@dataclass
class PropertyResult:
    """The outcome for one property.

    ``status`` is ``"holds"`` (proved: no leaf breaks it), ``"violated"`` (at least one leaf
    breaks it, each with a checked witness) or ``"unknown"`` (the LP backend could not decide
    some leaves; never reported as holding). ``meeting`` counts the leaves whose box meets the
    region (whatever their action), ``violating`` lists the leaves that break the claim.
    """

    name: str
    claim: str
    status: str
    backend: str
    n_leaves: int
    meeting: int
    violating: NDArray[np.int64]
    violations: list[Violation] = field(default_factory=list)
    undecided: list[int] = field(default_factory=list)
    description: str = ""

    @property
    def holds(self) -> bool:
        """True only when the property is proved."""
        return self.status == HOLDS

    def to_dict(self, domain: Domain, max_violations: int | None = None) -> dict[str, Any]:
        """JSON-ready form (at most ``max_violations`` violations listed)."""
        vs = self.violations if max_violations is None else self.violations[:max_violations]
        return {
            "name": self.name,
            "description": self.description,
            "claim": self.claim,
            "status": self.status,
            "backend": self.backend,
            "n_leaves": self.n_leaves,
            "leaves_meeting_region": self.meeting,
            "violating_leaves": [int(v) for v in self.violating],
            "undecided_leaves": [int(v) for v in self.undecided],
            "violations": [v.to_dict(domain) for v in vs],
        }


@dataclass
class VerificationResult:
    """The outcome for every property of a spec on one tree."""

    results: list[PropertyResult]
    compiled: CompiledSpec
    boxes: LeafBoxes

    @property
    def all_hold(self) -> bool:
        """Whether every property is proved."""
        return all(r.holds for r in self.results)

    def __getitem__(self, name: str) -> PropertyResult:
        for r in self.results:
            if r.name == name:
                return r
        raise KeyError(name)

    def __iter__(self) -> Any:
        return iter(self.results)

    def counts(self) -> dict[str, int]:
        """How many properties hold, are violated, are unknown."""
        out = {HOLDS: 0, VIOLATED: 0, UNKNOWN: 0}
        for r in self.results:
            out[r.status] += 1
        return out

    def to_dict(self, max_violations: int | None = None) -> dict[str, Any]:
        """JSON-ready form."""
        dom = self.compiled.domain
        return {
            "all_hold": self.all_hold,
            "counts": self.counts(),
            "n_leaves": len(self.boxes),
            "unreachable_leaves": [int(v) for v in self.boxes.unreachable],
            "properties": [r.to_dict(dom, max_violations) for r in self.results],
        }


# --------------------------------------------------------------------------- the check
def meets(cp: CompiledProperty, boxes: LeafBoxes, rows: NDArray[np.int64] | None = None
          ) -> NDArray[np.bool_]:
    """``(n_rows, n_disjuncts)``: whether each leaf box meets each disjunct of the region
    (linear constraints ignored; exact for everything else).

    One pass per constrained feature over the feature-major copies of the leaf bounds, so a
    property costs a few vector comparisons per feature it constrains.
    """
    LT, HT = boxes.lo_t, boxes.hi_t

    def col(a: NDArray[np.float64], f: Any) -> NDArray[np.float64]:
        return a[f] if rows is None else a[f][..., rows]

    n = len(boxes) if rows is None else len(rows)
    ok = np.ones((n, cp.n_disjuncts), dtype=bool)
    for f in cp.features.tolist():
        ok &= col(LT, f)[:, None] <= cp.hi[None, :, f]
        ok &= col(HT, f)[:, None] >= cp.lo[None, :, f]
    if cp.classes.size:
        ok &= _classes_ok(cp, boxes, rows).T
    return ok


def _classes_ok(cp: CompiledProperty, boxes: LeafBoxes, rows: NDArray[np.int64] | None = None
                ) -> NDArray[np.bool_]:
    """``(n_disjuncts, n_rows)``: whether every equality class of ``unchanged`` (binary grid
    cells) can hold one value within the leaf box ∩ the disjunct."""
    C = cp.classes  # (k, w)
    n = len(boxes) if rows is None else len(rows)
    out = np.ones((cp.n_disjuncts, n), dtype=bool)
    f1, f0 = boxes.forced
    for d in range(cp.n_disjuncts):
        # binary cells: a class can hold one value unless one member is forced to 1 and
        # another to 0 (by the leaf box or the disjunct)
        any1 = any0 = None
        for m in range(C.shape[1]):
            c = C[:, m]
            g1 = f1[c] if rows is None else f1[c][:, rows]
            g0 = f0[c] if rows is None else f0[c][:, rows]
            g1 = g1 | (cp.lo[d, c] >= 1.0)[:, None]
            g0 = g0 | (cp.hi[d, c] <= 0.0)[:, None]
            any1 = g1 if any1 is None else any1 | g1
            any0 = g0 if any0 is None else any0 | g0
        out[d] = ~np.any(any1 & any0, axis=0)
    return out


def meets_all(cps: list[CompiledProperty], boxes: LeafBoxes) -> list[NDArray[np.bool_]]:
    """:func:`meets` for many properties at once, as ``(n_disjuncts, n_leaves)`` arrays.

    All their disjuncts are stacked into one disjunct-major matrix and each constrained feature
    is compared once for every disjunct that constrains it, so the cost is a few large array
    operations per feature rather than per property.
    """
    if not cps:
        return []
    LO = np.concatenate([cp.lo for cp in cps])
    HI = np.concatenate([cp.hi for cp in cps])
    starts = np.cumsum([0] + [cp.n_disjuncts for cp in cps])
    ok = np.ones((LO.shape[0], len(boxes)), dtype=bool)
    by_feature: dict[int, list[int]] = {}
    for k, cp in enumerate(cps):
        for d, feats in enumerate(cp.constrained):
            for f in feats.tolist():
                by_feature.setdefault(f, []).append(int(starts[k]) + d)
    LT, HT = boxes.lo_t, boxes.hi_t
    for f, cols in by_feature.items():
        c = np.array(cols, dtype=np.int64)
        ok[c] &= (LT[f][None, :] <= HI[c, f][:, None]) & (HT[f][None, :] >= LO[c, f][:, None])
    out = []
    for k, cp in enumerate(cps):
        block = ok[starts[k] : starts[k + 1]]
        if cp.classes.size:
            block = block & _classes_ok(cp, boxes)  # the equality classes, one by one
        out.append(block)
    return out


def _prev_range(cp: CompiledProperty, boxes: LeafBoxes, rows: NDArray[np.int64]
                ) -> tuple[NDArray[np.float64], NDArray[np.float64]]:
    p = cp.prev_feature
    plo = np.maximum(boxes.lo[rows, p][:, None], cp.lo[None, :, p])
    phi = np.minimum(boxes.hi[rows, p][:, None], cp.hi[None, :, p])
    return plo, phi


def violating_pairs(cp: CompiledProperty, boxes: LeafBoxes,
                    ok_t: NDArray[np.bool_] | None = None
                    ) -> tuple[NDArray[np.int64], NDArray[np.int64], int]:
    """``(rows, disjuncts, meeting)``: the leaf rows that break the claim with, for each, the
    first disjunct where it does; ``meeting`` counts the leaves whose box meets the region.
    ``ok_t`` is :func:`meets`'s answer transposed, when already computed."""
    if ok_t is None:
        ok_t = meets(cp, boxes).T
    hit = ok_t.any(axis=0)
    meeting = int(hit.sum())
    if cp.prev_feature >= 0:
        rows_all = np.arange(len(boxes))
        plo, phi = _prev_range(cp, boxes, rows_all)
        bad = ok_t & ((phi > plo) | (plo != boxes.actions[:, None])).T
    else:
        forb = cp.forbidden[boxes.actions] if cp.forbidden.size else np.zeros(len(boxes), bool)
        bad = ok_t & (hit & forb)[None, :]
    rows = np.flatnonzero(bad.any(axis=0))
    return rows, np.argmax(bad[:, rows], axis=0), meeting


def witnesses(
    cp: CompiledProperty, boxes: LeafBoxes, domain: Domain, rows: NDArray[np.int64],
    disjuncts: NDArray[np.int64],
) -> tuple[NDArray[np.float64], NDArray[np.float64], NDArray[np.float32]]:
    """Sub-boxes ``(lo, hi)`` and witnesses for violating ``rows`` (one disjunct each)."""
    lo = np.maximum(boxes.lo[rows], cp.lo[disjuncts])
    hi = np.minimum(boxes.hi[rows], cp.hi[disjuncts])
    plo = phi = None
    if cp.prev_feature >= 0:
        p = cp.prev_feature
        plo, phi = lo[:, p].copy(), hi[:, p].copy()
    if cp.classes.size:
        C = cp.classes
        clo = lo[:, C].max(axis=2)  # (n, k)
        chi = hi[:, C].min(axis=2)
        for j in range(C.shape[1]):
            lo[np.arange(len(rows))[:, None], C[:, j][None, :]] = clo
            hi[np.arange(len(rows))[:, None], C[:, j][None, :]] = chi
    x = domain.pick(lo, hi)
    if plo is not None:
        a = boxes.actions[rows].astype(np.float64)
        x[:, cp.prev_feature] = np.where(plo != a, plo, plo + 1.0)
        assert phi is not None
    return lo, hi, x.astype(np.float32)


def check_witnesses(tree: Any, cp: CompiledProperty, domain: Domain,
                    violations: list[Violation]) -> NDArray[np.bool_]:
    """For each violation: whether its witness is a valid observation of the region that the
    tree sends to its leaf, with an action that breaks the claim (the tree is run on all of
    them at once)."""
    if not violations:
        return np.zeros(0, dtype=bool)
    X = np.stack([v.witness for v in violations]).astype(np.float32)
    leaves = np.asarray(tree.apply(X))
    actions = np.asarray(tree.action)[leaves]
    ok = leaves == np.array([v.leaf for v in violations])
    ok &= actions == np.array([v.action for v in violations])
    ok &= region_mask(cp, domain, X.astype(np.float64))
    if cp.prev_feature >= 0:
        ok &= X[:, cp.prev_feature].astype(np.int64) != actions
    else:
        ok &= cp.forbidden[actions]
    return ok


def check_witness(tree: Any, cp: CompiledProperty, domain: Domain, v: Violation) -> None:
    """Raise :class:`WitnessError` unless ``v.witness`` is a valid observation of the region that
    the tree sends to ``v.leaf`` and that breaks the claim there."""
    if not check_witnesses(tree, cp, domain, [v])[0]:
        leaf = int(tree.apply(v.witness[None, :])[0])
        raise WitnessError(
            f"witness for property {cp.name!r}, leaf {v.leaf}: it reaches leaf {leaf} "
            f"(action {int(tree.action[leaf])}); in the region: "
            f"{region_contains(cp, domain, v.witness.astype(np.float64))}"
        )


def box_result(
    tree: Any, cp: CompiledProperty, boxes: LeafBoxes, compiled: CompiledSpec, *,
    max_witnesses: int | None = None, check: bool = True, ok_t: NDArray[np.bool_] | None = None,
) -> PropertyResult:
    """Decide one property with the box engine (it must have no linear rows)."""
    dom = compiled.domain
    rows, dis, meeting = violating_pairs(cp, boxes, ok_t)
    n_w = len(rows) if max_witnesses is None else min(len(rows), max_witnesses)
    violations: list[Violation] = []
    if n_w:
        lo, hi, x = witnesses(cp, boxes, dom, rows[:n_w], dis[:n_w])
        for k in range(n_w):
            leaf = int(boxes.leaves[rows[k]])
            a = int(boxes.actions[rows[k]])
            violations.append(Violation(cp.name, leaf, a, _action_name(compiled, a), lo[k],
                                        hi[k], x[k], "box", int(dis[k])))
        if check:
            good = check_witnesses(tree, cp, dom, violations)
            if not good.all():
                check_witness(tree, cp, dom, violations[int(np.flatnonzero(~good)[0])])
    return PropertyResult(
        name=cp.name, claim=cp.claim, status=VIOLATED if len(rows) else HOLDS, backend="box",
        n_leaves=len(boxes), meeting=meeting, violating=boxes.leaves[rows],
        violations=violations, description=cp.prop.description,
    )


def _action_name(compiled: CompiledSpec, a: int) -> str:
    names = compiled.action_names
    return names[a] if a < len(names) else str(a)


def verify_compiled(
    tree: Any, compiled: CompiledSpec, *, max_witnesses: int | None = None,
    check_witnesses: bool = True, boxes: LeafBoxes | None = None,
) -> VerificationResult:
    """Decide every property of ``compiled`` on ``tree``: the box engine, or the LP backend for
    properties with linear constraints. ``max_witnesses`` caps the violations built per
    property (all violating leaves are always listed); every built witness is checked by
    running the tree on it unless ``check_witnesses`` is false."""
    boxes = boxes if boxes is not None else LeafBoxes.of(tree, compiled.domain)
    props = list(compiled.properties)
    box_props = [cp for cp in props if not cp.needs_lp]
    blocks: dict[str, NDArray[np.bool_]] = {}
    for s in range(0, len(box_props), _BATCH):
        chunk = box_props[s : s + _BATCH]
        blocks.update(zip((cp.name for cp in chunk), meets_all(chunk, boxes), strict=True))
    out = []
    for cp in props:
        if cp.needs_lp:
            from msviper_gym.verify.milp import lp_result

            out.append(lp_result(tree, cp, boxes, compiled, max_witnesses=max_witnesses,
                                 check=check_witnesses))
        else:
            out.append(box_result(tree, cp, boxes, compiled, max_witnesses=max_witnesses,
                                  check=check_witnesses, ok_t=blocks[cp.name]))
    return VerificationResult(out, compiled, boxes)


#: Properties whose disjuncts are stacked into one matrix by :func:`meets_all`.
_BATCH = 500
