"""Witness pictures: a counterexample drawn as the robot would see it.

:func:`draw_witness` draws one polar occupancy grid per lag (rings outward, sectors around,
straight ahead up, left to the left — sector 0 is the rightmost), the occupied cells filled, the
cells the property's region constrains outlined, and the goal as an arrow; beside the grids, the
property, the leaf and its action, and the region's non-cell bounds.
"""

from __future__ import annotations

import math
import textwrap
from pathlib import Path
from typing import Any

import numpy as np

from msviper_gym.verify.compile import CompiledProperty, CompiledSpec
from msviper_gym.verify.engine import Violation

__all__ = ["draw_witness", "witness_filename"]


def witness_filename(v: Violation) -> str:
    """``<property>-leaf<id>.png`` with the property name made file-safe."""
    safe = "".join(c if c.isalnum() or c in "-_" else "_" for c in v.property)
    return f"{safe}-leaf{v.leaf}.png"


def _region_cells(cp: CompiledProperty, layout: Any) -> set[int]:
    out: set[int] = set()
    for sel in cp.prop.cells:
        out.update(int(i) for i in layout.indices(group=sel.group, lag=sel.lags, ring=sel.rings,
                                                  sector=sel.sectors))
    for u in cp.prop.unchanged:
        out.update(int(i) for i in layout.indices(group=u.group, lag=u.lags, ring=u.rings,
                                                  sector=u.sectors))
    return out


def draw_witness(
    v: Violation, compiled: CompiledSpec, path: str | Path, *, group: str = "grid"
) -> Path:
    """Draw witness ``v`` of a property of ``compiled`` to ``path`` (PNG); returns the path."""
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    layout = compiled.layout
    cp = compiled.get(v.property)
    grid = layout.grid_array(group)
    n_lags, n_rings, n_sectors = grid.shape
    edges = layout.sector_edges(group)
    ring_edges = layout.ring_edges(group)
    marked = _region_cells(cp, layout)
    x = v.witness.astype(np.float64)
    fig = plt.figure(figsize=(3.3 * n_lags + 3.6, 3.6))
    for lag in range(n_lags):
        ax = fig.add_subplot(1, n_lags + 1, lag + 1, projection="polar")
        ax.set_theta_zero_location("N")
        ax.set_theta_direction(1)  # counter-clockwise: positive angles (left) to the left
        for r in range(n_rings):
            for s in range(n_sectors):
                i = int(grid[lag, r, s])
                if i < 0:
                    continue
                a0, a1 = edges[s], edges[s + 1]
                occupied = x[i] >= 0.5
                ax.bar(
                    (a0 + a1) / 2, 1.0, width=a1 - a0, bottom=r, align="center",
                    color="#c0392b" if occupied else "#f4f6f7",
                    edgecolor="#1f618d" if i in marked else "#aab7b8",
                    linewidth=1.8 if i in marked else 0.4,
                )
        if lag == 0 and "goal_angle" in layout and "goal_distance" in layout:
            ang = float(x[layout.index("goal_angle")])
            ax.annotate("", xy=(ang, n_rings), xytext=(ang, 0),
                        arrowprops={"arrowstyle": "->", "color": "#27ae60", "lw": 2})
        ax.set_thetamin(math.degrees(edges[0]))
        ax.set_thetamax(math.degrees(edges[-1]))
        ax.set_ylim(0, n_rings)
        ax.set_yticks(range(n_rings + 1))
        ax.set_yticklabels([f"{e:g}" for e in ring_edges], fontsize=6)
        ax.set_xticks([])
        ax.set_title(f"lag {lag}" + (" (now)" if lag == 0 else ""), fontsize=9)
    text = fig.add_subplot(1, n_lags + 1, n_lags + 1)
    text.axis("off")
    lines = [
        f"property: {cp.name}",
        f"claim: {cp.claim} {', '.join(map(str, cp.prop.claim.actions))}".rstrip(),
        f"leaf {v.leaf}: action {v.action} ({v.action_name})",
        "",
    ]
    for f in layout:
        if not f.is_cell:
            lines.append(f"{f.name} = {x[layout.index(f.name)]:.4g}")
    if cp.prop.description:
        lines += ["", *textwrap.wrap(cp.prop.description, 44)[:6]]
    lines += ["", "red: occupied; blue outline: cells", "the property constrains"]
    text.text(0.0, 1.0, "\n".join(lines), va="top", ha="left", fontsize=7.5, family="monospace")
    fig.tight_layout()
    out = Path(path)
    fig.savefig(out, dpi=100)
    plt.close(fig)
    return out
