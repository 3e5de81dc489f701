"""Vibration: nodes deciding on roll/pitch rates, and the vibration space (Algorithms 6–9).

Both methods work on the tree and its feature layout alone. The roll/pitch-rate features
``V_E`` are found through the layout (group ``"imu"``, names ``roll_rate``/``pitch_rate`` with
``[l{k}]`` lag suffixes; see :mod:`msviper_gym.metrics`), not hard-coded indices as the paper's
``{872, 873, 883, ...}``.

Method 1 (Algorithms 6, 7): ``vibration-threshold``
    Flags the inner nodes that split on a feature of ``V_E``; the fix shifts each of their
    thresholds by ``h`` (option, default 0.1). ``h`` is a hyperparameter to tune by measuring
    the vibration after each try; its sign decides which side of each split grows (``x <= t``
    goes left, so ``h > 0`` sends more states left).

Method 2 (Algorithms 8, 9): ``vibration``
    The vibration space is ``S = {x : Σ_j γ^{k_j} |x_j| <= V}`` over the features of ``V_E``
    (``k_j`` the lag of feature ``j``): a weighted L1 ball, i.e. a cross-polytope with vertices
    ``±(V / γ^{k_j}) e_j``. (The paper calls it "a hyperrectangle and convex hull"; it is the
    convex hull of those 2d vertices.) Algorithm 8 walks the tree from the root, depth first;
    a node whose box (restricted to ``V_E``) has a surface meeting the surface of ``S`` is
    flagged and not descended into, otherwise its children are searched.

    The test is exact and closed form. Over the closed box ``B = Π [l_j, u_j]`` the weighted L1
    norm ``f`` ranges over ``[f_min, f_max]`` with ``f_min = Σ w_j dist(0, [l_j, u_j])`` and
    ``f_max = Σ w_j max(|l_j|, |u_j|)`` (infinite for an unbounded box). Then

    * ``f_min > V``: the box is fully outside ``S`` (relation ``"outside"``);
    * ``f_max < V``: the box is fully inside the interior of ``S`` (``"inside"``);
    * ``l_j < −V/w_j`` and ``u_j > V/w_j`` for all ``j``: ``S`` lies in the interior of the
      box (``"contains"``; the root's box, all of space, is one);
    * otherwise the surfaces meet (``"boundary"``: flagged). For ``d >= 2`` this is exact:
      ``∂S`` is connected and meets the closed box (``f`` takes the value ``V`` on it), so if
      it is not inside the box's interior it crosses the box's surface. For ``d = 1`` it is
      the analogue: the interval has an end in ``S`` and reaches ``S``'s edge.

    Boxes use their closure (a box's lower bounds are exclusive). Outside and inside boxes
    have only outside and inside descendants, so the search stops there: the same result as
    the paper's full descent, with fewer tests. Empty boxes are skipped.

    The fix (Algorithm 9) remaps the action of every leaf at or under a flagged node by
    ``M_c``. The default, ``"reduced"``, is each action's reduced-magnitude counterpart from
    the action table (:meth:`~msviper_gym.actions.ActionTable.reduced`). ``"paper"`` is the
    paper's literal mapping, :data:`PAPER_MAPPING`, which agrees with ``"reduced"`` except
    where it looks mistyped (see there). A dict ``{action: action}`` is accepted too.
"""

from __future__ import annotations

from collections.abc import Mapping
from typing import Any

import numpy as np
from numpy.typing import NDArray

from msviper_gym.actions import ActionTable
from msviper_gym.fixes._common import (
    OptionError,
    ensure_action,
    leaf_descendants,
    option_float,
)
from msviper_gym.fixes.contract import DetectionContext, Finding, Findings
from msviper_gym.layout import FeatureLayout
from msviper_gym.metrics import DEFAULT_GAMMA, VibrationFeatures, vibration_features
from msviper_gym.tree import DecisionTree

__all__ = [
    "PAPER_MAPPING",
    "RELATIONS",
    "VibrationSpaceDetector",
    "VibrationSpaceModifier",
    "VibrationThresholdDetector",
    "VibrationThresholdModifier",
    "action_mapping",
    "box_relation",
    "weighted_l1_range",
]

#: The paper's ``M_c`` (Algorithm 9), literally. It maps 7 → 8, turning a gentle right
#: rotation (0, −0.4) into a gentle left one (0, 0.4) — likely a typo for 7 → 7 — and 8 → 6,
#: a gentle left rotation into slow straight driving, where 5 → 8 (the reduced left rotation)
#: was probably meant; 5 and 6 are missing and keep their action here. Everywhere else it is
#: the reduced-magnitude counterpart (the default mapping).
PAPER_MAPPING: dict[int, int] = {
    0: 13, 1: 7, 2: 6, 3: 3, 4: 14, 8: 6, 7: 8, 9: 13, 10: 14, 11: 13, 12: 14, 13: 13, 14: 14,
}

#: How a node's box relates to the vibration space.
RELATIONS = ("empty", "outside", "inside", "contains", "boundary")


def _features(context: DetectionContext, by: str) -> tuple[FeatureLayout, VibrationFeatures]:
    group = str(context.option("imu_group", "imu"))
    layout = context.require_layout(group, by=by)
    roll = tuple(context.option("roll_names") or ("roll_rate",))
    pitch = tuple(context.option("pitch_names") or ("pitch_rate",))
    return layout, vibration_features(layout, group=group, roll=roll, pitch=pitch, by=by)


_FEATURE_OPTIONS: dict[str, Any] = {"imu_group": "imu", "roll_names": None, "pitch_names": None}


# --------------------------------------------------------------------------- method 1
class VibrationThresholdDetector:
    """Inner nodes that split on a roll- or pitch-rate feature (Algorithm 6).

    Options: ``imu_group`` (default ``"imu"``), ``roll_names``, ``pitch_names``.
    """

    name = "vibration-threshold"
    description = "inner nodes splitting on roll/pitch-rate features (Algorithm 6)"
    requires = ("imu",)
    needs_env = False
    target_metric = "vibration"
    options: Mapping[str, Any] = dict(_FEATURE_OPTIONS)

    def detect(self, context: DetectionContext) -> Findings:
        """Flag every inner node testing a feature of ``V_E``."""
        by = f"detector {self.name!r}"
        layout, feats = _features(context, by)
        tree = context.tree
        lag_of = dict(zip(feats.indices.tolist(), feats.lags.tolist(), strict=True))
        qty_of = dict(zip(feats.indices.tolist(), feats.quantities, strict=True))
        items = []
        for node in tree.preorder.tolist():
            f = int(tree.feature[node])
            if f < 0 or f not in lag_of:
                continue
            items.append(
                Finding(
                    node=node,
                    reason=f"splits on {layout[f].name} <= {float(tree.threshold[node]):.4g}",
                    evidence={
                        "feature": f,
                        "feature_name": layout[f].name,
                        "quantity": qty_of[f],
                        "lag": lag_of[f],
                        "threshold": float(tree.threshold[node]),
                    },
                )
            )
        summary = {
            "vibration_features": [layout[i].name for i in feats.indices.tolist()],
            "n_inner_nodes": int(tree.n_nodes - tree.n_leaves),
            "n_flagged": len(items),
        }
        return Findings(self.name, items, summary)


class VibrationThresholdModifier:
    """Shift the threshold of each flagged node by ``h`` (Algorithm 7). Option ``h`` (0.1)."""

    name = "vibration-threshold"
    description = "shift the thresholds of roll/pitch-rate splits by h (Algorithm 7)"
    options: Mapping[str, Any] = {"h": 0.1}

    def modify(
        self, tree: DecisionTree, findings: Findings, context: DetectionContext
    ) -> dict[str, Any]:
        """``threshold <- threshold + h`` at every flagged inner node."""
        h = option_float(context.option("h", 0.1), "h")
        notes: dict[str, Any] = {}
        for node in dict.fromkeys(findings.nodes):
            if tree.is_leaf[node]:
                notes[str(node)] = {"skipped": "a leaf has no threshold"}
                continue
            old = float(tree.threshold[node])
            tree.set_threshold(node, old + h)
            notes[str(node)] = {"threshold_before": old, "threshold_after": old + h}
        return notes


# --------------------------------------------------------------------------- method 2
def weighted_l1_range(
    lower: NDArray[np.float64], upper: NDArray[np.float64], weights: NDArray[np.float64]
) -> tuple[float, float]:
    """``(min, max)`` of ``Σ_j w_j |x_j|`` over the closed box ``[lower, upper]`` (``w > 0``)."""
    lo, hi = np.asarray(lower, np.float64), np.asarray(upper, np.float64)
    w = np.asarray(weights, np.float64)
    nearest = np.where((lo <= 0.0) & (hi >= 0.0), 0.0, np.minimum(np.abs(lo), np.abs(hi)))
    farthest = np.maximum(np.abs(lo), np.abs(hi))
    return float(np.sum(w * nearest)), float(np.sum(w * farthest))


def box_relation(
    lower: NDArray[np.float64],
    upper: NDArray[np.float64],
    weights: NDArray[np.float64],
    radius: float,
) -> str:
    """How the box relates to ``{x : Σ w_j |x_j| <= radius}``: one of :data:`RELATIONS`.

    See the module docstring for the tests; ``"boundary"`` means the surfaces meet.
    """
    lo, hi = np.asarray(lower, np.float64), np.asarray(upper, np.float64)
    if np.any(lo >= hi):
        return "empty"
    f_min, f_max = weighted_l1_range(lo, hi, weights)
    if f_min > radius:
        return "outside"
    if f_max < radius:
        return "inside"
    reach = radius / np.asarray(weights, np.float64)
    if np.all(lo < -reach) and np.all(hi > reach):
        return "contains"
    return "boundary"


def _space_options(context: DetectionContext) -> tuple[float, float]:
    radius = option_float(context.option("threshold", 0.5), "threshold", low=0.0, low_open=True)
    gamma = option_float(
        context.option("gamma", DEFAULT_GAMMA), "gamma", low=0.0, high=1.0, low_open=True
    )
    return radius, gamma


class VibrationSpaceDetector:
    """Nodes whose box surface meets the vibration space's surface (Algorithm 8).

    Options: ``threshold`` (``V``, default 0.5 rad/s), ``gamma`` (default 0.9), ``imu_group``,
    ``roll_names``, ``pitch_names``.
    """

    name = "vibration"
    description = "nodes whose box boundary meets the vibration space V_b <= V (Algorithm 8)"
    requires = ("imu",)
    needs_env = False
    target_metric = "vibration"
    options: Mapping[str, Any] = {"threshold": 0.5, "gamma": DEFAULT_GAMMA, **_FEATURE_OPTIONS}

    def detect(self, context: DetectionContext) -> Findings:
        """Search the tree from the root as Algorithm 8 does."""
        by = f"detector {self.name!r}"
        layout, feats = _features(context, by)
        radius, gamma = _space_options(context)
        tree = context.tree
        weights = feats.weights(gamma)
        lower, upper = tree.boxes()
        cols = feats.indices
        left, right = tree.left, tree.right
        items: list[Finding] = []
        tested = 0
        stack = [0]
        while stack:
            node = stack.pop()
            lo, hi = lower[node, cols], upper[node, cols]
            relation = box_relation(lo, hi, weights, radius)
            tested += 1
            if relation == "boundary":
                f_min, f_max = weighted_l1_range(lo, hi, weights)
                n_leaves = len(leaf_descendants(tree, node))
                items.append(
                    Finding(
                        node=node,
                        reason=(
                            f"box V_b range [{f_min:.3g}, {f_max:.3g}] crosses V = {radius:g}"
                            f" ({n_leaves} lea{'f' if n_leaves == 1 else 'ves'})"
                        ),
                        evidence={
                            "v_b_min": f_min,
                            "v_b_max": f_max,
                            "is_leaf": bool(left[node] == -1),
                            "n_leaves": n_leaves,
                            "depth": int(tree.node_depth[node]),
                            "bounds": {
                                layout[int(c)].name: [float(a), float(b)]
                                for c, a, b in zip(cols, lo, hi, strict=True)
                                if np.isfinite(a) or np.isfinite(b)
                            },
                        },
                    )
                )
            elif relation == "contains" and left[node] != -1:
                stack.append(int(left[node]))
                stack.append(int(right[node]))
        summary = {
            "threshold": radius,
            "gamma": gamma,
            "vibration_features": [layout[i].name for i in cols.tolist()],
            "weights": weights.tolist(),
            "nodes_tested": tested,
            "n_flagged": len(items),
        }
        return Findings(self.name, items, summary)


def action_mapping(spec: Any, table: ActionTable) -> dict[int, int]:
    """``M_c`` as a dict: ``"reduced"`` (default), ``"paper"``, or a mapping of action ids."""
    if spec is None or spec == "reduced":
        return {a: table.reduced(a) for a in range(table.n)}
    if spec == "paper":
        return dict(PAPER_MAPPING)
    if isinstance(spec, Mapping):
        out: dict[int, int] = {}
        for k, v in spec.items():
            try:
                out[int(k)] = int(v)
            except (TypeError, ValueError):
                raise OptionError(f"option 'mapping' must map action ids, got {k!r}: {v!r}") from None
        return out
    raise OptionError(
        f"option 'mapping' must be 'reduced', 'paper' or a dict of action ids, got {spec!r}"
    )


def _checked_mapping(spec: Any, table: ActionTable, n_actions: int) -> dict[int, int]:
    """:func:`action_mapping`, every action in it (from and to) an id below ``n_actions``."""
    mapping = action_mapping(spec, table)
    for source, target in mapping.items():
        for role, action in (("maps action", source), ("maps to action", target)):
            if not 0 <= action < n_actions:
                raise OptionError(
                    f"option 'mapping' {role} {action}, which is out of range: the env has "
                    f"{n_actions} actions (ids 0..{n_actions - 1}; {table.name!r} table)"
                )
    return mapping


class VibrationSpaceModifier:
    """Remap the actions of the leaves at or under each flagged node by ``M_c`` (Algorithm 9).

    Option ``mapping``: ``"reduced"`` (default), ``"paper"`` or ``{action: action}``.
    """

    name = "vibration"
    description = "remap leaf actions under vibration-space nodes to slower ones (Algorithm 9)"
    options: Mapping[str, Any] = {"mapping": "reduced"}

    def check_options(self, options: Mapping[str, Any], actions: ActionTable, n_actions: int) -> None:
        """Refuse, before any episode runs, a ``mapping`` that names an action the env lacks."""
        _checked_mapping(options.get("mapping", "reduced"), actions, n_actions)

    def modify(
        self, tree: DecisionTree, findings: Findings, context: DetectionContext
    ) -> dict[str, Any]:
        """Apply ``M_c`` to every leaf under a flagged node (each leaf once)."""
        table = context.actions
        mapping = _checked_mapping(context.option("mapping", "reduced"), table, table.n)
        leaves: dict[int, int] = {}
        for node in findings.nodes:
            for leaf in leaf_descendants(tree, node):
                leaves.setdefault(leaf, node)
        notes: dict[str, Any] = {}
        for leaf, flagged in leaves.items():
            before = int(tree.action[leaf])
            after = mapping.get(before, before)
            if after == before:
                continue
            ensure_action(tree, after, table)
            tree.set_leaf_action(leaf, after)
            notes[str(leaf)] = {"action_before": before, "action_after": after, "under": flagged}
        return notes
