"""Table II's summaries: statistics over seeds, and the findings and analysis computed from
the results."""

from __future__ import annotations

import math
from collections.abc import Mapping, Sequence
from typing import TYPE_CHECKING, Any

import numpy as np

from msviper_gym.experiments.table2.intervals import paired_bootstrap, t_interval
from msviper_gym.experiments.table2.rows import BEHAVIOUR_METRICS, PAPER_TABLE2, ROWS, TAIL_STEPS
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
    """Per row, and per further measure of its behaviour (``"<row>:<metric>"``, the
    :data:`~msviper_gym.experiments.table2.rows.BEHAVIOUR_METRICS` after the target):
    :func:`summarize_values` of every key over seeds; and, where the held-out episodes were
    kept, ``"pooled"``: M1, M2 and the cut over the episodes of every seed with 95% bootstrap
    intervals (:func:`~msviper_gym.experiments.table2.intervals.paired_bootstrap`), and
    ``"intervals"``: the Student-t 95% interval over seeds of N1, N+, M1, M2 and the cut."""
    out: dict[str, dict[str, Any]] = {}
    for row_name, seeds in result.per_seed.items():
        behaviour = ROWS[row_name].behaviour
        fixed = [seeds[s]["fix"] for s in sorted(seeds) if seeds[s].get("fix")]
        kept = [f for f in fixed if f.get("episodes")]
        for i, metric in enumerate(BEHAVIOUR_METRICS[behaviour]):
            label = row_name if i == 0 else f"{row_name}:{metric}"
            per = [row_values(seeds[s], metric) for s in sorted(seeds)]
            out[label] = {k: summarize_values([p[k] for p in per]) for k in AGG_KEYS}
            out[label]["n_s"] = result.config.n_s(ROWS[row_name])
            out[label]["metric"] = metric
            out[label]["intervals"] = {k: t_interval([p[k] for p in per])
                                       for k in ("N1", "N+", "M1", "M2", "cut")}
            if kept and len(kept) == len(fixed):
                out[label]["pooled"] = {
                    m: paired_bootstrap([f["episodes"]["before"] for f in kept],
                                        [f["episodes"]["after"] for f in kept], m)
                    for m in (metric, "success_rate", "collision_rate")
                }
    return out


# ---------------------------------------------------------------------------- findings
#: How the statements name each measure.
_TARGET_TEXT = {
    "freezing_rate": "freezing rate (time-outs without success or collision)",
    "stall_rate": "stall rate (episodes with no translation for 3 s)",
    "reversal_oscillation_rate": "share of timesteps turning back and forth (reversal rule)",
    "reversal_oscillating_episode_rate": "share of episodes turning back and forth",
    "oscillation_rate": "sign-rule oscillation, share of timesteps (C_osc, first form)",
    "oscillating_episode_rate": "share of episodes with sign-rule oscillation (\"% of trials\")",
    "mean_abs_delta_omega": "mean |Δω| in rad/s (C_osc, second form)",
}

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
        metric = _TARGET_TEXT[seeds[fixed[0]]["target_metric"]]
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
        zero = [s for s in fixed
                if not seeds[s]["detection_baseline"]["fix_scenario"][seeds[s]["target_metric"]]]
        if zero:
            out.append(f"`{row_name}`: in {len(zero)} of {len(fixed)} seeds "
                       f"({', '.join(map(str, zero))}) the target metric was already 0 on the "
                       "detection seeds: there was nothing to lower, and the option choice "
                       "only kept success.")
        worse = [s for s in fixed if s not in zero
                 and seeds[s]["candidates"][seeds[s]["chosen"]]["target"]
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
            for metric in BEHAVIOUR_METRICS[row.behaviour][1:]:
                a = result.aggregate.get(f"{row_name}:{metric}", {})
                pooled = (a.get("pooled") or {}).get(metric)
                if pooled and pooled["M1"]["value"] is not None:
                    fmt_v = (lambda v: f"{v:.3f}") if metric == "mean_abs_delta_omega" else pct
                    cut = pooled["cut"]
                    out.append(
                        f"`{row_name}`: {_TARGET_TEXT[metric]} {fmt_v(pooled['M1']['value'])} → "
                        f"{fmt_v(pooled['M2']['value'])} (pooled over seeds; cut "
                        + ("n/a" if cut["value"] is None else
                           f"{100 * cut['value']:.0f}% [{100 * cut['lo']:.0f}%, "
                           f"{100 * cut['hi']:.0f}%]") + ").")
            for rule, prefix, why in (
                    ("sign", "", "the 5-action rule counts turn directions, which Algorithm 5 "
                                 "keeps"),
                    ("reversal", "reversal_", "the reversal rule needs a full-speed turn on "
                                              "one side of each reversal")):
                cov = [seeds[s]["anatomy"].get(f"{prefix}after", {}).get("share_at_nodes")
                       for s in fixed]
                cov = [c for c in cov if c is not None]
                slow = [seeds[s]["anatomy"].get(f"{prefix}after", {}).get("share_slow_turns")
                        for s in fixed]
                slow = [c for c in slow if c is not None]
                if cov:
                    out.append(
                        f"`{row_name}`: after the fix, of the held-out steps that still "
                        f"oscillate by the {rule} rule, {100 * np.mean(cov):.0f}% are taken at "
                        f"leaves the fix slowed and {100 * np.mean(slow):.0f}% use a slowed "
                        f"(0.4) turn ({why}).")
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
            def pooled(metric: str, part: str, r: str = r) -> str:
                label = r if metric == BEHAVIOUR_METRICS["oscillation"][0] else f"{r}:{metric}"
                p = (result.aggregate.get(label, {}).get("pooled") or {}).get(metric)
                if not p or p[part]["value"] is None:
                    return "n/a"
                v = p[part]["value"]
                return f"{v:.3f}" if metric == "mean_abs_delta_omega" else pct(v)

            slowed = [e["anatomy"]["n_slowed_leaves"] for e in entries]
            chosen = [e["fix"]["options"].get("predicate", "sign") for e in entries]
            text = (
                f"- **`{r}`** (tree over {e_text}): in `{row.scenario}` the trees turn back "
                f"and forth in {pooled('reversal_oscillation_rate', 'M1')} of timesteps and "
                f"{pooled('reversal_oscillating_episode_rate', 'M1')} of episodes (expert "
                f"{pct(ex.get('reversal_oscillation_rate'))} of timesteps, "
                f"{pct(ex.get('reversal_oscillating_episode_rate'))} of episodes); by the "
                f"authors' sign rule {pooled('oscillation_rate', 'M1')} of timesteps and "
                f"{pooled('oscillating_episode_rate', 'M1')} of episodes (paper "
                f"{100 * paper['M1']:.0f}% of trials; expert "
                f"{pct(ex.get('oscillation_rate'))}, {pct(ex.get('oscillating_episode_rate'))}"
                f"). After the fix: back-and-forth {pooled('reversal_oscillation_rate', 'M2')} "
                f"of timesteps and {pooled('reversal_oscillating_episode_rate', 'M2')} of "
                f"episodes; sign rule {pooled('oscillation_rate', 'M2')} and "
                f"{pooled('oscillating_episode_rate', 'M2')}; mean |Δω| "
                f"{pooled('mean_abs_delta_omega', 'M1')} → "
                f"{pooled('mean_abs_delta_omega', 'M2')} rad/s. The option choice took the "
                f"{', '.join(sorted(set(chosen)))} predicate for the detector "
                f"({', '.join(chosen)} by seed). Algorithm 5 gives a leaf the reduced-magnitude "
                "counterpart of its action, which turns the same way (|ω| 1.0 → 0.4): the sign "
                "rule cannot see that, the reversal rule and |Δω| can.")
            n1 = a["N1"]["mean"]
            if n1 is not None:
                leaves = float(np.mean([e["fix"].get("n_leaves", {}).get("before", (e["fix"]["N1"]
                                                                                   + 1) // 2)
                                        for e in entries]))
                share = float(np.mean(slowed)) / leaves if leaves else 0.0
                text += (f" The fix slowed {np.mean(slowed):.0f} leaves on average, "
                         f"{100 * share:.0f}% of the trees' {leaves:.0f} leaves ("
                         + ("most of them: the edit slows the tree's turning wherever it turns, "
                            "not a few nodes" if share > 0.5 else "a minority of them")
                         + f"; paper: N+ {paper['N+']} of {paper['N1']:,} nodes). By the same "
                         "reversal rule the expert turns back and forth in "
                         f"{pct(ex.get('reversal_oscillation_rate'))} of its `{row.scenario}` "
                         "timesteps: full-speed left-right alternation is how the PPO expert "
                         "drives, and the trees copy it.")
            out.append(text)
    return out
