"""95% intervals of Table I's measures.

Two kinds, both reported, always named:

* **t over seeds** (:func:`t_interval`): the mean of the per-seed values ± t(0.975, n-1) x s /
  sqrt(n). The seed is the unit that varies the whole pipeline (training data, trees,
  selection, test episodes), so this is the interval of "a new distillation run"; with 3 seeds
  (t = 4.30) it is wide.
* **bootstrap over episodes within seeds** (:func:`bootstrap_interval`): the test episodes of
  each seed resampled with replacement (seeds kept as strata, trees fixed), the statistic
  recomputed per seed and averaged over seeds; the 2.5 and 97.5 percentiles of 2,000 resamples.
  It is the test-set noise of *these* trees only, so it is narrower.
"""

from __future__ import annotations

from collections.abc import Callable, Mapping, Sequence
from typing import Any

import numpy as np

__all__ = ["N_BOOT", "bootstrap_interval", "episode_statistic", "t_interval"]

N_BOOT = 2000
_BOOT_SEED = 20_260_101


def t_interval(
    values: Sequence[float], level: float = 0.95, bounds: tuple[float, float] | None = None
) -> dict[str, Any]:
    """Mean, sample std and the t interval of ``values`` (``lo``/``hi`` ``None`` for n < 2),
    clipped to ``bounds`` when given (a rate's interval stays in [0, 1])."""
    from scipy import stats

    arr = np.asarray([v for v in values if v is not None], dtype=float)
    n = int(arr.size)
    if n == 0:
        return {"mean": None, "std": None, "lo": None, "hi": None, "n": 0, "values": []}
    mean = float(arr.mean())
    if n < 2:
        return {"mean": mean, "std": 0.0, "lo": None, "hi": None, "n": n, "values": arr.tolist()}
    std = float(arr.std(ddof=1))
    half = float(stats.t.ppf(0.5 + level / 2, n - 1)) * std / np.sqrt(n)
    lo, hi = mean - half, mean + half
    if bounds is not None:
        lo, hi = max(lo, bounds[0]), min(hi, bounds[1])
    return {"mean": mean, "std": std, "lo": lo, "hi": hi, "n": n, "values": arr.tolist()}


def episode_statistic(key: str) -> Callable[[Sequence[Mapping[str, Any]]], float]:
    """The statistic of one seed's episode rows: ``reward_per_timestep`` (total reward over
    total steps) or the mean of a per-episode field (``success``, ``collision``...)."""
    if key == "reward_per_timestep":
        def rpt(rows: Sequence[Mapping[str, Any]]) -> float:
            steps = sum(r["length"] for r in rows)
            return float(sum(r["reward"] for r in rows) / steps) if steps else 0.0
        return rpt

    def mean(rows: Sequence[Mapping[str, Any]]) -> float:
        return float(np.mean([float(bool(r[key])) if isinstance(r[key], bool) else float(r[key])
                              for r in rows]))
    return mean


def bootstrap_interval(
    per_seed_rows: Sequence[Sequence[Mapping[str, Any]]],
    key: str,
    *,
    level: float = 0.95,
    n_boot: int = N_BOOT,
    seed: int = _BOOT_SEED,
) -> dict[str, Any]:
    """The mean over seeds of ``key`` (:func:`episode_statistic`) and its percentile interval
    over ``n_boot`` resamples of each seed's episodes (a fixed seed: the same data gives the
    same interval)."""
    stat = episode_statistic(key)
    groups = [list(rows) for rows in per_seed_rows if rows]
    if not groups:
        return {"mean": None, "lo": None, "hi": None, "n_boot": 0}
    point = float(np.mean([stat(g) for g in groups]))
    rng = np.random.default_rng(seed)
    arrays = []
    for g in groups:
        if key == "reward_per_timestep":
            num = np.array([r["reward"] for r in g], float)
            den = np.array([r["length"] for r in g], float)
        else:
            num = np.array([float(r[key]) for r in g], float)
            den = np.ones(len(g))
        arrays.append((num, den))
    boots = np.zeros(n_boot)
    for num, den in arrays:
        idx = rng.integers(0, len(num), size=(n_boot, len(num)))
        boots += num[idx].sum(axis=1) / den[idx].sum(axis=1)
    boots /= len(arrays)
    a = (1 - level) / 2
    lo, hi = np.quantile(boots, [a, 1 - a])
    return {"mean": point, "lo": float(lo), "hi": float(hi), "n_boot": int(n_boot)}
