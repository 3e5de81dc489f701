"""Writing Table II's report: ``results.json``, ``README.md`` and the trees (through
:mod:`msviper_gym.report`, like every report)."""

from __future__ import annotations

import contextlib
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
from msviper_gym.report import fmt, fmt_summary, markdown_table, write_gzip_text, write_json
from msviper_gym.seeds import (
    TABLE2_DETECTION,
    TABLE2_HELDOUT,
    TABLE2_STRIDE,
    detection_seeds,
    heldout_seeds,
)

if TYPE_CHECKING:
    from msviper_gym.experiments.table2.config import Table2Result

__all__ = ["readme_text", "write_report"]


def _table(headers: Sequence[str], rows: Sequence[Sequence[Any]]) -> str:
    return markdown_table(headers, rows).rstrip("\n")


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
    with contextlib.suppress(OSError, ValueError):  # shown relative to the working directory
        expert_path = expert_path.resolve().relative_to(Path.cwd().resolve())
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
    agg = result.aggregate
    seeds = ", ".join(map(str, c.seeds))
    lines = ["# Table II: tree modification for indoor navigation (freezing, oscillation)", ""]
    lines += ["Command:", "", "```", result.command or "(library call: run_table2)", "```", ""]
    lines += [
        f"Expert: `{expert_path}` (fingerprint `{fingerprint}`). Env `{c.env_id}`, curriculum "
        + " → ".join(f"`{s}`" for s in result.curriculum)
        + f". Distillation seeds {seeds}; MSVIPER preset with N = {c.n_iter}, M = "
        f"{c.n_trajectories}, n_cv = {c.n_eval_episodes} and the paper's n_s per row. "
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
    lines += ["", f"## Table II (mean ± std over {len(c.seeds)} seed"
              f"{'s' if len(c.seeds) > 1 else ''}; the paper beside)", ""]
    headers = ["row", "n_s", "N1", "N2", "N+", "M1 (initial)", "M2 (modified)", "cut", "e_O",
               "e_R", "success before → after", "collision before → after"]
    rows = []
    for r in c.rows:
        labels = [r]
        if ROWS[r].behaviour == "oscillation":
            labels += [f"{r}:oscillating_episode_rate", f"{r}:mean_abs_delta_omega"]
        for label in labels:
            a = agg[label]
            kind = "float" if label.endswith("mean_abs_delta_omega") else "percent"
            metric = label.split(":", 1)[1] if ":" in label else \
                ("freezing_rate" if ROWS[r].behaviour == "freezing" else "oscillation_rate")
            rows.append([
                f"{r} — {metric}", f"{c.n_s(ROWS[r]):,}", fmt_summary(a["N1"], "int"),
                fmt_summary(a["N2"], "int"), fmt_summary(a["N+"], "int"), fmt_summary(a["M1"], kind),
                fmt_summary(a["M2"], kind), fmt_summary(a["cut"], "percent"), fmt_summary(a["e_O"], digits=4),
                fmt_summary(a["e_R"], digits=2),
                f"{fmt_summary(a['success_before'], 'percent')} → {fmt_summary(a['success_after'], 'percent')}",
                f"{fmt_summary(a['collision_before'], 'percent')} → {fmt_summary(a['collision_after'], 'percent')}",
            ])
    for name, p in PAPER_TABLE2.items():
        rows.append([f"**paper** — {name} %", f"{p['n_s']:,}", p["N1"], p["N2"], p["N+"],
                     f"{100 * p['M1']:.0f}%", f"{100 * p['M2']:.0f}%",
                     f"{100 * (p['M1'] - p['M2']) / p['M1']:.0f}%", p["e_O"], p["e_R"], "n/a",
                     "n/a"])
    lines.append(_table(headers, rows))
    lines += [
        "",
        "M: freezing_rate = share of episodes that time out without success or collision; "
        "oscillation_rate = share of timesteps inside oscillating 5-action windows (C_osc, first "
        "form; the detector's target metric); oscillating_episode_rate = share of episodes with "
        "any such window (the efficiency section's \"% of trials\"); mean_abs_delta_omega = mean "
        "|ω_t − ω_{t−1}| of the executed angular velocity in rad/s (C_osc, second form). "
        "cut = (M1 − M2) / M1. "
        "e_O = (|M2 − M1| / M1) / N+, e_R = (|M2 − M1| / M1) / (N+ / N1). N+ counts changed and "
        "added nodes (a leaf split by Algorithm 5 counts 3). e_O and e_R use |M2 − M1| as the "
        "paper's formula does, so they are positive also where the metric rose (cut < 0). "
        "std: over seeds, ddof = 1.",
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
              f"{list(c.oscillation_detection_episodes)}, `window` ∈ {{5, 10}}, `z` ∈ "
              "{false, true}), measures every candidate on the detection episodes of the fix "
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
    for key, label in (("success_rate", "success"), ("collision_rate", "collision"),
                       ("freezing_rate", "freezing"), ("oscillation_rate", "oscillation (steps)"),
                       ("oscillating_episode_rate", "oscillation (episodes)")):
        body.append(["expert", label, *[pct(result.expert[s].get(key)) for s in scen]])
    for r in c.rows:
        per = [e["per_scenario"] for e in result.per_seed[r].values() if e.get("per_scenario")]
        if not per:
            continue
        for key, label in (("success_rate", "success"), ("collision_rate", "collision"),
                           ("freezing_rate", "freezing"),
                           ("oscillation_rate", "oscillation (steps)"),
                           ("oscillating_episode_rate", "oscillation (episodes)")):
            cells = []
            for s in scen:
                b = np.mean([p[s]["before"][key] for p in per])
                a = np.mean([p[s]["after"][key] for p in per])
                cells.append(f"{pct(b)} → {pct(a)}")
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
                an_rows.append([s, a["before"]["oscillating_steps"],
                                pct(a["before"]["share_at_nodes"]),
                                a["after"]["oscillating_steps"],
                                pct(a["after"]["share_at_nodes"]),
                                pct(a["after"]["share_slow_turns"]),
                                a["n_slowed_leaves"], a["n_split"]])
            lines += [f"`{r}`: oscillating held-out steps in `{ROWS[r].scenario}`.", ""]
            lines.append(_table(["seed", "steps before", "at flagged leaves", "steps after",
                                 "at slowed leaves", "with slowed turn", "leaves slowed",
                                 "of them split"], an_rows))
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
              "(`zcat file.dot.gz | dot -Tsvg > tree.svg`).", ""]
    lines += ["Seeds: detection episodes of distillation seed s are reset with "
              f"{TABLE2_DETECTION.start} + {TABLE2_STRIDE}·s + k, held-out ones with "
              f"{TABLE2_HELDOUT.start} + {TABLE2_STRIDE}·s + k; both are checked disjoint from every "
              "training and selection episode of the distillation. The expert is measured on "
              f"the held-out seeds of seed {c.seeds[0]}.", ""]
    return "\n".join(lines)
