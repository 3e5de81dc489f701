"""Writing Table II's report: ``results.json``, ``README.md`` and the trees (through
:mod:`msviper_gym.report`, like every report)."""

from __future__ import annotations

import json
import os
import platform
from collections.abc import Mapping, Sequence
from dataclasses import asdict
from datetime import datetime
from pathlib import Path
from typing import TYPE_CHECKING, Any

import numpy as np

from msviper_gym.experiments.table2.findings import analysis, row_values
from msviper_gym.experiments.table2.rows import PAPER_TABLE2, ROWS, TAIL_STEPS
from msviper_gym.experiments.table2.text import options_text, pct
from msviper_gym.report import (
    display_path,
    fmt,
    fmt_summary,
    markdown_table,
    write_gzip_text,
    write_json,
)
from msviper_gym.seeds import (
    TABLE2_DETECTION,
    TABLE2_HELDOUT,
    TABLE2_STRIDE,
    detection_seeds,
    heldout_seeds,
)

if TYPE_CHECKING:
    from msviper_gym.experiments.table2.config import Table2Result

__all__ = ["load_result", "readme_text", "rewrite_report", "write_report"]


def _table(headers: Sequence[str], rows: Sequence[Sequence[Any]]) -> str:
    return markdown_table(headers, rows).rstrip("\n")


#: What each measure of the report is (the README's list).
_MEASURES: dict[str, str] = {
    "freezing_rate": "the paper's freezing: share of episodes that time out without success "
                     "or collision (\"% of trials where freezing occurs\")",
    "stall_rate": "no translation for 3 s: share of episodes with 30 consecutive steps (dt = "
                  "0.1 s) whose linear speed is below 5% of v_max, whatever the outcome",
    "reversal_oscillation_rate": "turning back and forth (ours; the oscillation row's target): "
                                 "share of timesteps inside two turn reversals of |Δω| ≥ ω_max "
                                 "(1.5 rad/s) within 10 steps (1 s)",
    "reversal_oscillating_episode_rate": "share of episodes with any back-and-forth turning "
                                         "(the reversal rule)",
    "oscillation_rate": "C_osc, first form, with the authors' 5-action sign rule: share of "
                        "timesteps inside windows whose first two turns agree, last two agree "
                        "and the pairs are of opposite sign",
    "oscillating_episode_rate": "share of episodes with any 5-action sign-rule window (the "
                                "efficiency section's \"% of trials where oscillation occurs\")",
    "mean_abs_delta_omega": "C_osc, second form: mean |ω_t − ω_{t−1}| of the executed angular "
                            "velocity (rad/s), per episode, averaged",
}

#: The per-scenario measures (key, label).
_SIDE_MEASURES = (("success_rate", "success"), ("collision_rate", "collision"),
                  ("freezing_rate", "freezing (paper)"), ("stall_rate", "stall ≥ 3 s"),
                  ("reversal_oscillation_rate", "back-and-forth (steps)"),
                  ("reversal_oscillating_episode_rate", "back-and-forth (episodes)"),
                  ("oscillation_rate", "sign rule (steps)"),
                  ("oscillating_episode_rate", "sign rule (episodes)"),
                  ("mean_abs_delta_omega", "mean |Δω| (rad/s)"))


def _capacity() -> str:
    from msviper_gym.distill.presets import PRESETS

    cap = PRESETS["msviper"].get("max_leaf_nodes")
    return "no limit on the" if cap is None else f"{cap}"


def _mean(values: Sequence[Any]) -> float | None:
    known = [float(v) for v in values if v is not None]
    return float(np.mean(known)) if known else None


def _fmt_measure(metric: str, value: Any) -> str:
    return fmt(value, digits=3) if metric == "mean_abs_delta_omega" else pct(value)


def _ci(d: Mapping[str, Any] | None, metric: str) -> str:
    """``value [lo, hi]`` of a pooled or t-interval summary (the exact binomial interval where
    the summary has one)."""
    if not d:
        return "n/a"
    value = d.get("value", d.get("mean"))
    if value is None:
        return "n/a"
    if d.get("exact"):
        d = {**d, "lo": d["exact"]["lo"], "hi": d["exact"]["hi"]}
    if metric == "int":  # a count: the interval clipped at 0
        return f"{value:.0f} [{max(d['lo'], 0.0):.0f}, {d['hi']:.0f}]"
    f = (lambda v: fmt(v, digits=3)) if metric == "mean_abs_delta_omega" else pct
    return f"{f(value)} [{f(d['lo'])}, {f(d['hi'])}]"


def _pooled_n(result: Table2Result) -> str:
    for a in result.aggregate.values():
        if a.get("pooled"):
            return f"{next(iter(a['pooled'].values()))['n_episodes']:,}"
    return "n/a"


def _main_rows(result: Table2Result) -> list[list[Any]]:
    c, agg = result.config, result.aggregate
    rows: list[list[Any]] = []
    for r in c.rows:
        per_seed = result.per_seed[r]
        n_plus = ", ".join("n/a" if not e.get("fix") else str(e["fix"]["N+"])
                           for _, e in sorted(per_seed.items()))
        for label, a in agg.items():
            if label.split(":", 1)[0] != r:
                continue
            metric = a.get("metric") or label.split(":", 1)[-1]
            pooled = a.get("pooled") or {}
            ints = a.get("intervals") or {}
            target = pooled.get(metric) or {}
            succ = pooled.get("success_rate") or {}
            kind = "float" if metric == "mean_abs_delta_omega" else "percent"
            rows.append([
                r if ":" not in label else "", f"`{metric}`" + (" (target)" if ":" not in label
                                                                 else ""),
                f"{c.n_s(ROWS[r]):,}", fmt_summary(a["N1"], "int"), n_plus,
                _ci(ints.get("N+"), "int") if ints else fmt_summary(a["N+"], "int"),
                _ci(target.get("M1"), metric) if target else fmt_summary(a["M1"], kind),
                _ci(target.get("M2"), metric) if target else fmt_summary(a["M2"], kind),
                _ci(target.get("cut"), "cut") if target else fmt_summary(a["cut"], "percent"),
                fmt_summary(a["e_O"], digits=4), fmt_summary(a["e_R"], digits=2),
                (f"{_ci(succ.get('M1'), 'rate')} → {_ci(succ.get('M2'), 'rate')}" if succ else
                 f"{fmt_summary(a['success_before'], 'percent')} → "
                 f"{fmt_summary(a['success_after'], 'percent')}"),
            ])
    for name, p in PAPER_TABLE2.items():
        rows.append([f"**paper** — {name}", f"{name} %", f"{p['n_s']:,}", p["N1"], p["N+"],
                     p["N+"], f"{100 * p['M1']:.0f}%", f"{100 * p['M2']:.0f}%",
                     f"{100 * (p['M1'] - p['M2']) / p['M1']:.0f}%", p["e_O"], p["e_R"], "n/a"])
    return rows


def _locality(result: Table2Result) -> list[str]:
    """How many nodes and leaves each fix touched, against the paper's 12 of 319 and 11 of
    1,429 nodes."""
    out = []
    for r in result.config.rows:
        fixes = [(s, e["fix"]) for s, e in sorted(result.per_seed[r].items()) if e.get("fix")]
        if not fixes:
            out.append(f"`{r}`: no fix changed a node.")
            continue
        paper = PAPER_TABLE2[ROWS[r].paper]
        shares = [f["N+"] / f["N1"] for _, f in fixes]
        per = "; ".join(
            f"seed {s}: N+ {f['N+']} of {f['N1']} nodes ({100 * f['N+'] / f['N1']:.1f}%; "
            f"{len(f['nodes_changed'])} changed, {len(f['nodes_added'])} added)"
            for s, f in fixes)
        out.append(
            f"`{r}`: {per}; mean {100 * float(np.mean(shares)):.1f}% of the tree. The paper: "
            f"N+ {paper['N+']} of {paper['N1']:,} nodes "
            f"({100 * paper['N+'] / paper['N1']:.1f}%).")
    return out


def write_report(result: Table2Result, expert_path: Path, expert: Any,
                  fixed: Mapping[tuple[str, int], tuple[Any, Any, list[int]]]) -> None:
    """Write ``results.json``, ``README.md`` and ``trees/`` of ``result`` into its folder."""
    from msviper_gym.tree import export_graphviz

    c, out = result.config, result.out
    trees_dir = out / "trees"
    trees_dir.mkdir(exist_ok=True)
    for (row_name, seed), (original, tree, highlight) in fixed.items():
        stem = f"{row_name}-seed{seed}"
        write_gzip_text(trees_dir / f"{stem}-original.json.gz", json.dumps(original.to_dict()))
        write_gzip_text(trees_dir / f"{stem}-fixed.json.gz", json.dumps(tree.to_dict()))
        write_gzip_text(trees_dir / f"{stem}-fixed.dot.gz",
                  export_graphviz(tree, highlight=highlight, node_ids=True,
                                  graph_name=stem.replace("-", "_").replace("+", "_")))
    fingerprint = expert.fingerprint() if hasattr(expert, "fingerprint") else None
    expert_path = display_path(expert_path)
    payload = {
        "command": result.command,
        "config": asdict(c),
        "curriculum": result.curriculum,
        "rows": {r: asdict(ROWS[r]) for r in c.rows},
        "expert": {"path": str(expert_path), "fingerprint": fingerprint,
                   "per_scenario": result.expert},
        "seed_ranges": {
            "detection": {s: [detection_seeds(s, 1).start,
                              detection_seeds(s, c.n_detection_episodes).stop - 1]
                          for s in c.seeds},
            "heldout": {s: [heldout_seeds(s, 1).start,
                            heldout_seeds(s, max(c.n_test_episodes, c.n_side_episodes,
                                                 c.n_expert_episodes)).stop - 1]
                        for s in c.seeds},
        },
        "per_seed": result.per_seed,
        "aggregate": result.aggregate,
        "paper": PAPER_TABLE2,
        "findings": result.findings,
        "wall_time": result.wall_time,
        "created": datetime.now().isoformat(timespec="seconds"),
        "machine": {"python": platform.python_version(), "platform": platform.platform(),
                    "cpus": os.cpu_count()},
    }
    write_json(out / "results.json", payload, indent=1)
    (out / "README.md").write_text(readme_text(result, expert_path, fingerprint, fixed),
                                   encoding="utf-8")


def readme_text(result: Table2Result, expert_path: Path, fingerprint: str | None,
                fixed: Mapping[tuple[str, int], Any]) -> str:
    """README.md of ``result``."""
    c = result.config
    seeds = ", ".join(map(str, c.seeds))
    lines = ["# Table II: tree modification for indoor navigation (freezing, oscillation)", ""]
    lines += ["Command:", "", "```", result.command or "(library call: run_table2)", "```", ""]
    lines += [
        f"Expert: `{expert_path}` (fingerprint `{fingerprint}`). Env `{c.env_id}`, curriculum "
        + " → ".join(f"`{s}`" for s in result.curriculum)
        + f". Distillation seeds {seeds}; the `msviper` preset (DAgger per stage, linear stage "
        "weights, selection on the final stage) at its default capacity (at most "
        f"{_capacity()} leaves) with "
        + (f"a budget of {c.budget} expert-labelled trajectories (M = {c.n_trajectories}, "
           "N = budget / (M × |E|) per stage)" if c.n_iter is None else
           f"N = {c.n_iter} iterations per stage of M = {c.n_trajectories} trajectories")
        + f", n_cv = {c.n_eval_episodes} and the paper's n_s per row. "
        f"Options chosen on {c.n_detection_episodes} detection episodes, everything below "
        f"measured on held-out episodes ({c.n_test_episodes} in the fix scenario). Wall time "
        f"{result.wall_time / 60:.1f} min on {os.cpu_count()} CPUs.",
        "",
        "Rows:",
        "",
    ]
    for r in c.rows:
        row = ROWS[r]
        lines.append(
            f"- `{r}`: fixed in `{row.scenario}`; tree distilled over E = "
            + " → ".join(f"`{s}`" for s in row.scenarios(result.curriculum))
            + f", n_s = {c.n_s(row):,}"
            + (" (the curriculum plus the stress stage in which freezing shows)"
               if row.extra_scenarios else " (the curriculum only)") + "."
        )
    # main table
    lines += ["", f"## Table II (held-out episodes of {len(c.seeds)} seed"
              f"{'s' if len(c.seeds) > 1 else ''}, 95% intervals; the paper beside)", ""]
    lines.append(_table(
        ["row", "measure", "n_s", "N1", "N+ (per seed)", "N+ [95% CI]", "M1 (initial)",
         "M2 (modified)", "cut", "e_O", "e_R", "success before → after"],
        _main_rows(result)))
    lines += [
        "",
        f"M1, M2, cut and success: pooled over the {_pooled_n(result)} held-out episodes of all "
        "seeds (before and after on the same reset seeds). Intervals are 95%: for an episode "
        "rate's M1 and M2 (and success) the exact Clopper-Pearson binomial interval; for a "
        "share of timesteps, the mean |Δω| and every cut a paired bootstrap (episodes "
        "resampled within each seed, 2,000 resamples, seeded; a cut's bootstrap interval is "
        "degenerate, [100%, 100%], when no episode has the event after the fix, so read it "
        "with M2's exact interval). N1, N+: mean over "
        f"seeds with a Student-t 95% interval ({len(c.seeds) - 1} degree"
        f"{'s' if len(c.seeds) != 2 else ''} of freedom: wide; clipped at 0). e_O, "
        "e_R: mean over seeds of each tree's own (|M2 − M1| / M1) / N+ and "
        "(|M2 − M1| / M1) / (N+ / N1); they use |M2 − M1|, so they are positive also where a "
        "metric rose (cut < 0). cut = (M1 − M2) / M1. N+ counts changed and added nodes (a leaf "
        "split by Algorithm 5 counts 3). The paper's rows are one tree each.",
        "",
        "The measures (all from the executed actions of the held-out episodes):",
        "",
        *[f"- `{m}`: {_MEASURES[m]}" for m in _MEASURES],
        "",
        "## How local the fixes are",
        "",
    ]
    lines += [f"- {t}" for t in _locality(result)]
    lines += [
        "",
        "## What the numbers show",
        "",
    ]
    lines += [f"- {t}" for t in result.findings]
    # options
    lines += ["", "## Options: how they were chosen", "",
              "Each row tries a grid of the plugins' documented options (freezing: `stop_actions` "
              "∈ {the stop action, every zero-linear action}, the static test `m_a` = 0 / `m_a` = "
              "2 / `rule=\"forced\"`, `right_action`/`left_action` ∈ {pure rotations (Alg. 3), "
              "slow full turns, slow gentle turns}; oscillation: `n_e` ∈ "
              f"{list(c.oscillation_detection_episodes)}, the predicate F_O with its window L ∈ "
              "{the sign rule with L = 5, the sign rule with L = 10, the reversal rule with "
              "L = 10}, `z` ∈ {false, true}), measures every candidate on the detection episodes of the fix "
              f"scenario and of `{result.curriculum[-1]}` (the final curriculum stage), keeps "
              f"those that change a node and lose at most {100 * c.max_success_drop:.0f} points "
              "of success in either, and takes the lowest target metric (ties: fewer N+). "
              "Nothing about the held-out episodes enters the choice.", ""]
    opt_rows = []
    for r in c.rows:
        for s, e in sorted(result.per_seed[r].items()):
            base = e["detection_baseline"]["fix_scenario"]
            if e.get("fix") is None:
                opt_rows.append([r, s, "none changes a node", "n/a", "n/a", "n/a"])
                continue
            pick = e["candidates"][e["chosen"]]
            opt_rows.append([
                r, s, f"`{options_text(e['fix']['options'])}`"
                + (f", n_e = {pick['n_episodes']}" if pick["n_episodes"] else ""),
                f"{pct(base[e['target_metric']])} → {pct(pick['target'])}",
                f"{pct(base['success_rate'])} → {pct(pick['success'])}",
                "yes" if e["chosen_kept_success"] else "**no**",
            ])
    lines.append(_table(["row", "seed", "chosen options", "target (detection seeds)",
                         "success (detection seeds)", "kept success"], opt_rows))
    lines += ["", "Every candidate's detection-seed numbers are in `results.json` "
              "(`per_seed.<row>.<seed>.candidates`)."]
    # where it arises
    lines += ["", "## Where the behaviours arise (held-out episodes, every scenario)", "",
              f"Expert: {c.n_expert_episodes} episodes per scenario; trees: {c.n_side_episodes} "
              "per scenario, before → after the row's fix, mean over seeds.", ""]
    scen = list(result.expert)
    hdr = ["policy", "measure", *[f"`{s}`" for s in scen]]
    body = []
    for key, label in _SIDE_MEASURES:
        body.append(["expert", label, *[_fmt_measure(key, result.expert[s].get(key))
                                        for s in scen]])
    for r in c.rows:
        per = [e["per_scenario"] for e in result.per_seed[r].values() if e.get("per_scenario")]
        if not per:
            continue
        for key, label in _SIDE_MEASURES:
            cells = []
            for s in scen:
                b = _mean([p[s]["before"].get(key) for p in per])
                a = _mean([p[s]["after"].get(key) for p in per])
                cells.append(f"{_fmt_measure(key, b)} → {_fmt_measure(key, a)}")
            body.append([f"tree `{r}`", label, *cells])
    lines.append(_table(hdr, body))
    # anatomy
    lines += ["", "## What the behaviours look like", ""]
    for r in c.rows:
        entries = [e for e in result.per_seed[r].values() if e.get("anatomy")]
        if not entries:
            continue
        if ROWS[r].behaviour == "freezing":
            an_rows = []
            for s, e in sorted(result.per_seed[r].items()):
                if not e.get("anatomy"):
                    continue
                for part in ("before", "after"):
                    a = e["anatomy"][part]
                    an_rows.append([
                        s, part, f"{a['n_frozen']} / {a['n_episodes']}", a["n_dithering"],
                        pct(a["stop_share"]), pct(a["zero_linear_share"]),
                        pct(a["flip_share"]), pct(a["oscillating_share"]),
                        a.get("n_leaves_in_tails", "n/a"),
                        pct(a.get("share_of_tail_leaves_flagged_by_paper_defaults")),
                        pct(a.get("share_of_tail_leaves_flagged_by_chosen")),
                    ])
            lines += [f"`{r}`: the frozen held-out episodes in `{ROWS[r].scenario}`, last "
                      f"{TAIL_STEPS} steps (stop leaves in the trees: "
                      + ", ".join(f"seed {s}: {e['anatomy']['n_stop_leaves']} of "
                                  f"{e['anatomy']['n_leaves']} leaves"
                                  for s, e in sorted(result.per_seed[r].items())
                                  if e.get("anatomy")) + ").", ""]
            lines.append(_table(["seed", "tree", "frozen", "dithering", "stop action",
                                 "zero-linear", "direction flips", "in oscillation windows",
                                 "leaves visited", "flagged by paper defaults",
                                 "flagged by chosen options"], an_rows))
            lines.append("")
        else:
            an_rows = []
            for s, e in sorted(result.per_seed[r].items()):
                if not e.get("anatomy"):
                    continue
                a = e["anatomy"]
                for rule, prefix in (("sign", ""), ("reversal", "reversal_")):
                    if f"{prefix}before" not in a:
                        continue
                    b4, af = a[f"{prefix}before"], a[f"{prefix}after"]
                    an_rows.append([s, rule, b4["oscillating_steps"], pct(b4["share_at_nodes"]),
                                    af["oscillating_steps"], pct(af["share_at_nodes"]),
                                    pct(af["share_slow_turns"]), a["n_slowed_leaves"],
                                    a["n_split"]])
            lines += [f"`{r}`: oscillating held-out steps in `{ROWS[r].scenario}`, by each "
                      "rule (sign: the authors' 5-action rule; reversal: turning back and "
                      "forth).", ""]
            lines.append(_table(["seed", "rule", "steps before", "at flagged leaves",
                                 "steps after", "at slowed leaves", "with slowed turn",
                                 "leaves slowed", "of them split"], an_rows))
            lines.append("")
    ex = {s: result.expert[s].get("freeze_anatomy") for s in scen
          if result.expert[s].get("freeze_anatomy")}
    if ex:
        lines.append("The expert's frozen episodes: " + "; ".join(
            f"`{s}`: {a['n_frozen']} of {a['n_episodes']} frozen, {a['n_dithering']} dithering, "
            f"stop action {pct(a['stop_share'])} of their last {TAIL_STEPS} steps"
            for s, a in ex.items()) + ".")
    lines += ["", "## Analysis", ""]
    lines += analysis(result)
    # per seed
    lines += ["", "## Per seed", ""]
    ps_rows = []
    for r in c.rows:
        for s, e in sorted(result.per_seed[r].items()):
            f = e.get("fix")
            v = row_values(e)
            ps_rows.append([r, s, e["tree_nodes"], e["tree_depth"], e["best_index"],
                            f"{e['fit_seconds']:.0f}", "n/a" if not f else f["N2"],
                            "n/a" if not f else f["N+"], pct(v["M1"]), pct(v["M2"]),
                            fmt(v["e_O"], digits=4), fmt(v["e_R"], digits=2),
                            f"{pct(v['success_before'])} → {pct(v['success_after'])}",
                            f"{pct(v['collision_before'])} → {pct(v['collision_after'])}"])
    lines.append(_table(["row", "seed", "N1", "depth", "selected iteration", "distil (s)", "N2",
                         "N+", "M1", "M2", "e_O", "e_R", "success", "collision"], ps_rows))
    lines += ["", "## Files", "",
              "- `results.json`: every number above, every candidate tried, the settings, the "
              "seed ranges.",
              "- `trees/<row>-seed<s>-original.json.gz` / `-fixed.json.gz`: the distilled tree "
              "and its fixed copy, gzip-compressed (`DecisionTree.from_dict(json.load(gzip.open"
              "(path)))`; `gunzip` gives a file for `DecisionTree.load` and `msviper fix`).",
              "- `trees/<row>-seed<s>-fixed.dot.gz`: the fixed tree in Graphviz DOT with the "
              "changed and added nodes drawn with a thick red border "
              "(`zcat file.dot.gz | dot -Tsvg > tree.svg`).",
              "- `python -m msviper_gym.experiments.table2 --rewrite-report DIR` rebuilds the "
              "summaries, intervals and this README from `results.json` alone (no episode is "
              "run).", ""]
    lines += ["Seeds: detection episodes of distillation seed s are reset with "
              f"{TABLE2_DETECTION.start} + {TABLE2_STRIDE}·s + k, held-out ones with "
              f"{TABLE2_HELDOUT.start} + {TABLE2_STRIDE}·s + k; both are checked disjoint from every "
              "training and selection episode of the distillation. The expert is measured on "
              f"the held-out seeds of seed {c.seeds[0]}.", ""]
    return "\n".join(lines)


def load_result(out: str | Path) -> tuple[Table2Result, Path, str | None, dict[str, Any]]:
    """A run's :class:`~msviper_gym.experiments.table2.config.Table2Result` read back from its
    ``results.json``, with the expert's path and fingerprint and the whole payload."""
    from msviper_gym.experiments.table2.config import Table2Config, Table2Error, Table2Result

    out = Path(out)
    path = out / "results.json"
    try:
        data = json.loads(path.read_text(encoding="utf-8"))
    except (OSError, ValueError) as exc:
        raise Table2Error(f"cannot read the report's results {path}: {exc}") from None
    settings = {k: tuple(v) if isinstance(v, list) else v for k, v in data["config"].items()}
    result = Table2Result(
        config=Table2Config(**settings), out=out, curriculum=list(data["curriculum"]),
        per_seed={r: {int(s): e for s, e in seeds.items()}
                  for r, seeds in data["per_seed"].items()},
        expert=data["expert"]["per_scenario"], wall_time=float(data.get("wall_time") or 0.0),
        command=data.get("command") or "",
    )
    return result, Path(data["expert"]["path"]), data["expert"].get("fingerprint"), data


def rewrite_report(out: str | Path) -> Table2Result:
    """Recompute the summaries, findings and README of a finished run from its
    ``results.json`` (no episode is run; the trees are left as they are)."""
    from msviper_gym.experiments.table2.findings import aggregate, findings

    result, expert_path, fingerprint, payload = load_result(out)
    result.aggregate = aggregate(result)
    result.findings = findings(result)
    payload["aggregate"] = result.aggregate
    payload["findings"] = result.findings
    payload["rendered"] = datetime.now().isoformat(timespec="seconds")
    write_json(result.out / "results.json", payload, indent=1)
    (result.out / "README.md").write_text(readme_text(result, expert_path, fingerprint, {}),
                                          encoding="utf-8")
    return result
