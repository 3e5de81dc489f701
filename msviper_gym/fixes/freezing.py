"""Freezing: stop leaves among static obstacles (the paper's Algorithms 2 and 3).

The freezing robot problem: among obstacles the robot stops and stays stopped. With static
obstacles nothing ever changes, so a policy that stops there stops for ever.

Detection (Algorithm 2), from the tree and its feature layout alone
-------------------------------------------------------------------
A leaf is flagged when

1. its action is a stop action ``a_F``: by default the actions with zero linear *and* zero
   angular speed, i.e. action 3 of the shared table. This follows the paper ("the Stop
   action"). Pure rotations (zero linear speed) do not count, because they are what the fix
   assigns, and the reduced-speed actions (0.4 linear) still move. Option ``stop_actions``
   widens ``a_F`` (the paper allows "an action or collection of actions");
2. its box implies static obstacles: ``m_C <= m_A``, where ``m_C`` is the number of grid
   cells (ring, sector) "in which movement occurs" according to the box.

Interpretations, where the paper leaves room:

* **What "movement in a cell" means for a box.** Grid values are 0/1, so at each lag a box
  admits a set of cell values: ``{0}``, ``{1}`` or ``{0, 1}`` (``lower < v <= upper``). A cell
  moves when these sets differ across the lags (rule ``"paper"``, the default). That is the
  paper's edge-case rule: a box admitting both moving and non-moving histories counts as
  stationary "so long as the bounds of those dimensions remain the same for all timesteps";
  bounds are compared as the value sets they admit, since thresholds 0.3 and 0.7 admit the
  same cell values. Rule ``"forced"`` is the lenient reading: a cell moves only when the box
  admits no constant history at all (e.g. occupied at lag 0 and free at lag 1).
* **``m_C < m_A`` or ``m_C <= m_A``.** Algorithm 2 writes ``m_C < m_A``, but the text defines
  ``m_A`` as "the maximum number of cells that can contain movement while still considering
  the obstacles as static" and says ``m_A = 0`` means "perfectly still", which ``<`` would
  never flag. We follow the text: flagged when ``m_C <= m_A`` (default ``m_A = 0``).
* A layout with a single lag cannot show movement, so every stop leaf is flagged there.
* Leaves whose box is empty (no observation reaches them) are not flagged.

Fix (Algorithm 3)
-----------------
Each flagged leaf gets a pure rotation away from the side with more obstacles: left
(``a_L``, the full-speed left turn on the spot, action 5) when the majority of obstacles are on
the right, else right (``a_R``, action 1) — literally the paper's if/else, so ties turn right.
"Obstacles on a side" are the cells the box *forces* occupied (admits only 1) at lag 0 in the
sectors whose centre is right (angle < 0) or left of straight ahead; ties are broken by the
forced-occupied cells over all lags, then by the cells that may be occupied at lag 0.
"""

from __future__ import annotations

from collections.abc import Mapping, Sequence
from dataclasses import dataclass
from typing import Any

import numpy as np
from numpy.typing import NDArray

from msviper_gym.actions import ActionTable
from msviper_gym.errors import unknown_name_message
from msviper_gym.fixes._common import (
    OptionError,
    admits,
    box_is_empty,
    ensure_action,
    live_leaves,
    option_int,
    sector_sides,
)
from msviper_gym.fixes.contract import DetectionContext, Finding, Findings
from msviper_gym.layout import FeatureLayout
from msviper_gym.tree import DecisionTree

__all__ = [
    "RULES",
    "CellSupport",
    "FreezingDetector",
    "FreezingModifier",
    "cell_support",
    "rotation_actions",
    "stop_actions",
]

#: How a box decides that a grid cell moves (see the module docstring).
RULES = ("paper", "forced")


@dataclass(frozen=True)
class CellSupport:
    """The grid-cell values the box of each of some nodes admits.

    ``zero[k, lag, ring, sector]`` / ``one[...]``: whether node ``nodes[k]``'s box admits the
    value 0 / 1 in that cell; cells the layout lacks admit both. ``empty[k]``: no observation
    reaches the node (an empty box, or a cell that admits neither value).
    """

    nodes: NDArray[np.int64]
    zero: NDArray[np.bool_]
    one: NDArray[np.bool_]
    empty: NDArray[np.bool_]

    def moving(self, rule: str = "paper") -> NDArray[np.bool_]:
        """``(n_nodes, n_rings, n_sectors)``: the cells in which the box implies movement."""
        if rule == "paper":
            code = self.zero.astype(np.int8) + 2 * self.one.astype(np.int8)
            return np.any(code != code[:, :1], axis=1)
        if rule == "forced":
            return ~(np.all(self.zero, axis=1) | np.all(self.one, axis=1))
        raise OptionError(unknown_name_message("rule", rule, list(RULES)))

    def forced_occupied(self) -> NDArray[np.bool_]:
        """``(n_nodes, n_lags, n_rings, n_sectors)``: cells the box forces to 1."""
        return self.one & ~self.zero


def cell_support(
    tree: DecisionTree, layout: FeatureLayout, nodes: Sequence[int], group: str = "grid"
) -> CellSupport:
    """The :class:`CellSupport` of ``nodes``' boxes over the cells of ``group``."""
    nodes_arr = np.asarray(list(nodes), dtype=np.int64)
    grid = layout.grid_array(group)
    lower, upper = tree.boxes()
    lo, hi = lower[nodes_arr], upper[nodes_arr]
    present = grid >= 0
    safe = np.where(present, grid, 0)
    cl, ch = lo[:, safe], hi[:, safe]
    zero = admits(cl, ch, 0.0) | ~present
    one = admits(cl, ch, 1.0) | ~present
    empty = np.array([box_is_empty(lo[k], hi[k]) for k in range(len(nodes_arr))], dtype=bool)
    if len(nodes_arr):
        empty |= np.any(~zero & ~one, axis=(1, 2, 3))
    return CellSupport(nodes_arr, zero, one, empty)


def stop_actions(table: ActionTable) -> tuple[int, ...]:
    """The actions of ``table`` that neither drive nor turn (``(3,)`` for the shared table)."""
    return tuple(a for a in range(table.n) if table.is_stop(a))


def rotation_actions(table: ActionTable) -> tuple[int, int]:
    """``(a_R, a_L)``: the fastest pure right and left rotations of ``table`` (1 and 5)."""
    ang = table.fractions[:, 1]
    right = [a for a in range(table.n) if table.is_rotation(a) and ang[a] < 0]
    left = [a for a in range(table.n) if table.is_rotation(a) and ang[a] > 0]
    if not right or not left:
        raise OptionError(f"action table {table.name!r} has no pure left and right rotations")
    return (
        max(right, key=lambda a: (abs(ang[a]), -a)),
        max(left, key=lambda a: (abs(ang[a]), -a)),
    )


def _stop_set(value: Any, table: ActionTable) -> tuple[int, ...]:
    if value is None:
        return stop_actions(table)
    items = [value] if isinstance(value, (int, np.integer, str)) else list(value)
    out = tuple(option_int(a, "stop_actions", low=0) for a in items)
    if not out:
        raise OptionError("option 'stop_actions' must name at least one action")
    return out


class FreezingDetector:
    """Stop leaves whose box implies static obstacles (Algorithm 2; see the module docstring).

    Options: ``m_a`` (default 0, most moving cells tolerated), ``stop_actions`` (ids or names;
    default: the table's stop actions), ``rule`` (``"paper"`` or ``"forced"``), ``grid_group``.
    """

    name = "freezing"
    description = "stop-action leaves whose box implies static obstacles (Algorithm 2)"
    requires = ("grid",)
    needs_env = False
    target_metric = "freezing_rate"
    options: Mapping[str, Any] = {
        "m_a": 0,
        "stop_actions": None,
        "rule": "paper",
        "grid_group": "grid",
    }
    action_options = ("stop_actions",)

    def detect(self, context: DetectionContext) -> Findings:
        """Flag the freezing leaves of ``context.tree``."""
        group = str(context.option("grid_group", "grid"))
        layout = context.require_layout(group, by=f"detector {self.name!r}")
        m_a = option_int(context.option("m_a", 0), "m_a", low=0)
        rule = context.option("rule", "paper")
        if rule not in RULES:
            raise OptionError(unknown_name_message("rule", rule, list(RULES), context="(option 'rule')"))
        stops = _stop_set(context.option("stop_actions"), context.actions)
        tree = context.tree
        leaves = live_leaves(tree)
        candidates = leaves[np.isin(tree.action[leaves], stops)]
        support = cell_support(tree, layout, candidates, group)
        moving = support.moving(rule)
        n_lags, n_rings, n_sectors = layout.grid_shape(group)
        forced_all = support.forced_occupied()
        items: list[Finding] = []
        unreachable: list[int] = []
        for k, node in enumerate(candidates.tolist()):
            if support.empty[k]:
                unreachable.append(node)
                continue
            m_c = int(moving[k].sum())
            if m_c > m_a:
                continue
            cells = [[int(r), int(s)] for r, s in zip(*np.nonzero(moving[k]), strict=True)]
            forced = forced_all[k]
            items.append(
                Finding(
                    node=node,
                    reason=(
                        f"stop action {int(tree.action[node])} with {m_c} moving cell"
                        f"{'' if m_c == 1 else 's'} (m_A = {m_a})"
                    ),
                    evidence={
                        "action": int(tree.action[node]),
                        "m_c": m_c,
                        "moving_cells": cells,
                        "forced_occupied_cells_lag0": int(forced[0].sum()),
                        "depth": int(tree.node_depth[node]),
                        "n_node_samples": int(tree.n_node_samples[node]),
                    },
                )
            )
        summary = {
            "m_a": m_a,
            "rule": rule,
            "stop_actions": list(stops),
            "grid_shape": [n_lags, n_rings, n_sectors],
            "n_leaves": len(leaves),
            "n_stop_leaves": len(candidates),
            "n_flagged": len(items),
            "unreachable_stop_leaves": unreachable,
        }
        return Findings(self.name, items, summary)


def _side_scores(
    forced: NDArray[np.bool_], maybe: NDArray[np.bool_], sides: NDArray[np.int64]
) -> list[tuple[int, int]]:
    """``[(right, left), ...]``: obstacle counts per side, strongest evidence first.

    ``forced``/``maybe``: ``(n_lags, n_rings, n_sectors)`` cells forced to / admitting 1.
    """
    right, left = sides < 0, sides > 0
    return [
        (int(forced[0][:, right].sum()), int(forced[0][:, left].sum())),
        (int(forced[:, :, right].sum()), int(forced[:, :, left].sum())),
        (int(maybe[0][:, right].sum()), int(maybe[0][:, left].sum())),
    ]


class FreezingModifier:
    """Turn each flagged leaf into a pure rotation away from the obstacles (Algorithm 3).

    Options: ``right_action``, ``left_action`` (an id or name; default: the table's fastest
    pure rotations, 1 and 5), ``grid_group``.
    """

    name = "freezing"
    description = "give freezing leaves a pure rotation away from the obstacles (Algorithm 3)"
    options: Mapping[str, Any] = {"right_action": None, "left_action": None, "grid_group": "grid"}
    action_options = ("right_action", "left_action")

    def modify(
        self, tree: DecisionTree, findings: Findings, context: DetectionContext
    ) -> dict[str, Any]:
        """Set the rotation of every flagged leaf; returns per-node notes."""
        group = str(context.option("grid_group", "grid"))
        layout = context.require_layout(group, by=f"modifier {self.name!r}")
        table = context.actions
        a_r, a_l = rotation_actions(table)
        if context.option("right_action") is not None:
            a_r = option_int(context.option("right_action"), "right_action", low=0)
        if context.option("left_action") is not None:
            a_l = option_int(context.option("left_action"), "left_action", low=0)
        for a in (a_r, a_l):
            if a >= table.n:
                raise OptionError(f"action {a} is not in the {table.name!r} table ({table.n})")
        nodes = [n for n in dict.fromkeys(findings.nodes) if tree.is_leaf[n]]
        support = cell_support(tree, layout, nodes, group)
        sides = sector_sides(layout, group)
        forced = support.forced_occupied()
        notes: dict[str, Any] = {}
        for k, node in enumerate(nodes):
            scores = _side_scores(forced[k], support.one[k], sides)
            decisive = next(((r, lf) for r, lf in scores if r != lf), scores[0])
            majority_right = decisive[0] > decisive[1]
            action = a_l if majority_right else a_r
            ensure_action(tree, action, table)
            tree.set_leaf_action(node, action)
            notes[str(node)] = {
                "action": action,
                "turn": "left" if majority_right else "right",
                "obstacles_right": decisive[0],
                "obstacles_left": decisive[1],
            }
        skipped = [n for n in findings.nodes if n not in set(nodes)]
        if skipped:
            notes["skipped_not_leaves"] = skipped
        return notes
