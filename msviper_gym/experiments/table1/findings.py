"""Aggregates and plain statements of a Table I run, computed from its ``results.json`` data.

Every statement is computed from the data, whatever it turns out to say: if MSVIPER is below
SSVIPER, or its interval includes the expert's, the sentence says so.
"""

from __future__ import annotations

from collections.abc import Mapping, Sequence
from typing import Any

import numpy as np

from msviper_gym.experiments.table1.config import EPISODE_KEYS, LABELS, PaperRow, paper_row
from msviper_gym.experiments.table1.intervals import bootstrap_interval, t_interval

__all__ = [
    "aggregate",
    "capacity_to_reach",
    "episode_info_measures",
    "findings",
    "paired_difference",
    "size_curve_summary",
    "sweep_summary",
    "target_check",
]

#: Per-seed measures and whether their episodes give a bootstrap interval (its row key).
MEASURES = {
    "reward_per_timestep": "reward_per_timestep",
    "success_rate": "success",
    "collision_rate": "collision",
    "episode_time": "episode_time",
    "nodes": None,
    "depth": None,
}


#: Rates, whose t intervals are clipped to [0, 1].
RATES = {"success_rate": (0.0, 1.0), "collision_rate": (0.0, 1.0)}


def _policies(data: Mapping[str, Any]) -> list[str]:
    return ["expert", *data["config"]["methods"]]


def _seeds(data: Mapping[str, Any]) -> list[str]:
    return list(data["per_seed"])


def episode_info_measures(data: Mapping[str, Any]) -> list[str]:
    """The per-episode info keys the env declared (FindFollow-v0's ``following_share``) that
    every test of the run kept: each is a measure ``mean_<key>`` of :func:`aggregate`."""
    keys: set[str] | None = None
    for s in _seeds(data):
        for name in _policies(data):
            for r in data["per_seed"][s][name].get("episodes") or [{}]:
                found = set(r) - set(EPISODE_KEYS)
                keys = found if keys is None else keys & found
    return sorted(keys or ())


def _measures(data: Mapping[str, Any]) -> dict[str, str | None]:
    return {**MEASURES, **{f"mean_{k}": k for k in episode_info_measures(data)}}


def aggregate(data: Mapping[str, Any]) -> dict[str, dict[str, Any]]:
    """Per policy and measure: the t interval over seeds (``mean``, ``std``, ``lo``, ``hi``,
    ``values``) and, for episode measures, ``boot`` (the bootstrap over episodes). The
    measures are :data:`MEASURES` and ``mean_<key>`` of every declared per-episode info key
    (:func:`episode_info_measures`; shares, so their t intervals are clipped to [0, 1])."""
    out: dict[str, dict[str, Any]] = {}
    seeds = _seeds(data)
    for name in _policies(data):
        rows = [data["per_seed"][s][name] for s in seeds]
        out[name] = {}
        for key, row_key in _measures(data).items():
            bounds = RATES.get(key, (0.0, 1.0) if key not in MEASURES else None)
            entry = t_interval([r.get(key) for r in rows], bounds=bounds)
            if row_key is not None and all(
                r.get("episodes") and (key in MEASURES or all(
                    e.get(row_key) is not None for e in r["episodes"]))
                for r in rows
            ):
                entry["boot"] = bootstrap_interval([r["episodes"] for r in rows], row_key)
            out[name][key] = entry
    return out


def paired_difference(
    data: Mapping[str, Any], a: str, b: str, key: str = "reward_per_timestep",
    capacity: str | None = None,
) -> dict[str, Any]:
    """``a - b`` of ``key`` seed by seed (at ``capacity`` of the sweep, or the selected trees),
    with its t interval over seeds and the bootstrap over episodes of the difference."""
    seeds = _seeds(data)

    def entry(s: str, m: str) -> Mapping[str, Any]:
        e = data["per_seed"][s][m]
        return e["sweep"][capacity] if capacity is not None else e

    diffs = [float(entry(s, a)[key]) - float(entry(s, b)[key]) for s in seeds]
    out = t_interval(diffs)
    row_key = MEASURES.get(key)
    if row_key and all(entry(s, a).get("episodes") and entry(s, b).get("episodes")
                       for s in seeds):
        ba = bootstrap_interval([entry(s, a)["episodes"] for s in seeds], row_key)
        bb = bootstrap_interval([entry(s, b)["episodes"] for s in seeds], row_key)
        # independent resamples of the two policies' episodes: the difference's percentiles
        out["boot"] = _boot_difference(
            [entry(s, a)["episodes"] for s in seeds], [entry(s, b)["episodes"] for s in seeds],
            row_key, ba["mean"] - bb["mean"])
    out["wins"] = int(sum(d > 0 for d in diffs))
    return out


def _boot_difference(rows_a: Sequence[Sequence[Mapping[str, Any]]],
                     rows_b: Sequence[Sequence[Mapping[str, Any]]], row_key: str,
                     point: float, n_boot: int = 2000) -> dict[str, Any]:
    rng = np.random.default_rng(20_260_102)
    total = np.zeros(n_boot)
    for ga, gb in zip(rows_a, rows_b, strict=True):
        for g, sign in ((ga, 1.0), (gb, -1.0)):
            if row_key == "reward_per_timestep":
                num = np.array([r["reward"] for r in g], float)
                den = np.array([r["length"] for r in g], float)
            else:
                num = np.array([float(r[row_key]) for r in g], float)
                den = np.ones(len(g))
            idx = rng.integers(0, len(g), size=(n_boot, len(g)))
            total += sign * num[idx].sum(axis=1) / den[idx].sum(axis=1)
    total /= len(rows_a)
    lo, hi = np.quantile(total, [0.025, 0.975])
    return {"mean": float(point), "lo": float(lo), "hi": float(hi), "n_boot": n_boot}


def sweep_summary(data: Mapping[str, Any]) -> dict[str, dict[str, dict[str, Any]]]:
    """method -> capacity -> measure -> t interval over seeds (and ``boot`` for the episode
    measures)."""
    seeds = _seeds(data)
    out: dict[str, dict[str, dict[str, Any]]] = {}
    for m in data["config"]["methods"]:
        caps = data["per_seed"][seeds[0]][m].get("sweep") or {}
        out[m] = {}
        for cap in sorted(caps, key=int):
            rows = [data["per_seed"][s][m]["sweep"][cap] for s in seeds]
            out[m][cap] = {}
            for key in ("reward_per_timestep", "success_rate", "nodes"):
                entry = t_interval([r[key] for r in rows], bounds=RATES.get(key))
                if MEASURES[key] and all(r.get("episodes") for r in rows):
                    entry["boot"] = bootstrap_interval([r["episodes"] for r in rows],
                                                       MEASURES[key])
                out[m][cap][key] = entry
    return out


def capacity_to_reach(
    sweep: Mapping[str, Mapping[str, Mapping[str, Any]]], method: str, target: float,
    key: str = "reward_per_timestep",
) -> dict[str, Any]:
    """The smallest capacity of the sweep where ``method``'s mean reaches ``target``, and the
    smallest where even the lower end of its t interval does (``None``: none does)."""
    caps = sorted(sweep.get(method, {}), key=int)
    by_mean = next((int(c) for c in caps if sweep[method][c][key]["mean"] >= target), None)
    by_lo = next((int(c) for c in caps if (sweep[method][c][key]["lo"] or -np.inf) >= target),
                 None)
    return {"target": target, "mean_reaches": by_mean, "lower_bound_reaches": by_lo}


def size_curve_summary(data: Mapping[str, Any]) -> dict[str, dict[int, dict[str, Any]]]:
    """method -> samples -> nodes (t interval over the seeds that had that many final-stage
    rows)."""
    out: dict[str, dict[int, dict[str, Any]]] = {}
    for m in data["config"]["methods"]:
        points: dict[int, list[float]] = {}
        for s in _seeds(data):
            for p in data["per_seed"][s][m].get("size_curve", []):
                points.setdefault(int(p["samples"]), []).append(float(p["nodes"]))
        out[m] = {n: t_interval(v) for n, v in sorted(points.items())}
    return out


def target_check(agg: Mapping[str, Mapping[str, Any]], method: str = "msviper",
                 share: float = 0.95, points: float = 0.05, max_nodes: int = 411
                 ) -> dict[str, Any]:
    """Issue 8's targets for ``method`` (means over seeds): reward/ts >= ``share`` of the
    expert's, success within ``points`` of the expert's, at most ``max_nodes`` nodes."""
    e, m = agg["expert"], agg[method]
    ratio = m["reward_per_timestep"]["mean"] / e["reward_per_timestep"]["mean"]
    gap = e["success_rate"]["mean"] - m["success_rate"]["mean"]
    nodes = m["nodes"]["mean"]
    return {
        "reward_share": ratio, "reward_met": bool(ratio >= share),
        "success_gap": gap, "success_met": bool(gap <= points + 1e-12),
        "nodes": nodes, "nodes_met": bool(nodes <= max_nodes),
    }


def _pct(x: float) -> str:
    return f"{100 * x:.0f}%"


def _iv(entry: Mapping[str, Any], digits: int = 3) -> str:
    if entry.get("lo") is None:
        return f"{entry['mean']:.{digits}f}"
    return f"{entry['mean']:.{digits}f} [{entry['lo']:.{digits}f}, {entry['hi']:.{digits}f}]"


def _verdict(diff: Mapping[str, Any]) -> str:
    if diff.get("lo") is None:
        return "one seed: no interval"
    if diff["lo"] > 0:
        return "higher (the t interval excludes 0)"
    if diff["hi"] < 0:
        return "lower (the t interval excludes 0)"
    return "not distinguishable (the t interval includes 0)"


def _paper(data: Mapping[str, Any], paper: PaperRow | str | None) -> PaperRow | None:
    if paper is None or isinstance(paper, PaperRow):
        return paper
    return paper_row(data["config"]["env_id"])


def _num(x: float) -> str:
    """A paper figure as the paper prints it (two decimals, three where it gives three)."""
    return f"{x:.2f}" if round(x, 2) == x else f"{x:.3f}"


def _higher(a: float, b: float) -> str:
    return "higher" if a > b else "lower" if a < b else "equal"


def findings(data: Mapping[str, Any], agg: Mapping[str, Mapping[str, Any]],
             paper: PaperRow | str | None = "env") -> list[str]:
    """Plain statements of what the run shows, beside the paper's Table I row ``paper``
    (default: the row of the run's env, :func:`~.config.paper_row`; ``None``: no paper)."""
    out: list[str] = []
    row = _paper(data, paper)
    rows = row.rows if row is not None else {}
    env_name = f" ({row.environment})" if row is not None else ""
    methods = list(data["config"]["methods"])
    infos = episode_info_measures(data)
    r_ex = agg["expert"]["reward_per_timestep"]["mean"]
    p_ex = rows.get("expert", {}).get("reward_per_timestep")
    for m in methods:
        a = agg[m]
        r = a["reward_per_timestep"]["mean"]
        p = rows.get(m, {}).get("reward_per_timestep")
        share = f"{_pct(r / r_ex)} of the expert's" if r_ex > 0 and r >= 0 else (
            f"{r - r_ex:+.3f} against the expert")
        paper_text = f" (paper: {_pct(p / p_ex)})" if p is not None and p_ex else ""
        info_text = "".join(
            f"; {k.replace('_', ' ')} {_pct(a[f'mean_{k}']['mean'])} (expert "
            f"{_pct(agg['expert'][f'mean_{k}']['mean'])})"
            for k in infos if a[f"mean_{k}"]["mean"] is not None
            and agg["expert"][f"mean_{k}"]["mean"] is not None)
        out.append(
            f"{LABELS[m]}: reward/ts {_iv(a['reward_per_timestep'])}, {share}{paper_text}; "
            f"success {_pct(a['success_rate']['mean'])} (expert "
            f"{_pct(agg['expert']['success_rate']['mean'])}){info_text}; "
            f"{a['nodes']['mean']:.0f} nodes, depth {a['depth']['mean']:.1f}."
        )
    if "msviper" in methods and "ssviper" in methods:
        d = paired_difference(data, "msviper", "ssviper")
        pm = rows.get("msviper", {}).get("reward_per_timestep")
        ps = rows.get("ssviper", {}).get("reward_per_timestep")
        paper_text = (f" The paper{env_name}: {_num(pm)} vs {_num(ps)}, MSVIPER "
                      f"{_higher(pm, ps)}."
                      if pm is not None and ps is not None else "")
        out.append(
            f"MSVIPER − SSVIPER reward/ts, seed by seed: {_iv(d)} (t over seeds); MSVIPER is "
            f"{_verdict(d)}; higher in {d['wins']} of {d['n']} seeds.{paper_text}"
        )
        n_ms, n_ss = agg["msviper"]["nodes"]["mean"], agg["ssviper"]["nodes"]["mean"]
        qm, qs = rows.get("msviper", {}).get("nodes"), rows.get("ssviper", {}).get("nodes")
        paper_text = (f"; the paper{env_name}: {qm:,.0f} vs {qs:,.0f}, uncapped"
                      if qm is not None and qs is not None else "")
        out.append(
            f"Tree size at the shared capacity: MSVIPER {n_ms:.0f} nodes, SSVIPER {n_ss:.0f} "
            f"(both capped at the same number of leaves, so size no longer separates them"
            f"{paper_text})."
        )
    if "msviper" in methods and row is not None and row.targets:
        g = row.targets
        t = target_check(agg, share=g["share"], points=g["points"], max_nodes=g["max_nodes"])
        out.append(
            f"Target (MSVIPER at the default capacity): reward/ts {_pct(t['reward_share'])} of "
            f"the expert's ({'met' if t['reward_met'] else 'not met'}: ≥ {_pct(g['share'])}), "
            f"success {abs(100 * t['success_gap']):.0f} points "
            f"{'below' if t['success_gap'] >= 0 else 'above'} the expert's "
            f"({'met' if t['success_met'] else 'not met'}: ≤ {100 * g['points']:.0f}), "
            f"{t['nodes']:.0f} nodes ({'met' if t['nodes_met'] else 'not met'}: ≤ "
            f"{g['max_nodes']:.0f})."
        )
    return out
