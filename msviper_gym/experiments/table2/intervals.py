"""Table II's 95% intervals: over seeds (Student's t), and over the held-out episodes of every
seed pooled (a paired, seed-stratified bootstrap of M1, M2 and the cut).

Every target metric is a ratio of per-episode sums (:func:`metric_parts`): an episode rate is
``Σ flag / n``, a share of timesteps ``Σ marked steps / Σ steps``, the mean ``|Δω|`` the mean of
the episodes' values. The bootstrap resamples, within each distillation seed, the held-out
episodes *with the same index before and after the fix* (the two trees met the same seeds, so
the difference is paired), recomputes the pooled M1, M2 and cut, and takes the 2.5% and 97.5%
quantiles. It is seeded: the same results give the same intervals. For an episode rate M1 and
M2 also get the exact (Clopper-Pearson) binomial interval over the pooled episodes, which stays
informative where the bootstrap cannot (no episode with the event: the bootstrap gives [0, 0]).
"""

from __future__ import annotations

from collections.abc import Mapping, Sequence
from typing import Any

import numpy as np

__all__ = [
    "BOOTSTRAP_RESAMPLES",
    "BOOTSTRAP_SEED",
    "EPISODE_METRICS",
    "exact_interval",
    "metric_parts",
    "paired_bootstrap",
    "pooled_value",
    "t_interval",
]

#: Bootstrap resamples, and the seed of their generator.
BOOTSTRAP_RESAMPLES = 2000
BOOTSTRAP_SEED = 0

#: How each metric is built from the per-episode rows: (numerator, denominator) per episode.
EPISODE_METRICS: dict[str, str] = {
    "freezing_rate": "share of episodes that time out without success or collision",
    "stall_rate": "share of episodes with no translation for 3 s",
    "success_rate": "share of episodes that reach the goal",
    "collision_rate": "share of episodes that end in a collision",
    "oscillation_rate": "share of timesteps inside oscillating 5-action windows (sign rule)",
    "oscillating_episode_rate": "share of episodes with any 5-action oscillation (sign rule)",
    "reversal_oscillation_rate": "share of timesteps turning back and forth (reversal rule)",
    "reversal_oscillating_episode_rate": "share of episodes that turn back and forth",
    "mean_abs_delta_omega": "mean |ω_t − ω_{t−1}| per episode (rad/s), averaged",
}


def metric_parts(rows: Sequence[Mapping[str, Any]], metric: str
                 ) -> tuple[np.ndarray, np.ndarray]:
    """Per-episode numerator and denominator of ``metric`` (one of :data:`EPISODE_METRICS`);
    an episode that does not report the metric has denominator 0."""
    if metric not in EPISODE_METRICS:
        from msviper_gym.errors import unknown_name_message

        raise ValueError(unknown_name_message("metric", metric, EPISODE_METRICS))
    num = np.zeros(len(rows))
    den = np.zeros(len(rows))
    for i, r in enumerate(rows):
        if metric in ("oscillation_rate", "reversal_oscillation_rate"):
            steps = r.get("oscillating_steps" if metric == "oscillation_rate" else "reversal_steps")
            if steps is not None:
                num[i], den[i] = float(steps), float(r["length"])
            continue
        if metric in ("oscillating_episode_rate", "reversal_oscillating_episode_rate"):
            key = "oscillating_steps" if metric == "oscillating_episode_rate" else "reversal_steps"
            value: Any = None if r.get(key) is None else r[key] > 0
        else:
            key = {"freezing_rate": "freezing", "stall_rate": "stalled",
                   "success_rate": "success", "collision_rate": "collision",
                   "mean_abs_delta_omega": "mean_abs_delta_omega"}[metric]
            value = r.get(key)
        if value is not None:
            num[i], den[i] = float(value), 1.0
    return num, den


def pooled_value(rows: Sequence[Mapping[str, Any]], metric: str) -> float | None:
    """``metric`` over all ``rows`` together (``None`` when none reports it)."""
    num, den = metric_parts(rows, metric)
    return float(num.sum() / den.sum()) if den.sum() else None


def t_interval(values: Sequence[float | None], level: float = 0.95) -> dict[str, Any]:
    """Mean and the Student-t interval of the mean over ``values`` (``None`` ignored); with one
    value the interval is that value."""
    from scipy import stats

    known = np.array([float(v) for v in values if v is not None], dtype=np.float64)
    if not known.size:
        return {"mean": None, "lo": None, "hi": None, "n": 0}
    mean = float(known.mean())
    if known.size < 2:
        return {"mean": mean, "lo": mean, "hi": mean, "n": 1}
    half = float(stats.t.ppf(0.5 + level / 2, known.size - 1) * known.std(ddof=1)
                 / np.sqrt(known.size))
    return {"mean": mean, "lo": mean - half, "hi": mean + half, "n": int(known.size)}


def paired_bootstrap(
    before: Sequence[Sequence[Mapping[str, Any]]],
    after: Sequence[Sequence[Mapping[str, Any]]],
    metric: str,
    *,
    n_resamples: int = BOOTSTRAP_RESAMPLES,
    seed: int = BOOTSTRAP_SEED,
    level: float = 0.95,
) -> dict[str, Any]:
    """Pooled M1, M2 and cut = (M1 − M2) / M1 of ``metric`` with bootstrap intervals.

    ``before[k]`` and ``after[k]`` are the held-out rows of seed ``k`` before and after its fix,
    episode ``i`` of both run with the same reset seed. Returns ``{"M1": {...}, "M2": {...},
    "cut": {...}}``, each ``{"value", "lo", "hi"}`` (``None`` where undefined, e.g. the cut
    when M1 = 0), and ``n_episodes``.
    """
    if len(before) != len(after):
        raise ValueError(f"{len(before)} seeds before the fix, {len(after)} after")
    parts = []
    for b, a in zip(before, after, strict=True):
        if len(b) != len(a):
            raise ValueError(f"a seed has {len(b)} episodes before the fix and {len(a)} after")
        parts.append((*metric_parts(b, metric), *metric_parts(a, metric)))
    rng = np.random.default_rng(seed)
    sums = np.zeros((n_resamples + 1, 4))
    for nb, db, na, da in parts:
        n = nb.shape[0]
        if not n:
            continue
        idx = np.vstack([np.arange(n), rng.integers(0, n, size=(n_resamples, n))])
        sums += np.stack([nb[idx].sum(1), db[idx].sum(1), na[idx].sum(1), da[idx].sum(1)], 1)
    with np.errstate(divide="ignore", invalid="ignore"):
        m1 = np.where(sums[:, 1] > 0, sums[:, 0] / sums[:, 1], np.nan)
        m2 = np.where(sums[:, 3] > 0, sums[:, 2] / sums[:, 3], np.nan)
        cut = np.where(m1 > 0, (m1 - m2) / m1, np.nan)
    lo_q, hi_q = 100 * (0.5 - level / 2), 100 * (0.5 + level / 2)

    def summary(x: np.ndarray) -> dict[str, Any]:
        if np.isnan(x[0]):
            return {"value": None, "lo": None, "hi": None}
        rest = x[1:][~np.isnan(x[1:])]
        lo, hi = (np.percentile(rest, [lo_q, hi_q]) if rest.size else (x[0], x[0]))
        return {"value": float(x[0]), "lo": float(lo), "hi": float(hi)}

    out = {"M1": summary(m1), "M2": summary(m2), "cut": summary(cut),
           "n_episodes": int(sum(p[0].shape[0] for p in parts)),
           "n_resamples": int(n_resamples)}
    for key, col in (("M1", 0), ("M2", 2)):
        num = np.concatenate([p[col] for p in parts]) if parts else np.zeros(0)
        den = np.concatenate([p[col + 1] for p in parts]) if parts else np.zeros(0)
        out[key]["exact"] = exact_interval(num, den, level)
    return out


def exact_interval(num: np.ndarray, den: np.ndarray, level: float = 0.95
                   ) -> dict[str, Any] | None:
    """The Clopper-Pearson interval of an episode rate (every episode a 0/1 event, counted
    once; ``None`` for other measures). Unlike a bootstrap percentile interval it is not
    degenerate when no episode (or every episode) has the event: 0 of 600 gives [0, 0.6%]."""
    from scipy import stats

    counted = den > 0
    if not counted.any() or not np.all(np.isin(num[counted], (0.0, 1.0))) or np.any(
            den[counted] != 1.0):
        return None
    k, n = int(num[counted].sum()), int(counted.sum())
    ci = stats.binomtest(k, n).proportion_ci(confidence_level=level, method="exact")
    return {"k": k, "n": n, "lo": float(ci.low), "hi": float(ci.high)}
