"""Random small trees and properties for the verifier's tests, and a brute-force oracle.

The layout is tiny on purpose: 2 lags × 2 rings × 2 sectors of cells (256 grids), goal distance
and angle, prev_action 0..5, so that every grid and every previous action can be enumerated,
and the real features sampled at every breakpoint (thresholds and region bounds, and the float32
numbers either side) — which, for box regions, reaches every leaf part the engine reasons about.
"""

from __future__ import annotations

import itertools
from types import SimpleNamespace

import numpy as np

from msviper_gym.actions import EXPANDED_ACTIONS
from msviper_gym.layout import FeatureLayout
from msviper_gym.tree import DecisionTree
from msviper_gym.verify.compile import CompiledProperty, region_mask
from msviper_gym.verify.domain import Domain

N_ACTIONS = 6


def small_layout() -> FeatureLayout:
    spec = SimpleNamespace(ring_edges=(0.1, 0.5, 1.0), n_sectors=2, near="clamp")
    return FeatureLayout.concat(
        FeatureLayout.grid(spec, history=2),
        FeatureLayout.goal(distance_high=5.0),
        FeatureLayout.prev_action(bounds=(0, N_ACTIONS - 1)),
    )


#: Values thresholds and region bounds are drawn from (edge cases: equal to each other).
REAL_POINTS = {"goal_distance": (0.3, 1.0, 1.5, 2.0, 0.1), "goal_angle": (-1.0, 0.0, 0.5, 1.2)}


def random_tree(seed: int, n_splits: int = 10) -> DecisionTree:
    """A random tree over :func:`small_layout` (thresholds at cells' 0.5, prev_action k + 0.5
    or k, and reals from :data:`REAL_POINTS` or uniform)."""
    layout = small_layout()
    rng = np.random.default_rng(seed)
    n = len(layout)
    rows = [[-1, 0.0, -1, -1, int(rng.integers(N_ACTIONS))]]
    leaves = [0]
    for _ in range(n_splits):
        i = leaves.pop(int(rng.integers(len(leaves))))
        f = int(rng.integers(n))
        name = layout.names[f]
        if name in REAL_POINTS:
            t = float(rng.choice(REAL_POINTS[name])) if rng.random() < 0.6 else float(
                rng.uniform(-1.5, 3.0))
        elif name == "prev_action":
            t = float(rng.integers(0, N_ACTIONS)) + (0.5 if rng.random() < 0.7 else 0.0)
        else:
            t = 0.5 if rng.random() < 0.9 else float(rng.choice([0.0, 1.0, -0.3]))
        a, b = len(rows), len(rows) + 1
        rows[i][:4] = [f, t, a, b]
        rows.append([-1, 0.0, -1, -1, int(rng.integers(N_ACTIONS))])
        rows.append([-1, 0.0, -1, -1, int(rng.integers(N_ACTIONS))])
        leaves += [a, b]
    arr = np.array(rows, dtype=np.float64)
    return DecisionTree(
        feature=arr[:, 0].astype(np.int64), threshold=arr[:, 1], left=arr[:, 2].astype(np.int64),
        right=arr[:, 3].astype(np.int64), action=arr[:, 4].astype(np.int64), n_features=n,
        feature_names=layout.names, action_names=EXPANDED_ACTIONS.names, layout=layout.to_list(),
    )


def _ints(rng: np.random.Generator, n: int, k: int) -> list[int]:
    return sorted(set(int(v) for v in rng.integers(0, n, size=k)))


def random_property(seed: int, *, linear: bool = False, name: str = "p") -> str:
    """A random ``[[property]]`` block (TOML) over :func:`small_layout`."""
    rng = np.random.default_rng(seed)
    lines = ["[[property]]", f'name = "{name}"']
    kind = rng.choice(["never", "always", "same"], p=[0.5, 0.3, 0.2])
    if kind == "same":
        lines.append("same_as_previous = true")
    else:
        acts = _ints(rng, N_ACTIONS, int(rng.integers(1, 4)))
        if rng.random() < 0.3:
            lines.append(f'{kind} = ["{rng.choice(["forward", "stop", "rotation", "left"])}"]')
        else:
            lines.append(f"{kind} = {acts}")
    lines.append("[property.where]")
    for feat, pts in REAL_POINTS.items():
        if rng.random() < 0.5:
            op = rng.choice([">", ">=", "<", "<="])
            v = float(rng.choice(pts)) if rng.random() < 0.7 else round(float(rng.uniform(-1, 3)), 3)
            lines.append(f'{feat} = "{op} {v!r}"')
    if rng.random() < 0.3:
        op = rng.choice(["<=", ">=", "=="])
        lines.append(f'prev_action = "{op} {int(rng.integers(0, N_ACTIONS))}"')
    for _ in range(int(rng.integers(0, 3))):
        occ = rng.choice(["all", "none", "any"])
        parts = [f'occupied = "{occ}"']
        for key, n in (("lags", 2), ("rings", 2), ("sectors", 2)):
            if rng.random() < 0.6:
                parts.append(f"{key} = {_ints(rng, n, 2)}")
        lines.append("cells = { " + ", ".join(parts) + " }")
    if rng.random() < 0.3:
        lines.append("unchanged = { lags = [0, 1] }")
    if linear:
        c = round(float(rng.uniform(-1.0, 1.0)), 2)
        r = round(float(rng.uniform(-0.5, 2.5)), 2)
        op = rng.choice(["<=", ">=", "<", ">"])
        lines.append(f'linear = ["goal_distance + {c!r}*goal_angle {op} {r!r}"]')
    return "\n".join(lines) + "\n"


def spec_text(*blocks: str) -> str:
    return "version = 1\n\n" + "\n".join(blocks)


def _around(values: list[float]) -> list[float]:
    out: set[float] = set()
    for v in values:
        f = np.float32(v)
        for w in (np.nextafter(f, np.float32(-np.inf)), f, np.nextafter(f, np.float32(np.inf))):
            out.add(float(w))
    return sorted(out)


def brute_force_states(tree: DecisionTree, cp: CompiledProperty) -> np.ndarray:
    """Every grid × prev_action × real values at each breakpoint (±1 float32 ulp), float32."""
    layout = small_layout()
    dom = Domain.of(layout)
    cells = dom.cells
    prev = layout.index("prev_action")
    reals = {}
    for name in REAL_POINTS:
        f = layout.index(name)
        thr = [float(t) for t, g in zip(tree.threshold, tree.feature, strict=True) if g == f]
        bounds = [b.value for b in cp.prop.bounds if b.feature == name]
        vals = _around([*thr, *bounds, float(dom.low[f]), float(dom.high[f]), 0.77, -0.4])
        reals[f] = [v for v in vals if dom.low[f] <= v <= dom.high[f]]
    grids = np.array(list(itertools.product([0.0, 1.0], repeat=len(cells))), dtype=np.float32)
    (fd, vd), (fa, va) = reals.items()
    combos = np.array(list(itertools.product(vd, va, range(N_ACTIONS))), dtype=np.float32)
    X = np.zeros((grids.shape[0] * combos.shape[0], len(layout)), dtype=np.float32)
    X[:, cells] = np.repeat(grids, combos.shape[0], axis=0)
    X[:, fd] = np.tile(combos[:, 0], grids.shape[0])
    X[:, fa] = np.tile(combos[:, 1], grids.shape[0])
    X[:, prev] = np.tile(combos[:, 2], grids.shape[0])
    return X


def brute_force_violating(tree: DecisionTree, cp: CompiledProperty, X: np.ndarray) -> set[int]:
    """Leaves some state of ``X`` in the region reaches with an action the claim forbids."""
    dom = Domain.of(small_layout())
    inside = region_mask(cp, dom, X.astype(np.float64))
    Xi = X[inside]
    if not len(Xi):
        return set()
    leaves = tree.apply(Xi)
    acts = np.asarray(tree.action)[leaves]
    if cp.prev_feature >= 0:
        bad = Xi[:, cp.prev_feature].astype(np.int64) != acts
    else:
        bad = cp.forbidden[acts]
    return set(int(v) for v in leaves[bad])
