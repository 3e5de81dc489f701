"""Every episode-seed range of the project, in one place, checked not to overlap.

An episode is reset with one integer seed. Which integers a part of the project may use is
decided here, so that no test episode is ever one a tree was trained or selected on:

==================== ================================ =========================================
range                seeds                            used by
==================== ================================ =========================================
``TRAINING``         ``[0, 2**30 + 2**26)``           the distiller's training trajectories:
                                                      each iteration's M episodes start at a
                                                      derived seed below ``TRAIN_SPAN`` (+ M)
``TABLE2_DETECTION`` ``[2**30 + 2**26, 2**30 + 2**28)`` Table II's detection episodes (option
                                                      choice): ``+ TABLE2_STRIDE * s + k``
``TABLE2_HELDOUT``   ``[2**30 + 2**28, 2**30 + 2**29)`` Table II's held-out episodes
``TEST``             ``[3 * 2**29, 2**31)``           held-out test episodes of the demo and of
                                                      Table I: ``+ TEST_STRIDE * s + k``; the
                                                      demo's fix episodes use the upper half of
                                                      the same block (``+ FIX_OFFSET``)
``SELECTION``        ``[2**31, 2**31 + 2**30)``       the distiller's selection trials (n_cv):
                                                      from a derived base in
                                                      ``[EVAL_BASE, EVAL_BASE + EVAL_SPAN)``
==================== ================================ =========================================

``s`` is a distillation seed and ``k`` the episode's index. The ranges are checked disjoint when
this module is imported; the functions below refuse a seed or an episode count that would leave
its range. :func:`derive_seed` is how the distiller derives its streams from one seed.
"""

from __future__ import annotations

import itertools
from collections.abc import Iterable, Mapping
from dataclasses import dataclass
from typing import Any

import numpy as np

from msviper_gym.errors import MsviperError

__all__ = [
    "EVAL_BASE",
    "EVAL_SPAN",
    "FIX_OFFSET",
    "RANGES",
    "SELECTION",
    "TABLE2_DETECTION",
    "TABLE2_HELDOUT",
    "TABLE2_STRIDE",
    "TEST",
    "TEST_STRIDE",
    "TRAINING",
    "TRAIN_SPAN",
    "SeedRange",
    "SeedRangeError",
    "derive_seed",
    "detection_seeds",
    "distiller_seeds",
    "fix_seeds",
    "heldout_seeds",
    "test_seeds",
    "used_seeds",
]


class SeedRangeError(MsviperError, ValueError):
    """A seed or an episode count that would leave its seed range."""


@dataclass(frozen=True)
class SeedRange:
    """The half-open seed interval ``[start, stop)`` reserved for one use (``name``).

    ``stride`` is the width of the block each distillation seed gets (0: the range is not cut
    into blocks)."""

    name: str
    start: int
    stop: int
    stride: int = 0

    def __contains__(self, seed: object) -> bool:
        return isinstance(seed, int) and self.start <= seed < self.stop

    @property
    def max_seed(self) -> int:
        """The largest distillation seed whose block lies inside the range."""
        if not self.stride:
            raise SeedRangeError(f"the {self.name} seed range has no per-seed blocks")
        return (self.stop - self.start) // self.stride - 1

    def block(self, seed: int, n: int, *, offset: int = 0) -> range:
        """Seeds ``offset .. offset + n - 1`` of distillation seed ``seed``'s block."""
        if isinstance(seed, bool) or not isinstance(seed, int | np.integer) or seed < 0:
            raise SeedRangeError(f"a seed must be an integer >= 0, got {seed!r}")
        if offset + n > self.stride:
            raise SeedRangeError(
                f"at most {self.stride - offset} {self.name} episodes per seed, got {n}"
            )
        start = self.start + self.stride * int(seed) + offset
        if start + n > self.stop:
            raise SeedRangeError(
                f"seed {seed} is too large: its {self.name} seeds would reach {self.stop} "
                f"(the largest seed is {self.max_seed})"
            )
        return range(start, start + int(n))


#: Training trajectories of the distiller start below this (and run M seeds on from there).
TRAIN_SPAN = 2**30
#: Selection trials of the distiller start at ``EVAL_BASE + (a derived number < EVAL_SPAN)``.
EVAL_BASE = 2**31
EVAL_SPAN = 2**29
#: Width of one distillation seed's block of test seeds (demo, Table I).
TEST_STRIDE = 1000
#: The demo's fix episodes start this far into the seed's test block.
FIX_OFFSET = 500
#: Width of one distillation seed's block of Table II detection and held-out seeds.
TABLE2_STRIDE = 10_000

# M (trajectories per iteration) is far below 2**26, the slack above TRAIN_SPAN
TRAINING = SeedRange("training", 0, TRAIN_SPAN + 2**26)
TABLE2_DETECTION = SeedRange("detection", 2**30 + 2**26, 2**30 + 2**28, TABLE2_STRIDE)
TABLE2_HELDOUT = SeedRange("held-out", 2**30 + 2**28, 2**30 + 2**29, TABLE2_STRIDE)
TEST = SeedRange("test", 3 * 2**29, 2**31, TEST_STRIDE)
# selection trials: the derived base (< EVAL_SPAN) plus at most n_cv x candidates trials
SELECTION = SeedRange("selection", EVAL_BASE, EVAL_BASE + 2**30)

#: Every range, in seed order.
RANGES: tuple[SeedRange, ...] = (TRAINING, TABLE2_DETECTION, TABLE2_HELDOUT, TEST, SELECTION)


def _check_disjoint(ranges: Iterable[SeedRange]) -> None:
    ordered = sorted(ranges, key=lambda r: r.start)
    for a, b in itertools.pairwise(ordered):
        if a.stop > b.start:
            raise AssertionError(f"seed ranges {a.name} and {b.name} overlap")
    if ordered[-1].stop > 2**32:
        raise AssertionError(f"seed range {ordered[-1].name} exceeds 32 bits")


_check_disjoint(RANGES)


def derive_seed(seed: int, *keys: int) -> int:
    """A 32-bit seed derived from ``seed`` and integer ``keys`` (numpy ``SeedSequence``)."""
    return int(np.random.SeedSequence([int(seed), *map(int, keys)]).generate_state(1, np.uint32)[0])


def distiller_seeds(distiller: Any) -> tuple[set[int], set[int]]:
    """Episode seeds a fitted distiller trained on and selected with, read from its
    ``history_``: ``(training seeds, selection seeds)``."""
    train: set[int] = set()
    select: set[int] = set()
    for row in distiller.history_:
        m = int(row.get("n_trajectories", distiller.n_trajectories))
        train.update(range(int(row["rollout_seed"]), int(row["rollout_seed"]) + m))
        select.update(int(tr["seed"]) for tr in row.get("eval_trials", []))
    return train, select


def used_seeds(distillers: Mapping[str, Any]) -> tuple[set[int], set[int]]:
    """:func:`distiller_seeds` over several fitted distillers (their union)."""
    train: set[int] = set()
    select: set[int] = set()
    for d in distillers.values():
        t, s = distiller_seeds(d)
        train |= t
        select |= s
    return train, select


# ---------------------------------------------------------------------------- the experiments
def test_seeds(seed: int, n: int) -> range:
    """The ``n`` held-out test seeds of distillation seed ``seed`` (demo, Table I):
    ``3 * 2**29 + 1000 * seed + k``, ``k < n``."""
    return TEST.block(seed, n)


def fix_seeds(seed: int, n: int) -> range:
    """The demo's fix seeds of ``seed``: the detection seed, then the ``n`` held-out episodes
    measured before and after the fix (``FIX_OFFSET`` into the seed's test block)."""
    if n + 1 > TEST_STRIDE - FIX_OFFSET:
        raise SeedRangeError(
            f"at most {TEST_STRIDE - FIX_OFFSET - 1} fix episodes per seed, got {n}"
        )
    return TEST.block(seed, n + 1, offset=FIX_OFFSET)


def detection_seeds(seed: int, n: int) -> range:
    """The ``n`` Table II detection seeds of distillation seed ``seed``."""
    return TABLE2_DETECTION.block(seed, n)


def heldout_seeds(seed: int, n: int) -> range:
    """The ``n`` Table II held-out seeds of distillation seed ``seed``."""
    return TABLE2_HELDOUT.block(seed, n)
