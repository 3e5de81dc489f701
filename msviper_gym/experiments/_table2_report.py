"""Writing Table II's report: ``results.json``, ``README.md`` and the trees.

Part of :mod:`msviper_gym.experiments.table2` (which re-exports every name here).
"""

from __future__ import annotations

import contextlib
import gzip
import json
import math
import os
import platform
from collections.abc import Mapping
from dataclasses import asdict
from datetime import datetime
from pathlib import Path
from typing import TYPE_CHECKING, Any

import numpy as np

from msviper_gym.experiments._table2_findings import _analysis, _row_values
from msviper_gym.experiments._table2_format import _fmt, _ms, _opt_text, _pct, _table
from msviper_gym.experiments._table2_spec import (
    DETECTION_SEED_BASE,
    HELDOUT_SEED_BASE,
    PAPER_TABLE2,
    ROWS,
    SEED_STRIDE,
    TAIL_STEPS,
    detection_seeds,
    heldout_seeds,
)

if TYPE_CHECKING:
    from msviper_gym.experiments.table2 import Table2Result


# ---------------------------------------------------------------------------- the report
def _jsonable(value: Any) -> Any:
    if isinstance(value, Mapping):
        return {str(k): _jsonable(v) for k, v in value.items()}
    if isinstance(value, list | tuple | set | range):
        return [_jsonable(v) for v in value]
    if isinstance(value, np.integer):
        return int(value)
    if isinstance(value, np.floating):
        return None if math.isnan(float(value)) else float(value)
    if isinstance(value, float) and math.isnan(value):
        return None
    if isinstance(value, np.bool_):
        return bool(value)
    if isinstance(value, np.ndarray):
        return _jsonable(value.tolist())
    if isinstance(value, Path):
        return str(value)
    return value


def _write_gz(path: Path, text: str) -> None:
    """Write ``text`` gzip-compressed, with a fixed timestamp so reruns give the same bytes."""
    with open(path, "wb") as raw, gzip.GzipFile(filename="", mode="wb", fileobj=raw,
                                                mtime=0) as fh:
        fh.write(text.encode("utf-8"))


def _write_report(result: Table2Result, expert_path: Path, expert: Any,
                  fixed: Mapping[tuple[str, int], tuple[Any, Any, list[int]]]) -> None:
    from msviper_gym.tree import export_graphviz

    c, out = result.config, result.out
    trees_dir = out / "trees"
    trees_dir.mkdir(exist_ok=True)
    for (row_name, seed), (original, tree, highlight) in fixed.items():
        stem = f"{row_name}-seed{seed}"
        _write_gz(trees_dir / f"{stem}-original.json.gz", json.dumps(original.to_dict()))
        _write_gz(trees_dir / f"{stem}-fixed.json.gz", json.dumps(tree.to_dict()))
        _write_gz(trees_dir / f"{stem}-fixed.dot.gz",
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
    (out / "results.json").write_text(json.dumps(_jsonable(payload), indent=1) + "\n",
                                      encoding="utf-8")
    (out / "README.md").write_text(_readme(result, expert_path, fingerprint, fixed),
                                   encoding="utf-8")


def _readme(result: Table2Result, expert_path: Path, fingerprint: str | None,
            fixed: Mapping[tuple[str, int], Any]) -> str:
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
            + f", n_s = {row.sample_size:,}"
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
            kind = "float" if label.endswith("mean_abs_delta_omega") else "pct"
            metric = label.split(":", 1)[1] if ":" in label else \
                ("freezing_rate" if ROWS[r].behaviour == "freezing" else "oscillation_rate")
            rows.append([
                f"{r} — {metric}", f"{ROWS[r].sample_size:,}", _ms(a["N1"], "int"),
                _ms(a["N2"], "int"), _ms(a["N+"], "int"), _ms(a["M1"], kind),
                _ms(a["M2"], kind), _ms(a["cut"], "pct"), _ms(a["e_O"], digits=4),
                _ms(a["e_R"], digits=2),
                f"{_ms(a['success_before'], 'pct')} → {_ms(a['success_after'], 'pct')}",
                f"{_ms(a['collision_before'], 'pct')} → {_ms(a['collision_after'], 'pct')}",
            ])
    for name, p in PAPER_TABLE2.items():
        rows.append([f"**paper** — {name} %", f"{p['n_s']:,}", p["N1"], p["N2"], p["N+"],
                     f"{100 * p['M1']:.0f}%", f"{100 * p['M2']:.0f}%",
                     f"{100 * (p['M1'] - p['M2']) / p['M1']:.0f}%", p["e_O"], p["e_R"], "–",
                     "–"])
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
                opt_rows.append([r, s, "none changes a node", "–", "–", "–"])
                continue
            pick = e["candidates"][e["chosen"]]
            opt_rows.append([
                r, s, f"`{_opt_text(e['fix']['options'])}`"
                + (f", n_e = {pick['n_episodes']}" if pick["n_episodes"] else ""),
                f"{_pct(base[e['target_metric']])} → {_pct(pick['target'])}",
                f"{_pct(base['success_rate'])} → {_pct(pick['success'])}",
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
        body.append(["expert", label, *[_pct(result.expert[s].get(key)) for s in scen]])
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
                cells.append(f"{_pct(b)} → {_pct(a)}")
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
                        _pct(a["stop_share"]), _pct(a["zero_linear_share"]),
                        _pct(a["flip_share"]), _pct(a["oscillating_share"]),
                        a.get("n_leaves_in_tails", "–"),
                        _pct(a.get("share_of_tail_leaves_flagged_by_paper_defaults")),
                        _pct(a.get("share_of_tail_leaves_flagged_by_chosen")),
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
                                _pct(a["before"]["share_at_nodes"]),
                                a["after"]["oscillating_steps"],
                                _pct(a["after"]["share_at_nodes"]),
                                _pct(a["after"]["share_slow_turns"]),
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
            f"stop action {_pct(a['stop_share'])} of their last {TAIL_STEPS} steps"
            for s, a in ex.items()) + ".")
    lines += ["", "## Analysis", ""]
    lines += _analysis(result)
    # per seed
    lines += ["", "## Per seed", ""]
    ps_rows = []
    for r in c.rows:
        for s, e in sorted(result.per_seed[r].items()):
            f = e.get("fix")
            v = _row_values(e)
            ps_rows.append([r, s, e["tree_nodes"], e["tree_depth"], e["best_index"],
                            f"{e['fit_seconds']:.0f}", "–" if not f else f["N2"],
                            "–" if not f else f["N+"], _pct(v["M1"]), _pct(v["M2"]),
                            _fmt(v["e_O"], digits=4), _fmt(v["e_R"], digits=2),
                            f"{_pct(v['success_before'])} → {_pct(v['success_after'])}",
                            f"{_pct(v['collision_before'])} → {_pct(v['collision_after'])}"])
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
              f"{DETECTION_SEED_BASE} + {SEED_STRIDE}·s + k, held-out ones with "
              f"{HELDOUT_SEED_BASE} + {SEED_STRIDE}·s + k; both are checked disjoint from every "
              "training and selection episode of the distillation. The expert is measured on "
              f"the held-out seeds of seed {c.seeds[0]}.", ""]
    return "\n".join(lines)
