"""msviper-gym-speedguard: slow down leaves that drive fast while an obstacle may be ahead.

A third-party msviper-gym plugin (registered through the entry-point groups
``msviper_gym.detectors`` and ``msviper_gym.modifiers``), written against the public API only:
:mod:`msviper_gym.plugins` for the contract, the tree's edit methods, and the feature layout.

Detector ``speedguard``
    Flags every leaf whose action drives at the table's full linear speed and whose box
    *admits* an obstacle (a current-lag grid cell whose bounds allow the value 1) in the
    ``rings`` nearest rings of the sectors ahead (those overlapping ``[-half_angle,
    +half_angle]`` around 0 rad, from the sector angles recorded in the layout; without them,
    the two middle sectors). Such a leaf never checked that the way ahead is clear before
    driving fast.

Modifier ``speedguard``
    Gives each flagged leaf the reduced-magnitude counterpart of its action
    (``ActionTable.reduced``: full speeds 1.0 become 0.4 in the same direction).
"""

from __future__ import annotations

from collections.abc import Mapping
from typing import Any

import numpy as np
from numpy.typing import NDArray

from msviper_gym.actions import ActionTable
from msviper_gym.layout import FeatureLayout
from msviper_gym.plugins import DetectionContext, Finding, Findings, PluginError
from msviper_gym.tree import DecisionTree

__all__ = ["SpeedGuardDetector", "SpeedGuardModifier", "SpeedGuardOptionError", "ahead_sectors"]
__version__ = "0.1.0"


class SpeedGuardOptionError(PluginError, ValueError):
    """A speedguard option of the wrong type or out of range."""


def ahead_sectors(layout: FeatureLayout, half_angle: float, group: str = "grid") -> list[int]:
    """The sectors of ``group`` overlapping ``(-half_angle, +half_angle)`` around straight
    ahead; the middle one or two sectors when the layout records no sector angles."""
    n_sectors = layout.grid_shape(group)[2]
    try:
        edges = layout.sector_edges(group)
    except Exception:
        edges = ()
    if len(edges) == n_sectors + 1:
        found = [s for s in range(n_sectors) if edges[s] < half_angle and edges[s + 1] > -half_angle]
        if found:
            return found
    mid = n_sectors // 2
    return [mid - 1, mid] if n_sectors % 2 == 0 else [mid]


def _options(context: DetectionContext) -> tuple[int, float, str]:
    rings = context.option("rings", 2)
    half = context.option("half_angle", 0.4)
    if isinstance(rings, bool) or not isinstance(rings, (int, np.integer)) or rings < 1:
        raise SpeedGuardOptionError(f"option 'rings' must be an integer >= 1, got {rings!r}")
    if isinstance(half, bool) or not isinstance(half, (int, float)) or not 0 < half <= np.pi:
        raise SpeedGuardOptionError(f"option 'half_angle' must be in (0, pi], got {half!r}")
    return int(rings), float(half), str(context.option("grid_group", "grid"))


def _full_speed(table: ActionTable) -> NDArray[np.bool_]:
    linear = table.fractions[:, 0]
    return linear >= linear.max()


class SpeedGuardDetector:
    """Full-speed leaves whose box admits an obstacle just ahead (see the module docstring)."""

    name = "speedguard"
    description = "full-speed leaves whose box admits an obstacle in the nearest rings ahead"
    requires = ("grid",)
    needs_env = False
    target_metric = "collision_rate"
    options: Mapping[str, Any] = {"rings": 2, "half_angle": 0.4, "grid_group": "grid"}

    def detect(self, context: DetectionContext) -> Findings:
        """Flag the leaves that may drive fast into something."""
        rings, half, group = _options(context)
        layout = context.require_layout(group, by=f"detector {self.name!r}")
        sectors = ahead_sectors(layout, half, group)
        cells = layout.indices(group=group, lag=0, ring=range(rings), sector=sectors)
        tree = context.tree
        fast = _full_speed(context.actions)
        lower, upper = tree.boxes()
        items = []
        for leaf in np.flatnonzero(tree.is_leaf).tolist():
            action = int(tree.action[leaf])
            if action >= fast.shape[0] or not fast[action]:
                continue
            lo, hi = lower[leaf], upper[leaf]
            if np.any(lo >= hi):  # no observation reaches this leaf
                continue
            may = (lo[cells] < 1.0) & (hi[cells] >= 1.0)
            if not may.any():
                continue
            must = may & ~((lo[cells] < 0.0) & (hi[cells] >= 0.0))
            items.append(
                Finding(
                    node=leaf,
                    reason=(
                        f"action {action} at full speed; {int(may.sum())} of {len(cells)} cells "
                        f"ahead may be occupied"
                    ),
                    evidence={
                        "action": action,
                        "cells_may_be_occupied": [layout[int(c)].name for c in cells[may]],
                        "cells_occupied": [layout[int(c)].name for c in cells[must]],
                    },
                )
            )
        summary = {"rings": rings, "half_angle": half, "sectors_ahead": sectors,
                   "n_flagged": len(items)}
        return Findings(self.name, items, summary)


class SpeedGuardModifier:
    """Give each flagged leaf its reduced-magnitude action."""

    name = "speedguard"
    description = "slow flagged leaves down to the reduced-magnitude action"
    options: Mapping[str, Any] = {}

    def modify(
        self, tree: DecisionTree, findings: Findings, context: DetectionContext
    ) -> dict[str, Any]:
        """Reduce the action of every flagged leaf; returns ``{leaf: [before, after]}``."""
        table = context.actions
        notes: dict[str, Any] = {}
        for leaf in dict.fromkeys(findings.nodes):
            if not tree.is_leaf[leaf]:
                continue
            before = int(tree.action[leaf])
            after = table.reduced(before) if before < table.n else before
            if after == before:
                continue
            # a standard-set tree gains the slower ids, named in the tree's own style
            table_names = tuple(tree.action_names) == tuple(table.names[: tree.n_actions])
            while tree.n_actions <= after:
                k = tree.n_actions
                tree.add_action(table.names[k] if table_names and k < table.n else str(k))
            tree.set_leaf_action(leaf, after)
            notes[str(leaf)] = [before, after]
        return notes
