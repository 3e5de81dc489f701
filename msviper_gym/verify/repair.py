"""Repair: edit the fewest leaves so that every property of a spec holds, then prove it.

A leaf that breaks a property must change (nothing else decides what its states get), and a
leaf that breaks none need not, so the repair edits exactly the violating leaves:

1. **Split along the region's boundary.** Where only part of the leaf's box lies in the
   region, the leaf is split (:meth:`~msviper_gym.tree.DecisionTree.split_leaf`) on each
   feature whose region bound cuts the box — one split per cutting face, at the threshold that
   separates the float32 values inside from those outside (``k - 0.5`` for cells and integers).
   The parts outside keep the old action, so behaviour outside the region is unchanged. A leaf
   entirely inside the region is not split.
2. **Set an allowed action** on the part inside (:meth:`set_leaf_action`). The rule: among the
   actions the property allows (and, where possible, that no other property whose region meets
   this part forbids), the one **closest to the leaf's current action** in (linear, angular)
   speed fractions — Euclidean distance, ties to the smaller change of angular speed, then to
   the lower id. So a forbidden ``fwd`` (1, 0) becomes ``stop`` (0, 0) under "never forward",
   a forbidden ``stop`` becomes ``slow`` (0.4, 0) under "never stop". Only actions of the
   action set the tree runs in are candidates (:func:`assignable_actions`: the ids both the
   tree and the compiled spec's action table define), so a 6-action tree gets ids 0-5 only
   (there a forbidden ``stop`` becomes ``fwd``, its nearest move). For ``same_as_previous`` the
   part is split on ``prev_action`` into one leaf per value ``v``, each given action ``v``.
3. **Re-verify**, and repeat on what is left (a leaf meeting several boxes of an
   ``occupied = "any"`` region is cut one box per round), until every property holds.

Two cases are repaired conservatively (soundly, but over more states than strictly needed):
a region with linear constraints is cut along its bounds only (a linear boundary is not
axis-aligned), and an ``unchanged`` region along its boxes (the equal-lags condition is not a
box). The final verification is what counts: the repair reports success only when every
property is proved; otherwise it raises :class:`~msviper_gym.verify.errors.RepairError`
(e.g. two properties that demand different actions on the same states).

The plugin pair ``verified-repair`` (:class:`VerifiedRepairDetector`,
:class:`VerifiedRepairModifier`) runs this through ``msviper fix``; N+ comes from the tree's
edit log as for every fix.
"""

from __future__ import annotations

from collections.abc import Mapping
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

import numpy as np
from numpy.typing import NDArray

from msviper_gym.actions import ActionTable
from msviper_gym.plugins import DetectionContext, Finding, Findings
from msviper_gym.verify.compile import CompiledProperty, CompiledSpec, compile_spec
from msviper_gym.verify.domain import REAL
from msviper_gym.verify.engine import (
    HOLDS,
    LeafBoxes,
    VerificationResult,
    meets,
    verify_compiled,
)
from msviper_gym.verify.errors import RepairError, SpecError
from msviper_gym.verify.spec import Spec, load_spec

__all__ = [
    "RepairResult",
    "VerifiedRepairDetector",
    "VerifiedRepairModifier",
    "assignable_actions",
    "closest_action",
    "repair_tree",
]


@dataclass
class RepairResult:
    """What :func:`repair_tree` did: ``edits`` (one note per repaired leaf part), the rounds,
    the verification before and after, and N+."""

    before: VerificationResult
    after: VerificationResult
    edits: list[dict[str, Any]] = field(default_factory=list)
    rounds: int = 0
    n_plus: int = 0

    def to_dict(self) -> dict[str, Any]:
        """JSON-ready summary."""
        return {
            "rounds": self.rounds,
            "n_plus": self.n_plus,
            "leaves_edited": len({e["leaf"] for e in self.edits}),
            "edits": self.edits,
            "before": {r.name: r.status for r in self.before},
            "after": {r.name: r.status for r in self.after},
            "violating_leaves_before": {r.name: len(r.violating) for r in self.before},
        }


def closest_action(current: int, allowed: NDArray[np.bool_], table: ActionTable) -> int:
    """The allowed action nearest ``current`` (see the module docstring for the rule)."""
    ids = np.flatnonzero(allowed)
    if not ids.size:
        raise RepairError("no action is allowed here")
    fr = table.fractions
    cur = fr[current] if current < table.n else np.zeros(2)
    d = np.linalg.norm(fr[ids] - cur, axis=1)
    dang = np.abs(fr[ids, 1] - cur[1])
    order = np.lexsort((ids, np.round(dang, 12), np.round(d, 12)))
    return int(ids[order[0]])


def assignable_actions(tree: Any, compiled: CompiledSpec) -> NDArray[np.bool_]:
    """Mask over ``tree``'s action ids of those the repair may assign: the ids both the tree
    (its ``n_actions`` and ``action_names``) and the action table the spec was compiled with
    (the env's action set: :data:`~msviper_gym.actions.STANDARD_ACTIONS` has ids 0-5,
    :data:`~msviper_gym.actions.EXPANDED_ACTIONS` 0-14) define. A tree distilled in the
    6-action env is thus never given one of the reduced-speed ids 6-14, which that env cannot
    execute, even where one of them would be the closest allowed action.

    Raises
    ------
    RepairError
        The tree and the table share no action id.
    """
    n = min(tree.n_actions, len(tree.action_names), compiled.table.n,
            len(compiled.action_names))
    if n <= 0:
        raise RepairError(
            f"the tree ({tree.n_actions} actions) and the action table {compiled.table.name!r} "
            f"({compiled.table.n} actions) share no action id"
        )
    mask = np.zeros(tree.n_actions, dtype=bool)
    mask[:n] = True
    return mask


def _cut_threshold(kind: int, value: float, side: str) -> tuple[float, float]:
    """``(threshold, bound)`` cutting at closed bound ``value``.

    ``side="below"``: values ``< value`` go left, whose new closed upper bound is ``bound``;
    ``"above"``: values ``<= value`` go left, the right part's new closed lower bound is
    ``bound``. Cells and integers are cut half-way (``k ± 0.5``).
    """
    if kind != REAL:
        return (value - 0.5, value - 1.0) if side == "below" else (value + 0.5, value + 1.0)
    f = np.float32(value)
    if side == "below":
        t = float(np.nextafter(f, np.float32(-np.inf)))
        return t, t
    return float(value), float(np.nextafter(f, np.float32(np.inf)))


Piece = tuple[int, NDArray[np.float64], NDArray[np.float64]]


def _isolate(tree: Any, piece: Piece, lo: NDArray[np.float64], hi: NDArray[np.float64],
             kind: NDArray[np.int64]) -> tuple[Piece, list[Piece], list[int]]:
    """Split the leaf of ``piece`` until one leaf covers exactly its box ∩ ``[lo, hi]``.

    Returns that part, the parts split off (outside ``[lo, hi]``, with their boxes) and the
    features split on.
    """
    node, plo, phi = piece
    plo, phi = plo.copy(), phi.copy()
    act = int(tree.action[node])
    outside: list[Piece] = []
    split_on: list[int] = []
    for f in np.flatnonzero((lo > plo) | (hi < phi)).tolist():
        if lo[f] > plo[f]:
            t, bound = _cut_threshold(int(kind[f]), float(lo[f]), "below")
            left, node = tree.split_leaf(node, feature=f, threshold=t, left_action=act,
                                         right_action=act)
            olo, ohi = plo.copy(), phi.copy()
            ohi[f] = bound
            outside.append((left, olo, ohi))
            plo[f] = lo[f]
            split_on.append(f)
        if hi[f] < phi[f]:
            t, bound = _cut_threshold(int(kind[f]), float(hi[f]), "above")
            node, right = tree.split_leaf(node, feature=f, threshold=t, left_action=act,
                                          right_action=act)
            olo, ohi = plo.copy(), phi.copy()
            olo[f] = bound
            outside.append((right, olo, ohi))
            phi[f] = hi[f]
            split_on.append(f)
    return (node, plo, phi), outside, split_on


def repair_tree(
    tree: Any, compiled: CompiledSpec, *, allowed_actions: Any = None, max_rounds: int = 50
) -> RepairResult:
    """Repair ``tree`` in place so that every property of ``compiled`` holds (module docstring).

    Parameters
    ----------
    allowed_actions:
        Action ids the repair may assign (default: every id the tree and the table share,
        :func:`assignable_actions`; compile the spec with the env's action table, e.g.
        ``compile_for_tree(tree, spec, actions=STANDARD_ACTIONS)`` for a 6-action tree).
    max_rounds:
        Most verify-and-edit rounds.

    Raises
    ------
    RepairError
        Some property still fails after the rounds (named in the message), or a part of a leaf
        has no allowed action.
    """
    table = compiled.table
    dom = compiled.domain
    names = dom.layout.names
    cand = assignable_actions(tree, compiled)
    if allowed_actions is not None:
        keep = np.zeros_like(cand)
        for a in allowed_actions:
            if not 0 <= int(a) < tree.n_actions or not cand[int(a)]:
                raise RepairError(
                    f"allowed action {a} is not in the action set the tree runs in; expected "
                    f"one of the ids {np.flatnonzero(cand).tolist()} "
                    f"({', '.join(compiled.action_names[i] for i in np.flatnonzero(cand))})"
                )
            keep[int(a)] = True
        cand &= keep
    mark = tree.mark()
    boxes = LeafBoxes.of(tree, dom)
    before = result = verify_compiled(tree, compiled, boxes=boxes)
    edits: list[dict[str, Any]] = []
    rounds = 0
    closest: dict[tuple[int, bytes], int] = {}
    while not result.all_hold:
        if rounds >= max_rounds:
            bad = [r.name for r in result if not r.holds]
            raise RepairError(
                f"after {max_rounds} rounds properties {bad} still fail; they may demand "
                "different actions on the same states"
            )
        rounds += 1
        row_of = {int(leaf): k for k, leaf in enumerate(boxes.leaves.tolist())}
        # which properties' regions meet each leaf (to prefer actions none of them forbids)
        meeting = {q.name: meets(q, boxes).any(axis=1) for q in compiled.properties
                   if q.prev_feature < 0}
        touched: set[int] = set()
        for pr in result:
            if pr.holds:
                continue
            cp = compiled.get(pr.name)
            leaves = [v.leaf for v in pr.violations] + list(pr.undecided)
            leaves = [leaf for leaf in dict.fromkeys(leaves) if leaf not in touched]
            if not leaves:
                continue
            rows = np.array([row_of[leaf] for leaf in leaves], dtype=np.int64)
            lp_rows = set(pr.undecided) | {v.leaf for v in pr.violations if v.disjunct < 0}
            hit = meets(cp, boxes, rows)
            for k, leaf in enumerate(leaves):
                r = int(rows[k])
                if leaf in lp_rows:
                    disjuncts = [(cp.base_lo, cp.base_hi)]
                else:
                    disjuncts = [(cp.lo[d], cp.hi[d]) for d in np.flatnonzero(hit[k])]
                old = int(tree.action[leaf])
                own = cand & ~cp.forbidden
                pref = own.copy()
                for q in compiled.properties:
                    if q is not cp and q.prev_feature < 0 and meeting[q.name][r]:
                        pref &= ~q.forbidden
                allowed = pref if pref.any() else own
                pieces: list[Piece] = [(leaf, boxes.lo[r], boxes.hi[r])]
                note: dict[str, Any] = {"property": cp.name, "leaf": leaf, "old_action": old,
                                        "parts": 0, "split_on": []}
                for dlo, dhi in disjuncts:
                    rest: list[Piece] = []
                    for piece in pieces:
                        lo, hi = np.maximum(piece[1], dlo), np.minimum(piece[2], dhi)
                        if np.any(lo > hi):
                            rest.append(piece)
                            continue
                        inside, outside, split_on = _isolate(tree, piece, lo, hi, dom.kind)
                        rest.extend(outside)
                        note["split_on"].extend(names[f] for f in split_on)
                        note["parts"] += 1
                        node = inside[0]
                        if cp.prev_feature >= 0:
                            _prev_split(tree, cp, node, inside, cand)
                            note["new_action"] = "prev_action"
                            continue
                        if not allowed.any():
                            raise RepairError(
                                f"property {cp.name!r} allows no action the repair may assign"
                            )
                        key = (int(tree.action[node]), allowed.tobytes())
                        if key not in closest:
                            closest[key] = closest_action(key[0], allowed, table)
                        new = closest[key]
                        if int(tree.action[node]) != new:
                            tree.set_leaf_action(node, new)
                        note["new_action"] = new
                        note["new_action_name"] = compiled.action_names[new]
                    pieces = rest
                edits.append(note)
                touched.add(leaf)
        boxes = LeafBoxes.of(tree, dom)
        result = verify_compiled(tree, compiled, boxes=boxes)
    return RepairResult(before, result, edits, rounds, tree.n_plus(mark))


def _prev_split(tree: Any, cp: CompiledProperty, node: int, inside: Piece,
                cand: NDArray[np.bool_]) -> None:
    """Split ``node`` on ``prev_action`` into one leaf per value ``v``, each with action ``v``."""
    p = cp.prev_feature
    values = list(range(int(inside[1][p]), int(inside[2][p]) + 1))
    if any(v >= tree.n_actions or not cand[v] for v in values):
        raise RepairError(
            f"property {cp.name!r}: prev_action values {values} include ids the repair may not "
            "assign"
        )
    for v in values[:-1]:
        _, node = tree.split_leaf(node, feature=p, threshold=v + 0.5, left_action=v,
                                  right_action=values[-1])
    if int(tree.action[node]) != values[-1]:
        tree.set_leaf_action(node, values[-1])


# --------------------------------------------------------------------------- plugins
def _compiled(context: DetectionContext, by: str) -> CompiledSpec:
    spec = context.option("spec")
    if spec is None:
        raise SpecError(
            f"{by} needs a spec: pass --spec FILE (or the option spec=FILE), e.g. "
            "specs/indoor-safety.toml"
        )
    if isinstance(spec, CompiledSpec):
        return spec
    if not isinstance(spec, Spec):
        spec = load_spec(Path(str(spec)))
    return compile_spec(spec, context.layout, context.actions, context.tree.action_names)


class VerifiedRepairDetector:
    """Flags every leaf that breaks a property of the spec (option ``spec``: a file path).

    Each finding names the property, the leaf's action and the sub-box where it fails; the
    verification itself travels to the modifier in ``findings.data``.
    """

    name = "verified-repair"
    description = "leaves that break a property of a spec (msviper verify), with witnesses"
    requires = ()
    needs_env = False
    target_metric = None
    options: Mapping[str, Any] = {"spec": None}

    def detect(self, context: DetectionContext) -> Findings:
        """Verify the spec on ``context.tree``; one finding per violating leaf."""
        compiled = _compiled(context, f"detector {self.name!r}")
        result = verify_compiled(context.tree, compiled)
        dom = compiled.domain
        items: list[Finding] = []
        seen: set[int] = set()
        for pr in result:
            for v in pr.violations:
                if v.leaf in seen:
                    continue
                seen.add(v.leaf)
                narrowed = v.narrowed(dom)
                items.append(Finding(
                    node=v.leaf,
                    reason=f"breaks {pr.name!r}: action {v.action_name} ({pr.claim})",
                    evidence={
                        "property": pr.name, "action": v.action,
                        "sub_box": dict(list(narrowed.items())[:12]),
                    },
                ))
            for leaf in pr.undecided:
                if leaf not in seen:
                    seen.add(leaf)
                    items.append(Finding(node=leaf, reason=f"undecided for {pr.name!r}",
                                         evidence={"property": pr.name}))
        summary = {
            "spec": compiled.spec.source,
            "properties": {r.name: r.status for r in result},
            "violating_leaves": {r.name: len(r.violating) for r in result},
            "n_leaves": len(result.boxes),
        }
        return Findings(self.name, items, summary,
                        data={"compiled": compiled, "verification": result})


class VerifiedRepairModifier:
    """Repairs the violating leaves and re-verifies (:func:`repair_tree`).

    Options: ``spec`` (shared with the detector), ``allowed_actions`` (ids the repair may
    assign; default all), ``max_rounds`` (default 50).
    """

    name = "verified-repair"
    description = "split violating leaves along the region, set the closest allowed action, re-verify"
    options: Mapping[str, Any] = {"spec": None, "allowed_actions": None, "max_rounds": 50}
    action_options = ("allowed_actions",)

    def modify(self, tree: Any, findings: Findings, context: DetectionContext) -> dict[str, Any]:
        """Repair ``tree`` (a copy) in place; returns the repair's summary.

        With no findings nothing is changed (the contract: a modifier edits what was found);
        otherwise every property of the spec is repaired and proved.
        """
        if not findings.items:
            return {"edits": [], "n_plus": 0, "note": "no violating leaves were found"}
        compiled = findings.data.get("compiled") or _compiled(context, f"modifier {self.name!r}")
        allowed = context.option("allowed_actions")
        if allowed is not None and not isinstance(allowed, (list, tuple)):
            allowed = [allowed]
        rounds = context.option("max_rounds", 50)
        res = repair_tree(tree, compiled, allowed_actions=allowed, max_rounds=int(rounds))
        out = res.to_dict()
        out["all_hold_after"] = all(s == HOLDS for s in out["after"].values())
        if len(out["edits"]) > 200:
            out["edits"] = out["edits"][:200]
            out["edits_truncated"] = True
        return out
