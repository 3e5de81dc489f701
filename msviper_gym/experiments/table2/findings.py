"""Table II's summaries: statistics over seeds, and the findings and analysis computed from
the results."""

from __future__ import annotations

import math
from collections.abc import Mapping, Sequence
from typing import TYPE_CHECKING, Any

import numpy as np

from msviper_gym.experiments.table2.rows import PAPER_TABLE2, ROWS, TAIL_STEPS
from msviper_gym.experiments.table2.text import options_text, pct
from msviper_gym.report import fmt_summary

if TYPE_CHECKING:
    from msviper_gym.experiments.table2.config import Table2Result

__all__ = [
    "AGG_KEYS",
    "aggregate",
    "analysis",
    "findings",
    "freeze_totals",
    "row_values",
    "summarize_values",
]


# ---------------------------------------------------------------------------- statistics
def summarize_values(values: Sequence[float | None]) -> dict[str, Any]:
    """Mean, sample std (ddof = 1; 0 for one value), n and the values, ignoring ``None``."""
    known = [float(v) for v in values if v is not None and not _isnan(v)]
    if not known:
        return {"mean": None, "std": None, "n": 0, "values": list(values)}
    arr = np.asarray(known)
    return {"mean": float(arr.mean()), "std": float(arr.std(ddof=1)) if arr.size > 1 else 0.0,
            "n": int(arr.size), "values": list(values)}


def _isnan(v: Any) -> bool:
    return isinstance(v, float) and math.isnan(v)


# ---------------------------------------------------------------------------- aggregate
AGG_KEYS = ("N1", "N2", "N+", "M1", "M2", "cut", "e_O", "e_R", "success_before",
             "success_after", "collision_before", "collision_after", "success_change")


def row_values(entry: Mapping[str, Any], metric: str | None = None) -> dict[str, Any]:
    """The :data:`AGG_KEYS` of one seed's entry (for ``metric``, default the row's target)."""
    f = entry.get("fix")
    if not f:
        return {k: None for k in AGG_KEYS}
    eff = f["efficiency"][metric or entry["target_metric"]]
    return {
        "N1": f["N1"], "N2": f["N2"], "N+": f["N+"], "M1": eff["M1"], "M2": eff["M2"],
        "cut": eff["cut"], "e_O": eff["e_O"], "e_R": eff["e_R"],
        "success_before": f["before"]["success_rate"], "success_after": f["after"]["success_rate"],
        "collision_before": f["before"]["collision_rate"],
        "collision_after": f["after"]["collision_rate"], "success_change": f["success_change"],
    }


def aggregate(result: Table2Result) -> dict[str, dict[str, Any]]:
    """Per row (and per extra oscillation metric): :func:`summarize_values` of every key."""
    out: dict[str, dict[str, Any]] = {}
    for row_name, seeds in result.per_seed.items():
        metrics = [None]
        if ROWS[row_name].behaviour == "oscillation":
            metrics += ["oscillating_episode_rate", "mean_abs_delta_omega"]
        for metric in metrics:
            label = row_name if metric is None else f"{row_name}:{metric}"
            per = [row_values(seeds[s], metric) for s in sorted(seeds)]
            out[label] = {k: summarize_values([p[k] for p in per]) for k in AGG_KEYS}
            out[label]["n_s"] = result.config.n_s(ROWS[row_name])
    return out


# ---------------------------------------------------------------------------- findings
def findings(result: Table2Result) -> list[str]:
    """Plain statements computed from the results (whatever they say)."""
    out: list[str] = []
    drop = result.config.max_success_drop
    for row_name, seeds in result.per_seed.items():
        row = ROWS[row_name]
        agg = result.aggregate[row_name]
        fixed = [s for s in sorted(seeds) if seeds[s].get("fix")]
        n = len(seeds)
        if not fixed:
            out.append(f"`{row_name}`: no candidate option set changed any node in any seed.")
            continue
        m1, m2, cut = agg["M1"]["mean"], agg["M2"]["mean"], agg["cut"]["mean"]
        ds = agg["success_change"]["mean"]
        met = [s for s in fixed
               if (seeds[s]["fix"]["efficiency"][seeds[s]["target_metric"]]["cut"] or 0) >= 0.9
               and seeds[s]["fix"]["success_change"] >= -drop - 1e-9]
        metric = "freezing rate" if row.behaviour == "freezing" else \
            "oscillation rate (share of timesteps)"
        cuts = [seeds[s]["fix"]["efficiency"][seeds[s]["target_metric"]]["cut"] for s in fixed]
        cut_text = "undefined (M1 = 0)" if cut is None else (
            f"{100 * cut:.0f}%; per seed " + ", ".join(
                "n/a" if c is None else f"{100 * c:.0f}%" for c in cuts))
        out.append(
            f"`{row_name}` ({row.scenario}): the {metric} went from {pct(m1)} to {pct(m2)} "
            f"on held-out seeds (mean over {len(fixed)} seed{'s' if len(fixed) > 1 else ''}; "
            f"cut {cut_text}), success changed by {100 * ds:+.1f} points; "
            f"the aim (cut ≥ 90%, success down ≤ {100 * drop:.0f} points) is met in "
            f"{len(met)} of {n} seeds."
        )
        worse = [s for s in fixed if seeds[s]["candidates"][seeds[s]["chosen"]]["target"]
                 >= seeds[s]["detection_baseline"]["fix_scenario"][seeds[s]["target_metric"]]]
        if worse:
            out.append(f"`{row_name}`: in {len(worse)} of {len(fixed)} seeds "
                       f"({', '.join(map(str, worse))}) the chosen candidate did not lower the "
                       "target metric even on the detection seeds; no option set of the grid "
                       "that kept success did.")
        for s in fixed:
            e = seeds[s]
            base = e["detection_baseline"]
            changing = [c for c in e["candidates"] if c["n_plus"] > 0]
            best = min(changing, key=lambda c: c["target"])
            pick = e["candidates"][e["chosen"]]
            if best["target"] < pick["target"]:
                fix_ok = pct(base["fix_scenario"]["success_rate"])
                final_ok = pct(base["final_stage"]["success_rate"])
                out.append(
                    f"`{row_name}` seed {s}: the lowest target on the detection seeds "
                    f"({pct(best['target'])}, `{options_text(best['options'])}`, N+ "
                    f"{best['n_plus']}) was not chosen: success {fix_ok} → "
                    f"{pct(best['success'])} in `{row.scenario}`, {final_ok} → "
                    f"{pct(best['final_success'])} in `{result.curriculum[-1]}`.")
        per = [seeds[s]["per_scenario"] for s in fixed if seeds[s].get("per_scenario")]
        if per:
            drops = {sc: float(np.mean([p[sc]["after"]["success_rate"]
                                        - p[sc]["before"]["success_rate"] for p in per]))
                     for sc in per[0]}
            worst = min(drops, key=lambda sc: drops[sc])
            if drops[worst] < -drop:
                fz = float(np.mean([p[worst]["after"]["freezing_rate"]
                                    - p[worst]["before"]["freezing_rate"] for p in per]))
                col = float(np.mean([p[worst]["after"]["collision_rate"]
                                     - p[worst]["before"]["collision_rate"] for p in per]))
                out.append(f"`{row_name}`: side effect: success in `{worst}` changed by "
                           f"{100 * drops[worst]:+.1f} points (freezing {100 * fz:+.1f}, "
                           f"collision {100 * col:+.1f}), the largest drop over the scenarios.")
            else:
                out.append(f"`{row_name}`: no scenario lost more than {100 * drop:.0f} points of "
                           "success on average after the fix.")
        kept = sum(1 for s in fixed if seeds[s]["chosen_kept_success"])
        if kept < len(fixed):
            out.append(f"`{row_name}`: in {len(fixed) - kept} of {len(fixed)} seeds no candidate "
                       "kept success on the detection seeds; the lowest target metric was taken.")
        if row.behaviour == "freezing":
            anat = [seeds[s]["anatomy"]["before"] for s in fixed]
            frozen = sum(a["n_frozen"] for a in anat)
            if frozen:
                dith = sum(a["n_dithering"] for a in anat)
                stop = np.mean([a["stop_share"] for a in anat if a["stop_share"] is not None])
                paper_share = [a.get("share_of_tail_leaves_flagged_by_paper_defaults")
                               for a in anat]
                paper_share = [p for p in paper_share if p is not None]
                out.append(
                    f"`{row_name}`: {dith} of {frozen} frozen held-out episodes (before the fix) "
                    f"end in an in-place left-right dither (≥ 90% zero-linear actions, ≥ 90% "
                    f"direction flips in the last {TAIL_STEPS} steps); the stop action makes "
                    f"{100 * stop:.1f}% of those steps"
                    + (f", and the paper's default detector (a_F = stop, m_A = 0) flags "
                       f"{100 * np.mean(paper_share):.0f}% of the leaves they visit."
                       if paper_share else ".")
                )
            opts = [seeds[s]["fix"]["options"] for s in fixed]
            out.append(f"`{row_name}`: options chosen on the detection seeds: "
                       + "; ".join(f"seed {s}: `{options_text(o)}`" for s, o in zip(fixed, opts,
                                                                                  strict=True)))
        else:
            alt = result.aggregate.get(f"{row_name}:oscillating_episode_rate", {})
            dw = result.aggregate.get(f"{row_name}:mean_abs_delta_omega", {})
            if alt and alt["M1"]["mean"] is not None:
                out.append(
                    f"`{row_name}`: episodes with any oscillation {pct(alt['M1']['mean'])} → "
                    f"{pct(alt['M2']['mean'])} (the paper: 96% → 6%); mean |Δω| "
                    f"{dw['M1']['mean']:.3f} → {dw['M2']['mean']:.3f}.")
            cov = [seeds[s]["anatomy"]["after"]["share_at_nodes"] for s in fixed]
            cov = [c for c in cov if c is not None]
            slow = [seeds[s]["anatomy"]["after"]["share_slow_turns"] for s in fixed]
            slow = [c for c in slow if c is not None]
            if cov:
                out.append(
                    f"`{row_name}`: after the fix, {100 * np.mean(cov):.0f}% of the oscillating "
                    "held-out steps are taken at leaves the fix slowed and "
                    f"{100 * np.mean(slow):.0f}% use a slowed (0.4) turn: Algorithm 5 keeps "
                    "each action's turn direction, and the 5-action rule counts directions, not "
                    "magnitudes.")
            opts = [seeds[s]["fix"]["options"] | {"n_e": seeds[s]["fix"]["n_detection_episodes"]}
                    for s in fixed]
            out.append(f"`{row_name}`: options chosen on the detection seeds: "
                       + "; ".join(f"seed {s}: `{options_text(o)}`" for s, o in zip(fixed, opts,
                                                                                  strict=True)))
    return out


def freeze_totals(anatomies: Sequence[Mapping[str, Any]]) -> dict[str, Any]:
    """Frozen and dithering episodes, and the mean shares, over several anatomies."""
    frozen = sum(a["n_frozen"] for a in anatomies)
    out: dict[str, Any] = {"n_frozen": frozen,
                           "n_dithering": sum(a["n_dithering"] for a in anatomies),
                           "n_episodes": sum(a["n_episodes"] for a in anatomies)}
    for key in ("stop_share", "zero_linear_share", "share_of_tail_leaves_flagged_by_paper_defaults",
                "share_of_tail_leaves_flagged_by_chosen"):
        known = [a[key] for a in anatomies if a.get(key) is not None]
        out[key] = float(np.mean(known)) if known else None
    return out


def analysis(result: Table2Result) -> list[str]:
    """The analysis paragraphs, every claim computed from the results."""
    out = []
    rows = result.config.rows
    for r in rows:
        row = ROWS[r]
        entries = [e for e in result.per_seed[r].values() if e.get("fix")]
        if not entries:
            continue
        a = result.aggregate[r]
        ex = result.expert.get(row.scenario, {})
        paper = PAPER_TABLE2[row.paper]
        e_text = "the curriculum + " + ", ".join(f"`{s}`" for s in row.extra_scenarios) \
            if row.extra_scenarios else "the curriculum only"
        if row.behaviour == "freezing":
            before = freeze_totals([e["anatomy"]["before"] for e in entries])
            after = freeze_totals([e["anatomy"]["after"] for e in entries])
            ex_an = ex.get("freeze_anatomy") or {}
            text = (f"- **`{r}`** (tree over {e_text}): initial freezing rate in "
                    f"`{row.scenario}` {fmt_summary(a['M1'], 'percent')} (paper {100 * paper['M1']:.0f}%; "
                    f"expert {pct(ex.get('freezing_rate'))}). ")
            if before["n_frozen"]:
                text += (
                    f"Of the {before['n_frozen']} frozen held-out episodes, "
                    f"{before['n_dithering']} end dithering on the spot (last {TAIL_STEPS} "
                    f"steps: {pct(before['zero_linear_share'])} zero-linear actions, stop "
                    f"action {pct(before['stop_share'])})")
                if ex_an.get("n_frozen"):
                    text += (f"; the expert's frozen episodes do the same "
                             f"({ex_an['n_dithering']} of {ex_an['n_frozen']} dither)")
                text += (
                    ". The paper's default detector (a_F = the stop action, m_A = 0) flags "
                    f"{pct(before['share_of_tail_leaves_flagged_by_paper_defaults'])} of the "
                    "leaves those episodes end in, the chosen options "
                    f"{pct(before['share_of_tail_leaves_flagged_by_chosen'])}. Algorithm 3 "
                    "gives a flagged leaf a pure rotation, which a rotating leaf already has; "
                    "the grid therefore also offers the modifier's `right_action`/"
                    "`left_action` with forward motion. ")
            else:
                text += "No held-out episode froze before the fix, so there was nothing to cut. "
            cut = a["cut"]["mean"]
            text += (f"After the fix: {fmt_summary(a['M2'], 'percent')} freezing"
                     + (f" (cut {100 * cut:.0f}%)" if cut is not None else "")
                     + f", {after['n_frozen']} frozen episodes, success "
                     f"{fmt_summary(a['success_before'], 'percent')} → {fmt_summary(a['success_after'], 'percent')}.")
            out.append(text)
        else:
            alt = result.aggregate[f"{r}:oscillating_episode_rate"]
            dw = result.aggregate[f"{r}:mean_abs_delta_omega"]
            cov = [e["anatomy"]["after"]["share_at_nodes"] for e in entries
                   if e["anatomy"]["after"]["share_at_nodes"] is not None]
            slowed = [e["anatomy"]["n_slowed_leaves"] for e in entries]
            text = (f"- **`{r}`** (tree over {e_text}): in `{row.scenario}` the tree "
                    f"oscillates in {fmt_summary(a['M1'], 'percent')} of timesteps and "
                    f"{fmt_summary(alt['M1'], 'percent')} of episodes (paper {100 * paper['M1']:.0f}%; "
                    f"expert {pct(ex.get('oscillation_rate'))} of timesteps, "
                    f"{pct(ex.get('oscillating_episode_rate'))} of episodes). After the fix: "
                    f"{fmt_summary(a['M2'], 'percent')} of timesteps, {fmt_summary(alt['M2'], 'percent')} of episodes, "
                    f"mean |Δω| {fmt_summary(dw['M1'])} → {fmt_summary(dw['M2'])}. Algorithm 5 gives a leaf the "
                    "reduced-magnitude counterpart of its action, which turns the same way "
                    "(|ω| 1.0 → 0.4), while the oscillation rule looks only at turn directions: "
                    "a slowed leaf still counts as oscillating unless the slower motion changes "
                    "the path. What the edit lowers directly is |Δω|.")
            if cov:
                text += (f" After the fix {100 * float(np.mean(cov)):.0f}% of the oscillating "
                         "held-out steps are still taken at the slowed leaves.")
            n1 = a["N1"]["mean"]
            if n1 is not None:
                text += (f" The fix slowed {np.mean(slowed):.0f} leaves on average in trees of "
                         f"{n1:.0f} nodes (paper: 11 of {paper['N1']}).")
            out.append(text)
    return out
