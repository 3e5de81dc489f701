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
    """

    leaves: NDArray[np.int64]
    actions: NDArray[np.int64]
    lo: NDArray[np.float64]
    hi: NDArray[np.float64]
    unreachable: NDArray[np.int64]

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
    (linear constraints ignored; exact for everything else)."""
    BL = boxes.lo if rows is None else boxes.lo[rows]
    BU = boxes.hi if rows is None else boxes.hi[rows]
    F = np.unique(np.concatenate([*cp.constrained, np.zeros(0, dtype=np.int64)]))
    LO, HI = cp.lo[:, F], cp.hi[:, F]  # (d, |F|)
    ok = np.all(
        (BL[:, None, F] <= HI[None]) & (BU[:, None, F] >= LO[None]), axis=2
    )  # (n, d)
    if cp.classes.size:
        C = cp.classes
        lo_c = np.maximum(BL[:, None, C], cp.lo[None][:, :, C]).max(axis=3)  # (n, d, k)
        hi_c = np.minimum(BU[:, None, C], cp.hi[None][:, :, C]).min(axis=3)
        ok &= np.all(lo_c <= hi_c, axis=2)
    return ok


def _prev_range(cp: CompiledProperty, boxes: LeafBoxes, rows: NDArray[np.int64]
                ) -> tuple[NDArray[np.float64], NDArray[np.float64]]:
    p = cp.prev_feature
    plo = np.maximum(boxes.lo[rows, p][:, None], cp.lo[None, :, p])
    phi = np.minimum(boxes.hi[rows, p][:, None], cp.hi[None, :, p])
    return plo, phi


def violating_pairs(cp: CompiledProperty, boxes: LeafBoxes
                    ) -> tuple[NDArray[np.int64], NDArray[np.int64], int]:
    """``(rows, disjuncts, meeting)``: the leaf rows that break the claim with, for each, the
    first disjunct where it does; ``meeting`` counts the leaves whose box meets the region."""
    ok = meets(cp, boxes)
    meeting = int(ok.any(axis=1).sum())
    if cp.prev_feature >= 0:
        rows_all = np.arange(len(boxes))
        plo, phi = _prev_range(cp, boxes, rows_all)
        bad = ok & ((phi > plo) | (plo != boxes.actions[:, None]))
    else:
        forb = cp.forbidden[boxes.actions] if cp.forbidden.size else np.zeros(len(boxes), bool)
        bad = ok & forb[:, None]
    rows = np.flatnonzero(bad.any(axis=1))
    return rows, np.argmax(bad[rows], axis=1), meeting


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
    max_witnesses: int | None = None, check: bool = True,
) -> PropertyResult:
    """Decide one property with the box engine (it must have no linear rows)."""
    dom = compiled.domain
    rows, dis, meeting = violating_pairs(cp, boxes)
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
    out = []
    for cp in compiled.properties:
        if cp.needs_lp:
            from msviper_gym.verify.milp import lp_result

            out.append(lp_result(tree, cp, boxes, compiled, max_witnesses=max_witnesses,
                                 check=check_witnesses))
        else:
            out.append(box_result(tree, cp, boxes, compiled, max_witnesses=max_witnesses,
                                  check=check_witnesses))
    return VerificationResult(out, compiled, boxes)
