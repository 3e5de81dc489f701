"""The observation domain a verification ranges over, and exact float32 interval arithmetic.

What a tree sees
----------------
A tree compares ``float32(x[f]) <= threshold`` (float64 thresholds, see
:mod:`msviper_gym.tree.core`), and the navigation envs emit float32 observations. So the
verifier ranges over **float32 observations**: every feature value is a float32 number, and

* a *binary* feature (a grid cell: a feature with a (lag, ring, sector) position and bounds
  ``[0, 1]``) is ``0`` or ``1``;
* an *integer* feature (the ``prev_action`` group: an action id) is an integer in its bounds;
* every other feature is *real*: any float32 value in ``[low, high]`` (the layout's bounds,
  rounded to the nearest float32, which is how a float32 ``Box`` stores them; unbounded where the
  layout gives no bound).

With float32 values every constraint the verifier meets becomes a *closed* interval of float32
values: ``x > t`` is ``x >= the next float32 above t`` (or above ``t`` itself when ``t`` is not a
float32), ``x <= t`` is ``x <= the largest float32 not above t``, and so on. A tree's leaf box
(``lower < x <= upper``) is therefore a product of closed float32 intervals, and so is its
intersection with a region; integer and binary features narrow them further to integers. The
intersection is non-empty exactly when every interval is, which is what makes the box engine
exact. Closed bounds are kept as float64 numbers, which hold every float32 exactly.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np
from numpy.typing import ArrayLike, NDArray

from msviper_gym.layout import FeatureLayout

__all__ = [
    "BINARY",
    "INTEGER",
    "REAL",
    "Domain",
    "closed_ge",
    "closed_gt",
    "closed_le",
    "closed_lt",
    "f32_down",
    "f32_up",
]

#: Feature kinds.
REAL, INTEGER, BINARY = 0, 1, 2
KIND_NAMES = ("real", "integer", "binary")

_F32 = np.float32
_INF32 = _F32(np.inf)


def _f64(values: ArrayLike) -> NDArray[np.float64]:
    return np.asarray(values, dtype=np.float64)


def f32_down(t: ArrayLike) -> NDArray[np.float64]:
    """The largest float32 ``<= t``, elementwise (``-inf`` below the float32 range)."""
    t = _f64(t)
    with np.errstate(over="ignore"):
        c = t.astype(_F32)
    c = np.where(c.astype(np.float64) > t, np.nextafter(c, -_INF32), c)
    return c.astype(np.float64)


def f32_up(t: ArrayLike) -> NDArray[np.float64]:
    """The smallest float32 ``>= t``, elementwise (``+inf`` above the float32 range)."""
    t = _f64(t)
    with np.errstate(over="ignore"):
        c = t.astype(_F32)
    c = np.where(c.astype(np.float64) < t, np.nextafter(c, _INF32), c)
    return c.astype(np.float64)


def closed_gt(t: ArrayLike) -> NDArray[np.float64]:
    """The smallest float32 ``> t`` (``-inf`` for ``t = -inf``: no bound)."""
    t = _f64(t)
    d = f32_down(t).astype(_F32)
    out = np.nextafter(d, _INF32).astype(np.float64)
    return np.where(t == -np.inf, -np.inf, out)


def closed_ge(t: ArrayLike) -> NDArray[np.float64]:
    """The smallest float32 ``>= t``."""
    return f32_up(t)


def closed_le(t: ArrayLike) -> NDArray[np.float64]:
    """The largest float32 ``<= t``."""
    return f32_down(t)


def closed_lt(t: ArrayLike) -> NDArray[np.float64]:
    """The largest float32 ``< t`` (``+inf`` for ``t = +inf``: no bound)."""
    t = _f64(t)
    u = f32_up(t).astype(_F32)
    out = np.nextafter(u, -_INF32).astype(np.float64)
    return np.where(t == np.inf, np.inf, out)


def _nearest_f32(value: float | None, default: float) -> float:
    if value is None:
        return default
    with np.errstate(over="ignore"):
        return float(np.float32(value))


@dataclass(frozen=True)
class Domain:
    """The valid observations of a layout: per feature a kind and closed float32 bounds.

    Attributes
    ----------
    layout:
        The feature layout.
    kind:
        ``(n_features,)`` of :data:`REAL`, :data:`INTEGER`, :data:`BINARY`.
    low, high:
        Closed bounds of each feature's values (float32 numbers as float64; ``∓inf`` where
        unbounded; integers for integer and binary features).
    """

    layout: FeatureLayout
    kind: NDArray[np.int64]
    low: NDArray[np.float64]
    high: NDArray[np.float64]

    @classmethod
    def of(cls, layout: FeatureLayout) -> Domain:
        """The domain of ``layout`` (see the module docstring for the kinds)."""
        n = len(layout)
        kind = np.full(n, REAL, dtype=np.int64)
        low = np.empty(n)
        high = np.empty(n)
        for i, f in enumerate(layout):
            low[i] = _nearest_f32(f.low, -np.inf)
            high[i] = _nearest_f32(f.high, np.inf)
            if f.is_cell and f.low == 0.0 and f.high == 1.0:
                kind[i] = BINARY
            elif f.group == "prev_action":
                kind[i] = INTEGER
        ints = kind != REAL
        low[ints] = np.ceil(low[ints])
        high[ints] = np.floor(high[ints])
        for a in (kind, low, high):
            a.flags.writeable = False
        return cls(layout, kind, low, high)

    @property
    def n_features(self) -> int:
        """Number of features."""
        return int(self.kind.shape[0])

    @property
    def real(self) -> NDArray[np.int64]:
        """Indices of the real (continuous) features."""
        return np.flatnonzero(self.kind == REAL)

    @property
    def cells(self) -> NDArray[np.int64]:
        """Indices of the binary (occupancy-cell) features."""
        return np.flatnonzero(self.kind == BINARY)

    def clip(self, lo: NDArray[np.float64], hi: NDArray[np.float64]) -> tuple[
        NDArray[np.float64], NDArray[np.float64]
    ]:
        """``[lo, hi]`` (closed float32 bounds, last axis = features) narrowed to the domain:
        intersected with its bounds, rounded inward to integers for integer/binary features."""
        lo = np.maximum(lo, self.low)
        hi = np.minimum(hi, self.high)
        ints = self.kind != REAL
        if ints.any():
            lo = np.where(ints, np.ceil(lo), lo)
            hi = np.where(ints, np.floor(hi), hi)
        return lo, hi

    def box_to_closed(
        self, lower: NDArray[np.float64], upper: NDArray[np.float64]
    ) -> tuple[NDArray[np.float64], NDArray[np.float64]]:
        """A tree box (``lower < float32(x) <= upper``) as closed bounds within the domain."""
        return self.clip(closed_gt(lower), closed_le(upper))

    def contains(self, x: ArrayLike) -> bool:
        """Whether ``x`` is a valid observation: float32 values, in bounds, integral where the
        kind says so."""
        x = np.asarray(x, dtype=np.float64)
        if x.shape != (self.n_features,):
            return False
        return bool(self.contains_rows(x[None, :])[0])

    def contains_rows(self, X: ArrayLike) -> NDArray[np.bool_]:
        """:meth:`contains` for each row of ``X`` (shape ``(n, n_features)``)."""
        X = np.asarray(X, dtype=np.float64)
        with np.errstate(over="ignore", invalid="ignore"):
            ok = np.all(np.isfinite(X), axis=1)
            ok &= np.all(X.astype(np.float32).astype(np.float64) == X, axis=1)
        ok &= np.all((self.low <= X) & (self.high >= X), axis=1)
        ints = self.kind != REAL
        ok &= np.all(X[:, ints] == np.round(X[:, ints]), axis=1)
        return ok

    def pick(self, lo: NDArray[np.float64], hi: NDArray[np.float64]) -> NDArray[np.float64]:
        """A value in each closed interval ``[lo, hi]`` (assumed non-empty, within the domain):
        the lower end for integer/binary features (a free cell where both are allowed), and for
        real features the float32 nearest the interval's middle (a finite value where it is
        unbounded)."""
        lo = np.asarray(lo, dtype=np.float64)
        hi = np.asarray(hi, dtype=np.float64)
        lo_f = np.where(np.isfinite(lo), lo, np.where(np.isfinite(hi), np.minimum(hi, 0.0), 0.0))
        hi_f = np.where(np.isfinite(hi), hi, np.maximum(lo_f, 0.0) + 1.0)
        lo_f = np.minimum(lo_f, hi_f)
        with np.errstate(over="ignore", invalid="ignore"):
            mid = (lo_f / 2.0 + hi_f / 2.0).astype(np.float32).astype(np.float64)
        mid = np.clip(mid, lo_f, hi_f)  # lo_f, hi_f are float32 numbers: the clip stays float32
        out = np.where(self.kind == REAL, mid, lo_f)
        return out
