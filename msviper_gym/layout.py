"""Machine-readable feature layouts: what each entry of an observation vector is.

A :class:`FeatureLayout` says, for every entry of a flat observation vector, what it is: a name,
a group (``"grid"``, ``"goal"``, ``"prev_action"``, ``"imu"``, ``"elevation"``, … any string),
and for grid cells their (lag, ring, sector) and the region of space the cell covers. Detectors
ask the layout ("the cells of sector 3 at lags 0..2") instead of hard-coding indices, and the
layout is saved inside the tree file (:meth:`FeatureLayout.to_list`), so a tree can be analysed
without its env.

>>> layout = FeatureLayout.navigation()
>>> len(layout), layout.groups
(213, ('grid', 'goal', 'prev_action'))
>>> layout.grid_index(lag=1, ring=2, sector=3), layout.names[93]
(93, 'grid[l1,r2,s3]')
>>> layout.indices(group="grid", sector=3, lag=range(3), ring=0).tolist()
[3, 73, 143]

Record fields (``to_list`` writes only the fields that are set):

``name`` (str, unique), ``group`` (str)
    Always present.
``lag``, ``ring``, ``sector`` (int >= 0)
    Time lag (0 = current step) and grid position. ``(group, lag, ring, sector)`` is unique.
``r_min``, ``r_max`` (metres), ``angle_min``, ``angle_max`` (radians, robot frame, 0 ahead,
positive left)
    The region a grid cell covers: readings ``r_min <= r < r_max`` at angles
    ``angle_min <= θ < angle_max``.
``low``, ``high`` (float)
    Bounds of the feature's value, when known.

A float field that is ``None`` is unknown or unbounded; an infinite value given to
:class:`Feature` is stored as ``None`` (JSON has no infinity).
"""

from __future__ import annotations

import math
from collections.abc import Iterable, Iterator, Mapping
from dataclasses import dataclass, fields, replace
from typing import Any

import numpy as np
from numpy.typing import NDArray

from msviper_gym.errors import MsviperError, did_you_mean, unknown_name_message
from msviper_gym.sensors import GridSpec, LidarSpec

__all__ = [
    "Feature",
    "FeatureLayout",
    "FeatureLayoutError",
    "FeatureLookupError",
    "MissingFeatureGroupError",
    "get_feature_layout",
]

#: What :meth:`FeatureLayout.indices` accepts for ``lag``, ``ring`` and ``sector``.
Selector = int | Iterable[int] | None


class FeatureLayoutError(MsviperError, ValueError):
    """An invalid layout: bad record, duplicate name or cell, or a malformed serialised list."""


class FeatureLookupError(MsviperError, LookupError):
    """A feature name or grid cell that the layout does not contain."""


class MissingFeatureGroupError(FeatureLookupError):
    """A layout lacks a group of features that a detector (or query) needs."""


_INT_FIELDS = ("lag", "ring", "sector")
_FLOAT_FIELDS = ("r_min", "r_max", "angle_min", "angle_max", "low", "high")


@dataclass(frozen=True)
class Feature:
    """One entry of a flat observation vector (see the module docstring for the fields)."""

    name: str
    group: str
    lag: int | None = None
    ring: int | None = None
    sector: int | None = None
    r_min: float | None = None
    r_max: float | None = None
    angle_min: float | None = None
    angle_max: float | None = None
    low: float | None = None
    high: float | None = None

    def __post_init__(self) -> None:
        for key in ("name", "group"):
            value = getattr(self, key)
            if not isinstance(value, str) or not value:
                raise FeatureLayoutError(f"feature {key} must be a non-empty str, got {value!r}")
        for key in _INT_FIELDS:
            value = getattr(self, key)
            if value is None:
                continue
            if isinstance(value, bool) or not isinstance(value, (int, np.integer)) or value < 0:
                raise FeatureLayoutError(
                    f"feature {self.name!r}: {key} must be an int >= 0 or None, got {value!r}"
                )
            object.__setattr__(self, key, int(value))
        for key in _FLOAT_FIELDS:
            value = getattr(self, key)
            if value is None:
                continue
            if isinstance(value, bool) or not isinstance(value, (int, float, np.number)):
                raise FeatureLayoutError(
                    f"feature {self.name!r}: {key} must be a number or None, got {value!r}"
                )
            if math.isnan(float(value)):
                raise FeatureLayoutError(f"feature {self.name!r}: {key} must not be NaN")
            # An infinite bound is no bound: stored as None, so that JSON round-trips.
            object.__setattr__(self, key, None if math.isinf(float(value)) else float(value))
        for lo, hi in (("r_min", "r_max"), ("angle_min", "angle_max"), ("low", "high")):
            a, b = getattr(self, lo), getattr(self, hi)
            if a is not None and b is not None and a > b:
                raise FeatureLayoutError(
                    f"feature {self.name!r}: {lo}={a} must not exceed {hi}={b}"
                )

    @property
    def is_cell(self) -> bool:
        """True when the feature has a (lag, ring, sector) position."""
        return self.lag is not None and self.ring is not None and self.sector is not None

    def to_dict(self) -> dict[str, Any]:
        """The record as a JSON-ready dict, without the fields that are ``None``."""
        return {
            f.name: getattr(self, f.name) for f in fields(self) if getattr(self, f.name) is not None
        }


_FIELD_NAMES = tuple(f.name for f in fields(Feature))


def _cell_name(group: str, lag: int, ring: int, sector: int) -> str:
    return f"{group}[l{lag},r{ring},s{sector}]"


def _as_set(value: Selector, what: str) -> set[int] | None:
    if value is None:
        return None
    if isinstance(value, (int, np.integer)) and not isinstance(value, bool):
        return {int(value)}
    if isinstance(value, (str, bytes, bool)):
        raise TypeError(f"{what} must be an int, an iterable of ints or None, got {value!r}")
    try:
        items = set()
        for v in value:  # type: ignore[union-attr]
            if isinstance(v, bool) or not isinstance(v, (int, np.integer)):
                raise TypeError
            items.add(int(v))
    except TypeError:
        raise TypeError(
            f"{what} must be an int, an iterable of ints or None, got {value!r}"
        ) from None
    return items


class FeatureLayout:
    """The features of a flat observation vector, in order.

    Parameters
    ----------
    features:
        :class:`Feature` records or dicts with the same fields (as :meth:`to_list` writes).

    Raises
    ------
    FeatureLayoutError
        On an invalid record, a duplicate name, or a duplicate ``(group, lag, ring, sector)``.
    """

    def __init__(self, features: Iterable[Feature | Mapping[str, Any]] = ()) -> None:
        records: list[Feature] = []
        for i, f in enumerate(features):
            if isinstance(f, Feature):
                records.append(f)
            elif isinstance(f, Mapping):
                records.append(_feature_from_mapping(f, i))
            else:
                raise FeatureLayoutError(
                    f"layout entry {i} must be a Feature or a dict, got {type(f).__name__}"
                )
        self._features = tuple(records)
        self._by_name: dict[str, int] = {}
        self._cells: dict[tuple[str, int, int, int], int] = {}
        for i, f in enumerate(self._features):
            if f.name in self._by_name:
                raise FeatureLayoutError(
                    f"duplicate feature name {f.name!r} at indices {self._by_name[f.name]} and {i}"
                )
            self._by_name[f.name] = i
            if f.is_cell:
                key = (f.group, f.lag, f.ring, f.sector)
                if key in self._cells:
                    raise FeatureLayoutError(
                        f"duplicate cell (group={f.group!r}, lag={f.lag}, ring={f.ring}, "
                        f"sector={f.sector}) at indices {self._cells[key]} and {i}"
                    )
                self._cells[key] = i  # type: ignore[index]
        self._groups = tuple(dict.fromkeys(f.group for f in self._features))
        group_code = {g: k for k, g in enumerate(self._groups)}
        self._group_arr = np.array([group_code[f.group] for f in self._features], dtype=np.int64)
        self._int_arr = {
            key: np.array(
                [-1 if getattr(f, key) is None else getattr(f, key) for f in self._features],
                dtype=np.int64,
            )
            for key in _INT_FIELDS
        }

    # ------------------------------------------------------------------ constructors
    @classmethod
    def grid(
        cls,
        grid_spec: GridSpec | None = None,
        lidar_spec: LidarSpec | None = None,
        history: int = 1,
        *,
        group: str = "grid",
    ) -> FeatureLayout:
        """Layout of ``history`` stacked occupancy grids: lag 0 first, each grid ring-major.

        ``grid_spec`` may be any object with ``ring_edges``, ``n_sectors`` and (optionally)
        ``near``; a ``near="clamp"`` grid's ring 0 is recorded as covering ``[0, edges[1])``.
        """
        if grid_spec is None:
            grid_spec = GridSpec()
        lidar_spec = LidarSpec() if lidar_spec is None else lidar_spec
        if isinstance(history, bool) or not isinstance(history, (int, np.integer)) or history < 1:
            raise FeatureLayoutError(f"history must be an int >= 1, got {history!r}")
        edges = [float(e) for e in grid_spec.ring_edges]
        n_sectors = int(grid_spec.n_sectors)
        if getattr(grid_spec, "near", "clamp") == "clamp":
            edges[0] = 0.0
        lo, hi = lidar_spec.fov
        angles = [lo + (hi - lo) * s / n_sectors for s in range(n_sectors + 1)]
        return cls(
            Feature(
                name=_cell_name(group, lag, ring, sector),
                group=group,
                lag=lag,
                ring=ring,
                sector=sector,
                r_min=edges[ring],
                r_max=edges[ring + 1],
                angle_min=angles[sector],
                angle_max=angles[sector + 1],
                low=0.0,
                high=1.0,
            )
            for lag in range(int(history))
            for ring in range(len(edges) - 1)
            for sector in range(n_sectors)
        )

    @classmethod
    def from_names(
        cls,
        names: Iterable[str],
        group: str,
        *,
        low: float | None = None,
        high: float | None = None,
    ) -> FeatureLayout:
        """A layout of plain features of one group (e.g. a third-party env's IMU readings)."""
        return cls(Feature(name=n, group=group, low=low, high=high) for n in names)

    @classmethod
    def navigation(
        cls,
        grid_spec: GridSpec | None = None,
        history: int = 3,
        lidar_spec: LidarSpec | None = None,
        *,
        goal_distance_high: float | None = None,
        prev_action_bounds: tuple[float, float] | None = None,
    ) -> FeatureLayout:
        """The paper's navigation layout: grid lags 0..history-1, goal (d, θ), previous action.

        With the defaults this is the 213-feature layout: ``grid[l{lag},r{ring},s{sector}]`` at
        index ``lag * 70 + ring * 10 + sector``, then ``goal_distance`` (210), ``goal_angle``
        (211) and ``prev_action`` (212).

        Parameters
        ----------
        grid_spec, history, lidar_spec:
            As for :meth:`grid`.
        goal_distance_high:
            Upper bound of the goal distance, when known.
        prev_action_bounds:
            ``(first, last)`` action id, when known.
        """
        return cls.concat(
            cls.grid(grid_spec, lidar_spec, history),
            cls.goal(distance_high=goal_distance_high),
            cls.prev_action(bounds=prev_action_bounds),
        )

    @classmethod
    def goal(cls, *, distance_high: float | None = None) -> FeatureLayout:
        """``goal_distance`` (metres, >= 0) and ``goal_angle`` (radians in [-π, π], + = left)."""
        return cls(
            [
                Feature("goal_distance", "goal", low=0.0, high=distance_high),
                Feature("goal_angle", "goal", low=-math.pi, high=math.pi),
            ]
        )

    @classmethod
    def prev_action(cls, *, bounds: tuple[float, float] | None = None) -> FeatureLayout:
        """``prev_action``: the id of the previous action, ``bounds = (first, last)`` id."""
        lo, hi = (None, None) if bounds is None else bounds
        return cls([Feature("prev_action", "prev_action", low=lo, high=hi)])

    @classmethod
    def concat(cls, *layouts: FeatureLayout) -> FeatureLayout:
        """The layout of the concatenated vectors (names must stay unique)."""
        return cls(f for layout in layouts for f in layout)

    def stacked(self, history: int) -> FeatureLayout:
        """The layout of ``history`` copies of this vector, lag 0 first (a frame stack).

        Every feature must be at lag 0 (or have no lag). Cells are renamed for their lag
        (``grid[l1,r0,s0]``); other features get a ``[l{lag}]`` suffix from lag 1 on.
        """
        if isinstance(history, bool) or not isinstance(history, (int, np.integer)) or history < 1:
            raise FeatureLayoutError(f"history must be an int >= 1, got {history!r}")
        lagged = [f for f in self._features if f.lag not in (None, 0)]
        if lagged:
            raise FeatureLayoutError(
                f"cannot stack a layout that already has lags: {lagged[0].name!r} is at lag "
                f"{lagged[0].lag}"
            )
        out: list[Feature] = []
        for lag in range(int(history)):
            for f in self._features:
                if lag == 0:
                    name = f.name
                elif f.is_cell:
                    name = _cell_name(f.group, lag, f.ring, f.sector)  # type: ignore[arg-type]
                else:
                    name = f"{f.name}[l{lag}]"
                out.append(replace(f, name=name, lag=lag))
        return FeatureLayout(out)

    def __add__(self, other: object) -> FeatureLayout:
        if not isinstance(other, FeatureLayout):
            return NotImplemented
        return FeatureLayout.concat(self, other)

    # ------------------------------------------------------------------ serialisation
    def to_list(self) -> list[dict[str, Any]]:
        """The layout as a JSON-ready list of dicts (what a tree file stores as ``layout``)."""
        return [f.to_dict() for f in self._features]

    @classmethod
    def from_list(cls, data: Any) -> FeatureLayout:
        """Rebuild a layout from :meth:`to_list` output, validating every record."""
        if not isinstance(data, (list, tuple)):
            raise FeatureLayoutError(
                f"a serialised layout must be a list of dicts, got {type(data).__name__}"
            )
        for i, entry in enumerate(data):
            if not isinstance(entry, Mapping):
                raise FeatureLayoutError(
                    f"layout entry {i} must be a dict, got {type(entry).__name__}: {entry!r}"
                )
        return cls(data)

    # ------------------------------------------------------------------ sequence protocol
    def __len__(self) -> int:
        return len(self._features)

    def __getitem__(self, index: int) -> Feature:
        return self._features[index]

    def __contains__(self, name: object) -> bool:
        """``"goal_angle" in layout``: whether a feature of that name exists."""
        return isinstance(name, str) and name in self._by_name

    def __iter__(self) -> Iterator[Feature]:
        return iter(self._features)

    def __eq__(self, other: object) -> bool:
        if not isinstance(other, FeatureLayout):
            return NotImplemented
        return self._features == other._features

    def __hash__(self) -> int:
        return hash(self._features)

    def __repr__(self) -> str:
        counts = ", ".join(
            f"{g} {int(np.count_nonzero(self._group_arr == k))}" for k, g in enumerate(self._groups)
        )
        return f"FeatureLayout({len(self)} features: {counts or 'none'})"

    # ------------------------------------------------------------------ queries
    @property
    def features(self) -> tuple[Feature, ...]:
        """All records, in vector order."""
        return self._features

    @property
    def names(self) -> tuple[str, ...]:
        """Feature names, in vector order (usable as a tree's ``feature_names``)."""
        return tuple(f.name for f in self._features)

    @property
    def groups(self) -> tuple[str, ...]:
        """The distinct groups, in order of first appearance."""
        return self._groups

    def has_group(self, name: str) -> bool:
        """True when at least one feature belongs to group ``name``."""
        return name in self._groups

    def require(self, groups: str | Iterable[str], *, by: str | None = None) -> None:
        """Raise :class:`MissingFeatureGroupError` unless every group in ``groups`` is present.

        ``by`` names who needs them (e.g. a detector), for the message.
        """
        wanted = [groups] if isinstance(groups, str) else list(groups)
        missing = [g for g in wanted if g not in self._groups]
        if missing:
            who = f"{by} needs" if by else "required"
            hint = did_you_mean(missing[0], self._groups)
            raise MissingFeatureGroupError(
                f"feature layout has no group {', '.join(map(repr, missing))} ({who} "
                f"{wanted}); it has {list(self._groups)}.{hint}"
            )

    def index(self, name: str) -> int:
        """Position of the feature called ``name``."""
        try:
            return self._by_name[name]
        except KeyError:
            raise FeatureLookupError(
                f"no feature named {name!r} in the layout ({len(self)} features)."
                + did_you_mean(name, self._by_name)
            ) from None

    def indices(
        self,
        group: str | Iterable[str] | None = None,
        lag: Selector = None,
        ring: Selector = None,
        sector: Selector = None,
    ) -> NDArray[np.int64]:
        """Positions of the features matching every given filter, ascending.

        Each filter is an int, an iterable of ints (a ``range``, a list …) or ``None`` (no
        filter). Filtering on ``lag``/``ring``/``sector`` keeps only features that have that
        field. A ``group`` the layout lacks raises :class:`MissingFeatureGroupError` (a typo
        should not look like "no features"); values of ``lag``/``ring``/``sector`` the layout
        lacks simply match nothing.
        """
        mask = np.ones(len(self), dtype=bool)
        if group is not None:
            wanted = [group] if isinstance(group, str) else list(group)
            self.require(wanted)
            codes = [self._groups.index(g) for g in wanted]
            mask &= np.isin(self._group_arr, codes)
        for key, value in (("lag", lag), ("ring", ring), ("sector", sector)):
            chosen = _as_set(value, key)
            if chosen is not None:
                mask &= np.isin(self._int_arr[key], sorted(chosen))
        return np.flatnonzero(mask).astype(np.int64)

    def grid_index(self, lag: int, ring: int, sector: int, *, group: str = "grid") -> int:
        """Position of the cell (``lag``, ``ring``, ``sector``) of ``group``."""
        key = (group, int(lag), int(ring), int(sector))
        if key in self._cells:
            return self._cells[key]
        self.require(group)
        shape = self.grid_shape(group)
        raise FeatureLookupError(
            f"no {group!r} cell (lag={lag}, ring={ring}, sector={sector}); the layout has lags "
            f"0..{shape[0] - 1}, rings 0..{shape[1] - 1}, sectors 0..{shape[2] - 1}"
        )

    def grid_shape(self, group: str = "grid") -> tuple[int, int, int]:
        """``(n_lags, n_rings, n_sectors)`` of the cells of ``group`` (max index + 1 each)."""
        self.require(group)
        cells = [f for f in self._features if f.group == group and f.is_cell]
        if not cells:
            return (0, 0, 0)
        return (
            max(f.lag for f in cells) + 1,  # type: ignore[operator]
            max(f.ring for f in cells) + 1,  # type: ignore[operator]
            max(f.sector for f in cells) + 1,  # type: ignore[operator]
        )

    def grid_array(self, group: str = "grid") -> NDArray[np.int64]:
        """Positions of the cells of ``group`` as an ``(n_lags, n_rings, n_sectors)`` array.

        ``-1`` marks a cell the layout does not have. ``x[layout.grid_array()]`` (for a complete
        grid) turns a flat observation into its ``(lag, ring, sector)`` cube.
        """
        out = np.full(self.grid_shape(group), -1, dtype=np.int64)
        for (g, lag, ring, sector), i in self._cells.items():
            if g == group:
                out[lag, ring, sector] = i
        return out

    def ring_edges(self, group: str = "grid") -> tuple[float, ...]:
        """The ring boundaries (metres) recorded on the cells of ``group``: ``n_rings + 1``."""
        return self._edges(group, "ring", "r_min", "r_max")

    def sector_edges(self, group: str = "grid") -> tuple[float, ...]:
        """The sector boundary angles (radians) recorded on the cells of ``group``."""
        return self._edges(group, "sector", "angle_min", "angle_max")

    def bounds(self) -> tuple[NDArray[np.float64], NDArray[np.float64]]:
        """``(low, high)`` arrays of the value bounds, ``∓inf`` where unknown."""
        low = np.array([-np.inf if f.low is None else f.low for f in self._features])
        high = np.array([np.inf if f.high is None else f.high for f in self._features])
        return low, high

    def _edges(self, group: str, axis: str, lo: str, hi: str) -> tuple[float, ...]:
        self.require(group)
        spans: dict[int, tuple[float, float]] = {}
        for f in self._features:
            if f.group != group or getattr(f, axis) is None:
                continue
            a, b = getattr(f, lo), getattr(f, hi)
            if a is None or b is None:
                raise FeatureLayoutError(
                    f"feature {f.name!r} has no {lo}/{hi}, so the {axis} edges are unknown"
                )
            k = getattr(f, axis)
            if spans.setdefault(k, (a, b)) != (a, b):
                raise FeatureLayoutError(
                    f"{group!r} cells of {axis} {k} disagree on their extent: "
                    f"{spans[k]} vs {(a, b)} at {f.name!r}"
                )
        if not spans:
            return ()
        n = max(spans) + 1
        if sorted(spans) != list(range(n)):
            raise FeatureLayoutError(f"{group!r} cells do not cover {axis}s 0..{n - 1}")
        edges = [spans[0][0]]
        for k in range(n):
            if k > 0 and spans[k][0] != spans[k - 1][1]:
                raise FeatureLayoutError(
                    f"{group!r} {axis}s {k - 1} and {k} are not adjacent: "
                    f"{spans[k - 1]} then {spans[k]}"
                )
            edges.append(spans[k][1])
        return tuple(edges)


def _feature_from_mapping(entry: Mapping[str, Any], i: int) -> Feature:
    unknown = [k for k in entry if k not in _FIELD_NAMES]
    if unknown:
        raise FeatureLayoutError(
            unknown_name_message("field", unknown[0], _FIELD_NAMES, where=f"layout entry {i}", expected="some of")
        )
    missing = [k for k in ("name", "group") if k not in entry]
    if missing:
        raise FeatureLayoutError(f"layout entry {i} lacks {missing}: {dict(entry)!r}")
    try:
        return Feature(**entry)
    except FeatureLayoutError as exc:
        raise FeatureLayoutError(f"layout entry {i}: {exc}") from None


def get_feature_layout(env: Any) -> FeatureLayout | None:
    """The :class:`FeatureLayout` of ``env``'s observations, or ``None`` when none is known.

    Walks the wrapper chain from the outside in (``env.env`` …, and into the first sub-env of a
    ``SyncVectorEnv``) and returns the first ``feature_layout`` attribute it finds, provided it
    still describes the outer observations: the outer (single) observation space must be a 1-D
    Box with one entry per feature. A wrapper further out that reshaped the observation makes the
    layout stale, and the answer is ``None``.
    """
    space = getattr(env, "single_observation_space", None)
    if space is None:
        space = getattr(env, "observation_space", None)
    seen: set[int] = set()
    current = env
    while current is not None and id(current) not in seen:
        seen.add(id(current))
        layout = getattr(current, "feature_layout", None)
        if isinstance(layout, FeatureLayout):
            shape = getattr(space, "shape", None)
            if shape is not None and len(shape) == 1 and shape[0] == len(layout):
                return layout
            return None
        inner = getattr(current, "env", None)
        if inner is None:
            subs = getattr(current, "envs", None)
            inner = subs[0] if isinstance(subs, (list, tuple)) and subs else None
        current = inner
    return None
