"""The Table I report, drawn from the run's ``results.json`` data alone (:func:`write_report`),
so the README and figures can be rebuilt without re-running anything::

    from msviper_gym.experiments.table1.write import rebuild
    rebuild("reports/table1/indoor-15")
"""

from __future__ import annotations

import json
from collections.abc import Mapping
from pathlib import Path
from typing import Any

from msviper_gym.experiments.table1.config import LABELS, paper_row
from msviper_gym.experiments.table1.findings import (
    aggregate,
    capacity_to_reach,
    episode_info_measures,
    findings,
    paired_difference,
    size_curve_summary,
    sweep_summary,
)

__all__ = ["rebuild", "sweep_panels", "write_report"]


def rebuild(out: str | Path) -> None:
    """Rewrite the README and figures of the report in ``out`` from its ``results.json``."""
    out = Path(out)
    write_report(json.loads((out / "results.json").read_text()), out)


def sweep_panels(data: Mapping[str, Any], sweep: Mapping[str, Any],
                 agg: Mapping[str, Any]) -> list[dict[str, Any]]:
    """The capacity-sweep figure's panels: reward/ts and success against mean nodes, each
    method a curve with its t band over seeds, the expert a horizontal line with its band."""
    panels = []
    for key, ylabel, percent in (("reward_per_timestep", "reward/ts (test)", False),
                                 ("success_rate", "success (test, %)", True)):
        curves = {}
        for m, caps in sweep.items():
            if not caps:
                continue
            order = sorted(caps, key=int)
            curves[LABELS[m]] = (
                [caps[c]["nodes"]["mean"] for c in order],
                [caps[c][key]["mean"] for c in order],
                [caps[c][key]["lo"] for c in order],
                [caps[c][key]["hi"] for c in order],
            )
        e = agg["expert"][key]
        panels.append({"ylabel": ylabel, "curves": curves, "percent": percent,
                       "lines": {"Expert NN": (e["mean"], e["lo"], e["hi"])}})
    return panels


def _analysis_link(out: Path, env_id: str) -> str | None:
    """The hand-written ``ANALYSIS.md`` of this report: in ``out``, else the parent folder's
    when that folder's report is of the same env (a variant of the same table)."""
    if (out / "ANALYSIS.md").is_file():
        return "ANALYSIS.md"
    parent = out.parent / "results.json"
    if (out.parent / "ANALYSIS.md").is_file() and parent.is_file():
        try:
            same = json.loads(parent.read_text())["config"]["env_id"] == env_id
        except (OSError, ValueError, KeyError, TypeError):
            same = False
        if same:
            return "../ANALYSIS.md"
    return None


def _sub_reports(out: Path) -> list[str]:
    """Links to the Table I reports in the subfolders of ``out`` (other envs or experts)."""
    links = []
    for sub in sorted(p for p in out.iterdir() if p.is_dir()) if out.is_dir() else ():
        if not ((sub / "README.md").is_file() and (sub / "results.json").is_file()):
            continue
        try:
            data = json.loads((sub / "results.json").read_text())
            what = f" (`{data['config']['env_id']}`, expert `{data['expert']['path']}`)"
        except (OSError, ValueError, KeyError, TypeError):
            continue
        links.append(f"[`{sub.name}/`]({sub.name}/README.md){what}")
    return links


def _final_share_text(data: Mapping[str, Any], methods: list[str], seeds: list[str]) -> str:
    """What share of the selected trees' D' came from the final stage, per method (mean over
    seeds; from each selected iteration's recorded draw), when the run has earlier stages."""
    earlier = data["scenarios"][:-1]
    shares = []
    for m in methods:
        values = []
        for s in seeds:
            e = data["per_seed"][s][m]
            history, best = e.get("history"), e.get("best_index")
            stages = (history[best].get("stages")
                      if history and best is not None and 0 <= best < len(history) else None)
            if not stages:
                break
            drawn = [float(st.get("drawn") or 0) for st in stages]
            final = sum(d for d, st in zip(drawn, stages, strict=True)
                        if st.get("scenario") == data["final_stage"])
            values.append(final / sum(drawn) if sum(drawn) else 0.0)
        else:
            shares.append(f"{LABELS[m]} {sum(values) / len(values):.0%}")
    if not earlier or not shares:
        return ""
    return (f" The selected trees themselves were fit on D' with these shares of "
            f"`{data['final_stage']}` rows (mean over seeds; the rest from "
            + ", ".join(f"`{s}`" for s in earlier) + "): " + ", ".join(shares)
            + ". Comparing tree sizes along a run compares those states more than the methods.")


def _preset_value(data: Mapping[str, Any], key: str, methods: list[str]) -> Any:
    """The value of a preset setting the methods share (``None`` when they differ or the data
    has no presets)."""
    values = {repr(s.get(key)) for m, s in (data.get("presets") or {}).items() if m in methods}
    if len(values) != 1:
        return None
    return data["presets"][methods[0]].get(key)


def _distil_seconds(entry: Mapping[str, Any]) -> float | None:
    """The seconds a distillation's iterations took (their recorded wall times summed)."""
    history = entry.get("history")
    if not history:
        return None
    return float(sum(r.get("wall_time") or 0.0 for r in history))


def _iv(entry: Mapping[str, Any] | None, kind: str = "float", digits: int = 3) -> str:
    from msviper_gym.report import fmt_interval

    if not entry:
        return "n/a"
    return fmt_interval(entry.get("mean"), entry.get("lo"), entry.get("hi"), kind, digits)


def write_report(data: Mapping[str, Any], out: str | Path) -> None:
    """Write README.md, capacity_sweep.png/.csv and size_vs_samples.png/.csv into ``out``."""
    from msviper_gym import report
    from msviper_gym.report import fmt, markdown_table

    out = Path(out)
    c = data["config"]
    methods = list(c["methods"])
    seeds = list(data["per_seed"])
    final = data["final_stage"]
    agg = aggregate(data)
    sweep = sweep_summary(data)
    curves = size_curve_summary(data)
    r_ex = agg["expert"]["reward_per_timestep"]["mean"]

    lines = [f"# Table I on `{c['env_id']}`: expert vs "
             + " vs ".join(LABELS[m] for m in methods), ""]
    lines += ["Command:", "", "```", data.get("command") or "(library call: run_table1)", "```",
              ""]
    rel = _analysis_link(out, c["env_id"])
    if rel is not None:
        lines += [f"What the numbers mean against the paper's: [`{rel}`]({rel}).", ""]
    subs = _sub_reports(out)
    if subs:
        lines += ["Other Table I reports in this folder: " + "; ".join(subs) + ".", ""]
    paper = paper_row(c["env_id"])
    rows = paper.rows if paper is not None else {}
    infos = episode_info_measures(data)
    n_cv = _preset_value(data, "n_eval_episodes", methods)
    n_actions = data["expert"].get("n_actions")
    lines.append(
        f"Expert `{data['expert']['path']}`"
        + (f" ({n_actions} actions" if n_actions else "")
        + (f", env kwargs `{data['expert']['env_kwargs']}`" if data["expert"]["env_kwargs"]
           else ", the env's default action set") + (")" if n_actions else "")
        + f". Curriculum {' → '.join(f'`{s}`' for s in data['scenarios'])}; every policy "
        f"tested on the final stage `{final}` with {c['n_test_episodes']} held-out episodes "
        f"per seed (test seeds of `msviper_gym.seeds.test_seeds`, checked disjoint from every "
        f"training and selection episode); distillation seeds {', '.join(seeds)}."
    )
    lines += [
        "",
        f"Every method: the same budget of {c['budget']} expert-labelled trajectories, the "
        f"same capacity ({c['max_leaf_nodes']} leaves, at most {2 * c['max_leaf_nodes'] - 1} "
        "nodes), the same selection (every candidate scored on the same "
        + (f"{n_cv} " if n_cv else "")
        + "episodes of the final stage). These are **our defaults**, fixed before running; the paper gives none "
        "of N, M, n_s, n_cv or a capacity for Table I. Settings of each preset: "
        "`results.json` → `presets`.",
        "",
        "Intervals: **[t]** 95% t interval over the seeds (the unit that varies the whole "
        "pipeline; with 3 seeds t = 4.30, so wide); **[boot]** 95% bootstrap over the test "
        "episodes within each seed (seeds as strata, 2,000 resamples): the test noise of these "
        "trees only.",
        "",
        "## Results at the default capacity",
        "",
    ]
    headers = ["policy", "reward/ts [t]", "reward/ts [boot]", "% of expert", "success [t]",
               *[f"{k.replace('_', ' ')} [t]" for k in infos],
               "collision", "nodes", "depth", "episode time (s)", "paper reward/ts",
               "paper % of expert", "paper nodes", "paper depth"]
    p_ex = rows.get("expert", {}).get("reward_per_timestep")
    table = []
    for name in ("expert", *methods):
        a = agg[name]
        p = rows.get(name, {})
        r = a["reward_per_timestep"]["mean"]
        p_r = p.get("reward_per_timestep")
        table.append([
            LABELS[name],
            _iv(a["reward_per_timestep"]),
            _iv(a["reward_per_timestep"].get("boot")),
            fmt(r / r_ex if r_ex else None, "percent", 2) if name != "expert" else "100%",
            _iv(a["success_rate"], "percent", 2),
            *[_iv(a[f"mean_{k}"], "percent", 2) for k in infos],
            fmt(a["collision_rate"]["mean"], "percent", 2),
            fmt(a["nodes"]["mean"], "int"),
            fmt(a["depth"]["mean"], digits=1),
            fmt(a["episode_time"]["mean"], digits=2),
            fmt(p_r, digits=3 if p_r is not None and round(p_r, 2) != p_r else 2),
            fmt(p_r / p_ex if p_r is not None and p_ex else None, "percent", 2),
            fmt(p.get("nodes"), "int"),
            fmt(p.get("depth"), "int"),
        ])
    lines.append(markdown_table(headers, table))
    paper_text = (
        f"The paper's rows are its {paper.environment} row of Table I (its env, its expert, "
        "its reward: compare shares of the expert, not reward/ts); it has no VIPER, BC or "
        "ablation rows (n/a)." if paper is not None else
        f"The paper's Table I has no row for `{c['env_id']}` (n/a)."
    )
    info_text = "".join(
        f" {k.replace('_', ' ')}: the env's per-episode `{k}` at the episode's end, mean over "
        "the episodes of a seed, then over seeds." for k in infos)
    lines.append(
        "reward/ts: total reward over total steps of the test episodes of a seed, then the mean "
        f"over seeds.{info_text} {paper_text}"
    )
    lines += ["", "## What the numbers show", ""]
    lines += [f"- {t}" for t in findings(data, agg)]

    # ---- capacity sweep
    sweep_rows = []
    viper_depth = (data.get("presets") or {}).get("viper", {}).get("max_depth")
    if any(sweep.values()):
        report.plot_interval_curves(
            sweep_panels(data, sweep, agg), out / "capacity_sweep.png",
            title="Capacity sweep on the final stage (refit on each method's D'; bands: 95% t "
                  "over seeds)", xlabel="tree nodes (mean over seeds)", logx=True)
        lines += [
            "", "## Capacity sweep", "",
            "![reward/ts and success against nodes](capacity_sweep.png)", "",
            "**Protocol (a refit, not a re-run):** for each method and seed, the dataset D the "
            f"method collected at the default capacity ({c['max_leaf_nodes']} leaves) up to its "
            "selected iteration; D' drawn from it exactly as that iteration drew it (the "
            "method's stage weights, sample size, hold-out, weights and seed); CART refit at each "
            "capacity"
            + (f" (VIPER keeps its depth cap of {viper_depth})" if viper_depth else "")
            + "; each tree tested on the same held-out "
            f"episodes. At {c['max_leaf_nodes']} leaves the refit *is* the selected tree "
            "(checked node for node). What it does not measure: how DAgger's data would change "
            "with smaller or larger students, or a different selection among iterations.",
            "",
        ]
        caps = sorted({cap for m in sweep.values() for cap in m}, key=int)
        headers = ["method", *[f"{cap} leaves" for cap in caps]]
        for m in methods:
            sweep_rows.append([LABELS[m], *[
                f"{_iv(sweep[m][cap]['reward_per_timestep'])}<br>"
                f"{fmt(sweep[m][cap]['success_rate']['mean'], 'percent', 2)} success, "
                f"{fmt(sweep[m][cap]['nodes']['mean'], 'int')} nodes"
                if cap in sweep[m] else "n/a" for cap in caps]])
        lines.append(markdown_table(headers, sweep_rows))
        lines.append("Cells: reward/ts [95% t over seeds], mean success, mean nodes.")
        if "msviper" in methods and "ssviper" in methods:
            lines += ["", "**At equal capacity, is MSVIPER ≥ SSVIPER?** MSVIPER − SSVIPER "
                      "reward/ts, paired by seed:", ""]
            diff_rows = []
            for cap in caps:
                if cap not in sweep["msviper"] or cap not in sweep["ssviper"]:
                    continue
                d = paired_difference(data, "msviper", "ssviper", capacity=cap)
                ds = paired_difference(data, "msviper", "ssviper", "success_rate", capacity=cap)
                diff_rows.append([cap, _iv(d), _iv(d.get("boot")), f"{d['wins']}/{d['n']}",
                                  _iv(ds, "percent", 2)])
            lines.append(markdown_table(
                ["leaves", "Δ reward/ts [t]", "Δ reward/ts [boot]", "seeds MSVIPER higher",
                 "Δ success [t]"], diff_rows))
        target = 0.9 * r_ex
        lines += ["", f"**Capacity needed to reach 90% of the expert's reward/ts** "
                  f"({target:.3f}):", ""]
        reach_rows = []
        for m in methods:
            rr = capacity_to_reach(sweep, m, target)
            reach_rows.append([LABELS[m],
                               fmt(rr["mean_reaches"], "int") if rr["mean_reaches"]
                               else "none of the sweep",
                               fmt(rr["lower_bound_reaches"], "int")
                               if rr["lower_bound_reaches"] else "none of the sweep"])
        lines.append(markdown_table(["method", "mean reaches it at (leaves)",
                                     "lower t bound reaches it at (leaves)"], reach_rows))
        csv_rows = []
        for m in methods:
            for s in seeds:
                for cap, e in sorted(data["per_seed"][s][m].get("sweep", {}).items(),
                                     key=lambda kv: int(kv[0])):
                    csv_rows.append([m, s, cap, e["nodes"], e["depth"],
                                     e["reward_per_timestep"], e["success_rate"],
                                     e["collision_rate"]])
        report.write_csv(out / "capacity_sweep.csv",
                         ("method", "seed", "max_leaf_nodes", "nodes", "depth",
                          "reward_per_timestep", "success_rate", "collision_rate"), csv_rows)

    # ---- tree size against final-stage samples
    if not any(curves.values()):
        lines += ["", "## Tree size against samples, on the same final-stage states", "",
                  f"No method collected {min(c['curve_samples'])} `{final}` samples in every "
                  "seed, the smallest count of `curve_samples`: no curve to draw.", ""]
    else:
        panel_curves = {}
        for m in methods:
            pts = curves[m]
            if not pts:
                continue
            xs = list(pts)
            panel_curves[LABELS[m]] = (xs, [pts[n]["mean"] for n in xs],
                                       [pts[n]["lo"] for n in xs], [pts[n]["hi"] for n in xs])
        report.plot_interval_curves(
            [{"ylabel": "nodes (CART grown to purity)", "curves": panel_curves}],
            out / "size_vs_samples.png",
            title=f"Tree size against {final} samples: the same fit for every method",
            xlabel=f"expert-labelled {final} samples drawn from the method's D", logx=True)
        lines += [
            "", "## Tree size against samples, on the same final-stage states", "",
            "![tree size against samples](size_vs_samples.png)", "",
            f"Every point: CART grown to purity (no capacity, no weights: the same fit for every "
            f"method) on n `{final}`-stage rows drawn from the D the method collected, mean over "
            "seeds with the 95% t band (a point needs every seed to have n such rows). Only "
            f"the `{final}` states each method's rollouts visited differ."
            + _final_share_text(data, methods, seeds),
            "",
        ]
        ns = sorted({n for m in curves.values() for n in m})
        rows = [[LABELS[m], *[_iv(curves[m].get(n), "int") if n in curves[m] and
                              curves[m][n]["n"] == len(seeds) else "n/a" for n in ns]]
                for m in methods]
        lines.append(markdown_table(["method", *[f"n = {n}" for n in ns]], rows))
        csv_rows = [[m, s, p["samples"], p["nodes"], p["depth"]]
                    for m in methods for s in seeds
                    for p in data["per_seed"][s][m].get("size_curve", [])]
        report.write_csv(out / "size_vs_samples.csv",
                         ("method", "seed", "samples", "nodes", "depth"), csv_rows)
        lines.append("Nodes [95% t over seeds]. Final-stage rows in each method's D (mean over "
                     "seeds): " + ", ".join(
                         f"{LABELS[m]} {sum(data['per_seed'][s][m]['final_stage_rows'] for s in seeds) / len(seeds):,.0f}"
                         for m in methods) + ".")

    # ---- per seed
    lines += ["", "## Per seed", ""]
    seed_rows = []
    for s in seeds:
        for name in ("expert", *methods):
            e = data["per_seed"][s][name]
            seed_rows.append([s, LABELS[name], fmt(e["reward_per_timestep"]),
                              fmt(e["success_rate"], "percent", 2),
                              *[fmt(e.get(f"mean_{k}"), "percent", 2) for k in infos],
                              fmt(e["collision_rate"], "percent", 2),
                              fmt(e.get("nodes"), "int"), fmt(e.get("depth"), "int"),
                              fmt(e.get("best_index"), "int"),
                              fmt(e.get("total_samples"), "int"),
                              fmt(_distil_seconds(e), digits=0)])
    lines.append(markdown_table(["seed", "policy", "reward/ts", "success",
                                 *[k.replace("_", " ") for k in infos], "collision", "nodes",
                                 "depth", "selected iteration (from 0)", "samples in D",
                                 "distil time (s)"], seed_rows))
    lines.append("distil time: the sum of the run's iteration times (rollouts, fit, selection "
                 "trials), so a resumed run reports the time its iterations took when they ran.")
    lines += ["", "## Settings", ""]
    settings = [[k, f"`{v}`"] for k, v in c.items()]
    settings.append(["expert fingerprint", f"`{data['expert']['fingerprint']}`"])
    settings.append(["test seeds", "; ".join(
        f"seed {s}: {r['_seeds']['test_seeds'][0]} … {r['_seeds']['test_seeds'][1]}"
        for s, r in data["per_seed"].items())])
    lines.append(markdown_table(["setting", "value"], settings, align=["l", "l"]))
    lines += [
        "",
        (f"Wall time of this invocation: {data['wall_time']:.0f} s"
         + (" (resumed: every distillation and test read back from `runs/`)"
            if c.get("resume") else "")
         + f" on {data.get('machine', 'n/a')}; the distillation iterations took "
         f"{sum(_distil_seconds(data['per_seed'][s][m]) or 0 for s in seeds for m in methods):.0f}"
         " s in all when they ran."),
        "",
        "Files: `results.json` (every measure and test episode, per seed), "
        "`capacity_sweep.png`/`.csv`, `size_vs_samples.png`/`.csv`, `trees/seed<S>-<method>.json` "
        "(the selected trees, `DecisionTree.load`). The run directories with the datasets "
        "(`runs/`) are not committed.",
        "",
    ]
    report.write_text(out / "README.md", "\n".join(lines))
