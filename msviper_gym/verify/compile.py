"""Turning a parsed spec into arrays over one tree's features and actions.

:func:`compile_spec` resolves every name of a :class:`~msviper_gym.verify.spec.Spec` against a
:class:`~msviper_gym.layout.FeatureLayout` and an :class:`~msviper_gym.actions.ActionTable` and
returns one :class:`CompiledProperty` per property:

* the region as a union of *disjuncts*, each a product of closed float32 intervals
  (:mod:`msviper_gym.verify.domain`): bounds and ``occupied = "all"``/``"none"`` cells narrow
  the intervals, each ``occupied = "any"`` selection of ``k`` cells splits the region into ``k``
  disjuncts (cell ``i`` occupied) — overlapping, which is harmless for a check of the union;
* ``unchanged`` as *equality classes*: groups of cells that must hold one value;
* ``linear`` as rows ``A x (<= | < | ==) b``;
* the claim as a mask of forbidden actions, or the index of ``prev_action`` for
  ``same_as_previous``.

Regions that admit no valid observation are refused (:class:`SpecError`): a property over an
empty region would hold vacuously, which is almost always a mistake in the spec.
"""

from __future__ import annotations

import itertools
from dataclasses import dataclass, field
from typing import Any

import numpy as np
from numpy.typing import NDArray

from msviper_gym.actions import ActionTable
from msviper_gym.errors import did_you_mean
from msviper_gym.layout import FeatureLayout
from msviper_gym.verify.domain import (
    BINARY,
    Domain,
    closed_ge,
    closed_gt,
    closed_le,
    closed_lt,
)
from msviper_gym.verify.errors import SpecError
from msviper_gym.verify.spec import ACTION_SETS, Bound, Property, Spec

__all__ = [
    "MAX_DISJUNCTS",
    "CompiledProperty",
    "CompiledSpec",
    "action_set",
    "compile_property",
    "compile_spec",
    "region_contains",
    "region_mask",
]

#: Most disjuncts one property may expand to (product of its ``occupied = "any"`` selections).
MAX_DISJUNCTS = 4096


@dataclass(frozen=True)
class CompiledProperty:
    """A property over one layout and action table (see the module docstring).

    Attributes
    ----------
    prop:
        The parsed property.
    lo, hi:
        ``(n_disjuncts, n_features)`` closed float32 bounds of each disjunct, within the domain.
    constrained:
        Per disjunct, the features whose interval is narrower than the domain's.
    classes:
        Equality classes from ``unchanged``: ``(n_classes, class_size)`` feature indices.
    A, b, sense:
        Linear rows: ``sense`` is ``"<="``, ``"<"`` or ``"=="`` per row (``>=``/``>`` are
        negated into these).
    forbidden:
        ``(n_actions,)`` mask of the actions the claim forbids (all false for
        ``same_as_previous``).
    prev_feature:
        Index of ``prev_action`` for ``same_as_previous``, else ``-1``.
    any_groups:
        The ``occupied = "any"`` selections as lists of feature indices (for the LP backend, which
        encodes them as ``sum >= 1`` instead of disjuncts).
    base_lo, base_hi:
        The region's bounds before the ``"any"`` selections split it (for the LP backend).
    features:
        Every feature some disjunct constrains.
    """

    prop: Property
    lo: NDArray[np.float64]
    hi: NDArray[np.float64]
    constrained: tuple[NDArray[np.int64], ...]
    classes: NDArray[np.int64]
    A: NDArray[np.float64]
    b: NDArray[np.float64]
    sense: tuple[str, ...]
    forbidden: NDArray[np.bool_]
    prev_feature: int
    any_groups: tuple[NDArray[np.int64], ...] = ()
    base_lo: NDArray[np.float64] = field(default_factory=lambda: np.zeros(0))
    base_hi: NDArray[np.float64] = field(default_factory=lambda: np.zeros(0))
    features: NDArray[np.int64] = field(default_factory=lambda: np.zeros(0, dtype=np.int64))

    @property
    def name(self) -> str:
        """The property's name."""
        return self.prop.name

    @property
    def n_disjuncts(self) -> int:
        """Number of boxes in the region's union."""
        return int(self.lo.shape[0])

    @property
    def needs_lp(self) -> bool:
        """Whether the property has linear constraints (decided by the LP backend)."""
        return bool(self.A.shape[0])

    @property
    def claim(self) -> str:
        """``never``, ``always`` or ``same_as_previous``."""
        return self.prop.claim.kind


@dataclass(frozen=True)
class CompiledSpec:
    """Every property of a spec, compiled for one layout and action table."""

    spec: Spec
    layout: FeatureLayout
    domain: Domain
    table: ActionTable
    action_names: tuple[str, ...]
    properties: tuple[CompiledProperty, ...]

    def __len__(self) -> int:
        return len(self.properties)

    def __iter__(self) -> Any:
        return iter(self.properties)

    def get(self, name: str) -> CompiledProperty:
        """The property called ``name``."""
        for p in self.properties:
            if p.name == name:
                return p
        raise SpecError(
            f"no property named {name!r}; the spec has {list(self.spec.names)}."
            + did_you_mean(name, self.spec.names)
        )


# --------------------------------------------------------------------------- actions
def action_set(name: str, table: ActionTable, n_actions: int) -> NDArray[np.bool_]:
    """The mask over action ids ``0..n_actions-1`` of the named set (see ``ACTION_SETS``)."""
    fr = np.zeros((n_actions, 2))
    k = min(n_actions, table.n)
    fr[:k] = table.fractions[:k]
    known = np.arange(n_actions) < table.n
    lin, ang = fr[:, 0], fr[:, 1]
    top = float(table.fractions[:, 0].max())
    masks = {
        "forward": lin > 0,
        "fast": (lin > 0) & (lin == top),
        "slow": (lin > 0) & (lin < top),
        "stop": (lin == 0) & (ang == 0),
        "rotation": (lin == 0) & (ang != 0),
        "left": ang > 0,
        "right": ang < 0,
        "straight": ang == 0,
        "moving": (lin != 0) | (ang != 0),
    }
    return masks[name] & known


def _actions(prop: Property, table: ActionTable, names: tuple[str, ...], source: str | None
             ) -> NDArray[np.bool_]:
    n = len(names)
    mask = np.zeros(n, dtype=bool)
    key = prop.claim.kind
    for a in prop.claim.actions:
        if isinstance(a, int):
            if a >= n:
                raise prop.error(f"action id {a} is not an action of the tree (ids 0..{n - 1})",
                                 key, source)
            mask[a] = True
        elif a in names:
            mask[names.index(a)] = True
        elif a in ACTION_SETS:
            mask |= action_set(a, table, n)
        else:
            valid = [*ACTION_SETS, *names]
            raise prop.error(
                f"unknown action {a!r}; expected an action name {list(names)}, an id, or a set "
                f"{sorted(ACTION_SETS)}." + did_you_mean(a, valid), key, source,
            )
    if prop.claim.kind == "always":
        mask = ~mask
    return mask


# --------------------------------------------------------------------------- features
def _feature(layout: FeatureLayout, name: str, prop: Property, key: str, source: str | None
             ) -> int:
    if name in layout:
        return layout.index(name)
    raise prop.error(
        f"unknown feature {name!r}; the tree's layout has {len(layout)} features "
        f"(groups {list(layout.groups)}, e.g. {list(_examples(layout))})."
        + did_you_mean(name, layout.names), key, source,
    )


def _examples(layout: FeatureLayout) -> list[str]:
    out = [f.name for f in layout if not f.is_cell][:4]
    cells = [f.name for f in layout if f.is_cell][:1]
    return cells + out


def _select(layout: FeatureLayout, group: str, lags: Any, rings: Any, sectors: Any,
            prop: Property, key: str, source: str | None) -> NDArray[np.int64]:
    if not layout.has_group(group):
        raise prop.error(
            f"unknown group {group!r}; the tree's layout has groups {list(layout.groups)}."
            + did_you_mean(group, layout.groups), key, source,
        )
    shape = layout.grid_shape(group)
    for what, values, n in (("lags", lags, shape[0]), ("rings", rings, shape[1]),
                            ("sectors", sectors, shape[2])):
        if values is not None:
            bad = [v for v in values if v >= n]
            if bad:
                raise prop.error(
                    f"{what} {bad} are outside the {group!r} grid of the tree's layout, which "
                    f"has {what} 0..{n - 1} (grid {list(shape)} = lags, rings, sectors)",
                    key, source,
                )
    idx = layout.indices(group=group, lag=lags, ring=rings, sector=sectors)
    if idx.size == 0:
        raise prop.error(f"the selection matches no {group!r} cell", key, source)
    return idx


def _apply_bound(lo: NDArray[np.float64], hi: NDArray[np.float64], f: int, b: Bound) -> None:
    v = b.value
    if b.op in (">", ">=", "=="):
        new = closed_gt(v) if b.op == ">" else closed_ge(v)
        lo[f] = max(lo[f], float(new))
    if b.op in ("<", "<=", "=="):
        new = closed_lt(v) if b.op == "<" else closed_le(v)
        hi[f] = min(hi[f], float(new))


# --------------------------------------------------------------------------- compile
def compile_property(
    prop: Property,
    layout: FeatureLayout,
    table: ActionTable,
    action_names: tuple[str, ...],
    *,
    domain: Domain | None = None,
    source: str | None = None,
    check_empty: bool = True,
) -> CompiledProperty:
    """Compile one property (see the module docstring); raises :class:`SpecError`."""
    dom = domain or Domain.of(layout)
    n = len(layout)
    lo = dom.low.copy()
    hi = dom.high.copy()
    for b in prop.bounds:
        f = _feature(layout, b.feature, prop, f"where.{b.feature}", source)
        _apply_bound(lo, hi, f, b)
    any_groups: list[NDArray[np.int64]] = []
    for sel in prop.cells:
        idx = _select(layout, sel.group, sel.lags, sel.rings, sel.sectors, prop, "where.cells",
                      source)
        nonbinary = idx[dom.kind[idx] != BINARY]
        if nonbinary.size:
            raise prop.error(
                f"feature {layout.names[int(nonbinary[0])]!r} is not a binary grid cell "
                "(bounds [0, 1]); occupied applies to occupancy cells only", "where.cells",
                source,
            )
        if sel.occupied == "all":
            lo[idx] = np.maximum(lo[idx], 1.0)
        elif sel.occupied == "none":
            hi[idx] = np.minimum(hi[idx], 0.0)
        else:
            any_groups.append(idx)
    lo, hi = dom.clip(lo, hi)
    base_lo, base_hi = lo.copy(), hi.copy()
    n_dis = 1
    for g in any_groups:
        n_dis *= len(g)
    if n_dis > MAX_DISJUNCTS:
        raise prop.error(
            f"the occupied = \"any\" selections expand to {n_dis} boxes (at most "
            f"{MAX_DISJUNCTS}); split the property, or select fewer cells", "where.cells", source,
        )
    los, his = [], []
    for combo in itertools.product(*any_groups):
        dlo = lo.copy()
        for c in combo:
            dlo[c] = max(dlo[c], 1.0)
        los.append(dlo)
        his.append(hi.copy())
    LO = np.array(los).reshape(-1, n)
    HI = np.array(his).reshape(-1, n)
    # equality classes from `unchanged`
    classes: list[list[int]] = []
    for u in prop.unchanged:
        if not layout.has_group(u.group):
            _select(layout, u.group, None, None, None, prop, "where.unchanged", source)
        grid = layout.grid_array(u.group)
        lags = list(range(grid.shape[0])) if u.lags is None else list(u.lags)
        if len(lags) < 2:
            raise prop.error(
                f"unchanged compares lags, but the {u.group!r} grid of the tree's layout has only "
                f"{grid.shape[0]} lag", "where.unchanged", source,
            )
        sel = _select(layout, u.group, lags, u.rings, u.sectors, prop, "where.unchanged", source)
        if np.any(dom.kind[sel] != BINARY):
            raise prop.error(
                f"unchanged compares occupancy cells (bounds [0, 1]); {u.group!r} has other "
                "features", "where.unchanged", source,
            )
        rings = range(grid.shape[1]) if u.rings is None else u.rings
        sectors = range(grid.shape[2]) if u.sectors is None else u.sectors
        for r in rings:
            for s in sectors:
                members = [int(grid[lag, r, s]) for lag in lags if grid[lag, r, s] >= 0]
                if len(members) >= 2:
                    classes.append(members)
    classes = _merge_classes(classes)
    width = max((len(c) for c in classes), default=0)
    C = np.array([c + [c[0]] * (width - len(c)) for c in classes], dtype=np.int64).reshape(
        len(classes), width
    )
    # linear rows
    rows, rhs, sense = [], [], []
    for lc in prop.linear:
        row = np.zeros(n)
        for name, coef in lc.terms:
            row[_feature(layout, name, prop, "where.linear", source)] += coef
        sign = -1.0 if lc.op in (">=", ">") else 1.0
        rows.append(sign * row)
        rhs.append(sign * lc.rhs)
        sense.append({"<=": "<=", ">=": "<=", "<": "<", ">": "<", "==": "=="}[lc.op])
    A = np.array(rows).reshape(-1, n)
    b = np.array(rhs, dtype=np.float64)
    prev = -1
    if prop.claim.kind == "same_as_previous":
        if not layout.has_group("prev_action"):
            raise prop.error(
                "same_as_previous compares the action with the 'prev_action' feature, but the "
                f"tree's layout has no such group (groups {list(layout.groups)})",
                "same_as_previous", source,
            )
        prev = int(layout.indices(group="prev_action")[0])
        forbidden = np.zeros(len(action_names), dtype=bool)
    else:
        forbidden = _actions(prop, table, action_names, source)
    constrained = tuple(
        np.flatnonzero((LO[d] > dom.low) | (HI[d] < dom.high)) for d in range(LO.shape[0])
    )
    cp = CompiledProperty(
        prop=prop, lo=LO, hi=HI, constrained=constrained, classes=C, A=A, b=b,
        sense=tuple(sense), forbidden=forbidden, prev_feature=prev, any_groups=tuple(any_groups),
        base_lo=base_lo, base_hi=base_hi,
        features=np.unique(np.concatenate([*constrained, np.zeros(0, dtype=np.int64)])),
    )
    if check_empty:
        _check_nonempty(cp, dom, source)
    return cp


def _merge_classes(classes: list[list[int]]) -> list[list[int]]:
    """Union the classes that share a feature (two `unchanged` over overlapping lags)."""
    parent: dict[int, int] = {}

    def find(a: int) -> int:
        while parent.setdefault(a, a) != a:
            parent[a] = parent[parent[a]]
            a = parent[a]
        return a

    for c in classes:
        for a in c[1:]:
            parent[find(a)] = find(c[0])
    groups: dict[int, list[int]] = {}
    for c in classes:
        for a in c:
            groups.setdefault(find(a), [])
            if a not in groups[find(a)]:
                groups[find(a)].append(a)
    return [sorted(g) for g in groups.values()]


def _check_nonempty(cp: CompiledProperty, dom: Domain, source: str | None) -> None:
    """Refuse a region without a valid observation (one line naming why)."""
    prop = cp.prop
    ok = np.all(cp.lo <= cp.hi, axis=1)
    if cp.classes.size:
        ok &= np.all(cp.lo[:, cp.classes].max(axis=2) <= cp.hi[:, cp.classes].min(axis=2), axis=1)
    if not ok.any():
        bad = np.flatnonzero(cp.lo[0] > cp.hi[0])
        why = (
            f"feature {dom.layout.names[int(bad[0])]!r} would need a value in "
            f"[{cp.lo[0][bad[0]]:g}, {cp.hi[0][bad[0]]:g}], but valid values lie in "
            f"[{dom.low[bad[0]]:g}, {dom.high[bad[0]]:g}]"
            if bad.size and cp.n_disjuncts == 1
            else "its cell conditions contradict each other (or the unchanged lags)"
        )
        raise prop.error(
            f"the region is empty: {why}; the property would hold vacuously — check its bounds",
            "where", source,
        )
    if cp.needs_lp:
        from msviper_gym.verify.milp import region_is_feasible

        if not region_is_feasible(cp, dom):
            raise prop.error(
                "the region is empty: its linear constraints admit no valid observation within "
                "its bounds; the property would hold vacuously — check the constraints",
                "where.linear", source,
            )


def _layout_mismatch(spec: Spec, layout: FeatureLayout) -> str | None:
    decl = spec.layout
    grid_group = decl.get("grid_group", "grid")
    if "n_features" in decl and decl["n_features"] != len(layout):
        return f"{decl['n_features']} features, the tree has {len(layout)}"
    if "groups" in decl:
        missing = [g for g in decl["groups"] if not layout.has_group(g)]
        if missing:
            return f"groups {decl['groups']}, the tree's layout lacks {missing}"
    if "grid" in decl:
        if not layout.has_group(grid_group):
            return f"a {grid_group!r} grid {decl['grid']}, the tree's layout has no such group"
        shape = list(layout.grid_shape(grid_group))
        if shape != list(decl["grid"]):
            return f"a {grid_group!r} grid of {decl['grid']} (lags, rings, sectors), the tree's is {shape}"
    return None


def compile_spec(
    spec: Spec,
    layout: FeatureLayout | list[dict[str, Any]] | None,
    table: ActionTable,
    action_names: tuple[str, ...] | list[str],
) -> CompiledSpec:
    """Compile every property of ``spec`` for ``layout`` and the tree's ``action_names``.

    Raises
    ------
    SpecError
        The tree has no layout, the spec declares another layout (``[layout]``), or a property
        names an unknown feature/group/action, a selector outside the grid, or an empty region.
    """
    if layout is None:
        raise SpecError(
            "the tree has no feature layout, so named features mean nothing to it; save the tree "
            "with its layout (distil it through msviper, or set tree.layout)", source=spec.source,
        )
    if not isinstance(layout, FeatureLayout):
        layout = FeatureLayout.from_list(layout)
    mismatch = _layout_mismatch(spec, layout)
    if mismatch is not None:
        raise SpecError(
            f"the spec is written for another layout ({mismatch}); use a spec written for this "
            "tree's layout (the layout field of its file), or drop the spec's [layout] table",
            source=spec.source, key="layout",
        )
    dom = Domain.of(layout)
    names = tuple(action_names)
    props = tuple(
        compile_property(p, layout, table, names, domain=dom, source=spec.source)
        for p in spec.properties
    )
    return CompiledSpec(spec, layout, dom, table, names, props)


def region_mask(cp: CompiledProperty, dom: Domain, X: NDArray[Any]) -> NDArray[np.bool_]:
    """Which rows of ``X`` (observations) lie in the property's region: an exact check.

    It rechecks the parsed region itself (bounds by their float64 meaning on the float32 value,
    cells, unchanged lags, linear constraints exactly: in float64 where the rounding error
    cannot change the answer, else in rational arithmetic), not the compiled intervals, so that
    it can vouch for what the engines return.
    """
    from fractions import Fraction

    layout = dom.layout
    X = np.asarray(X, dtype=np.float64).reshape(-1, dom.n_features)
    ok = dom.contains_rows(X)
    prop = cp.prop
    cmp = {
        ">": np.greater, ">=": np.greater_equal, "<": np.less, "<=": np.less_equal,
        "==": np.equal,
    }
    for b in prop.bounds:
        ok &= cmp[b.op](X[:, layout.index(b.feature)], b.value)
    for sel in prop.cells:
        vals = X[:, layout.indices(group=sel.group, lag=sel.lags, ring=sel.rings,
                                   sector=sel.sectors)]
        if sel.occupied == "all":
            ok &= np.all(vals == 1, axis=1)
        elif sel.occupied == "none":
            ok &= np.all(vals == 0, axis=1)
        else:
            ok &= np.any(vals == 1, axis=1)
    for u in prop.unchanged:
        grid = layout.grid_array(u.group)
        lags = list(range(grid.shape[0])) if u.lags is None else list(u.lags)
        sub = grid[lags]
        if u.rings is not None:
            sub = sub[:, list(u.rings)]
        if u.sectors is not None:
            sub = sub[:, :, list(u.sectors)]
        vals = X[:, sub]  # (n, lags, rings, sectors)
        ok &= np.all(vals == vals[:, :1], axis=(1, 2, 3))
    for lc in prop.linear:
        idx = [layout.index(n) for n, _ in lc.terms]
        coef = np.array([c for _, c in lc.terms])
        prod = X[:, idx] * coef
        total = prod.sum(axis=1) - lc.rhs
        err = 4 * (len(idx) + 2) * np.finfo(float).eps * (np.abs(prod).sum(axis=1)
                                                           + abs(lc.rhs))
        sure = np.abs(total) > err
        res = cmp[lc.op](total, 0.0)
        for r in np.flatnonzero(~sure & ok):
            t = sum((Fraction(float(c)) * Fraction(float(X[r, j])) for j, c in zip(idx, coef,
                                                                                    strict=True)),
                    Fraction(0)) - Fraction(float(lc.rhs))
            res[r] = {"<=": t <= 0, "<": t < 0, ">=": t >= 0, ">": t > 0, "==": t == 0}[lc.op]
        ok &= res
    return ok


def region_contains(cp: CompiledProperty, dom: Domain, x: NDArray[Any]) -> bool:
    """Whether observation ``x`` lies in the property's region (see :func:`region_mask`)."""
    return bool(region_mask(cp, dom, np.asarray(x, dtype=np.float64)[None, :])[0])
