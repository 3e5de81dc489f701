"""Table II's pipeline (:func:`run_table2`) and its command line (:func:`main`); see
:mod:`msviper_gym.experiments.table2` for what it does."""

from __future__ import annotations

import argparse
import sys
import time
from collections.abc import Mapping, Sequence
from pathlib import Path
from typing import Any

import numpy as np

from msviper_gym.errors import MsviperError
from msviper_gym.experiments.spec import add_arguments, command_line, from_arguments
from msviper_gym.experiments.table2.config import Table2Config, Table2Error, Table2Result
from msviper_gym.experiments.table2.findings import aggregate, findings
from msviper_gym.experiments.table2.measure import (
    ROW_KEYS,
    episode_rows,
    evaluate_metrics,
    fix_efficiency,
    freeze_anatomy,
    oscillation_coverage,
    record_episodes,
    slowed_leaves,
    summarize_episodes,
)
from msviper_gym.experiments.table2.readme import write_report
from msviper_gym.experiments.table2.rows import BEHAVIOUR_METRICS, METRICS, ROWS
from msviper_gym.experiments.table2.search import (
    freezing_grid,
    oscillation_grid,
    select_candidate,
    try_options,
)
from msviper_gym.experiments.table2.text import pct, short_summary
from msviper_gym.seeds import detection_seeds, distiller_seeds, heldout_seeds

__all__ = ["WRITTEN", "build_parser", "config_from_args", "main", "run_table2"]

#: What a run writes into its folder (replaced with ``overwrite``; other files are kept).
WRITTEN = ("README.md", "results.json", "trees/")


def _log(verbose: bool, text: str) -> None:
    if verbose:
        print(f"[table2] {text}", file=sys.stderr, flush=True)


def _scenario_lists(config: Table2Config) -> tuple[list[str], list[str]]:
    """The curriculum, and every scenario measured: the curriculum, the stress stages, the
    rows' own stages."""
    from msviper_gym.experiments.curriculum import resolve_curriculum

    curriculum = resolve_curriculum(config.env_id, config.curriculum, error=Table2Error)
    stress = [s for s in config.stress if s not in curriculum]
    extra = [s for r in config.rows for s in (*ROWS[r].extra_scenarios, ROWS[r].scenario)]
    every = [*curriculum, *stress, *[s for s in dict.fromkeys(extra) if s not in curriculum
                                     and s not in stress]]
    return curriculum, every


def run_table2(
    config: Table2Config | None = None,
    *,
    expert: Any = None,
    command: str = "",
    verbose: bool = True,
) -> Table2Result:
    """Run the Table II experiment and write its report; see the module docstring.

    ``expert`` (an Expert, SB3 model or callable) replaces loading ``config.expert``.
    """
    from msviper_gym.actions import EXPANDED_ACTIONS
    from msviper_gym.distill import make_distiller
    from msviper_gym.experiments.expert import load_run_expert, resolve_expert_path
    from msviper_gym.fixes import detect_tree, fix_tree
    from msviper_gym.report import prepare_output_dir
    from msviper_gym.rollouts import probe_env

    config = config or Table2Config()
    config.validate()
    started = time.perf_counter()
    expert_path = resolve_expert_path(config.expert if expert is None else None, expert,
                                      error=Table2Error)
    curriculum, every_scenario = _scenario_lists(config)
    out = prepare_output_dir(config.out, prefix="table2", overwrite=config.overwrite,
                             written=WRITTEN)
    expert_obj = load_run_expert(expert_path, expert)
    info = probe_env(config.env_id, curriculum[-1])
    table = info.action_table or EXPANDED_ACTIONS
    n_actions = int(info.n_actions)
    final = curriculum[-1]
    result = Table2Result(config=config, out=out, curriculum=curriculum, command=command)
    result.per_seed = {r: {} for r in config.rows}
    fixed_trees: dict[tuple[str, int], tuple[Any, Any, list[int]]] = {}

    # the expert, once, on the held-out seeds of the first distillation seed
    first = config.seeds[0]
    expert_seeds = heldout_seeds(first, config.n_expert_episodes)
    for sc in every_scenario:
        t0 = time.perf_counter()
        eps = record_episodes(expert_obj, config.env_id, sc, expert_seeds, record_obs=False)
        result.expert[sc] = summarize_episodes(eps, table)
        if sc in {ROWS[r].scenario for r in config.rows}:
            result.expert[sc]["freeze_anatomy"] = freeze_anatomy(eps, table)
        _log(verbose, f"expert on {sc}: {short_summary(result.expert[sc])} "
                      f"({time.perf_counter() - t0:.0f} s)")

    for seed in config.seeds:
        det = detection_seeds(seed, config.n_detection_episodes)
        test = heldout_seeds(seed, config.n_test_episodes)
        side = heldout_seeds(seed, config.n_side_episodes)
        distilled: dict[tuple[tuple[str, ...], int], Any] = {}
        for row_name in config.rows:
            row = ROWS[row_name]
            scenarios = row.scenarios(curriculum)
            key = (tuple(scenarios), config.n_s(row))
            # 1. distil
            if key not in distilled:
                t0 = time.perf_counter()
                size = ({"n_iter": config.n_iter, "budget": None} if config.n_iter is not None
                        else {"budget": config.budget})
                d = make_distiller("msviper", scenarios=scenarios, sample_size=config.n_s(row),
                                   n_trajectories=config.n_trajectories,
                                   n_eval_episodes=config.n_eval_episodes, seed=seed, **size)
                d.fit(expert_obj, env_id=config.env_id)
                used = set().union(*distiller_seeds(d))
                longest = max(config.n_test_episodes, config.n_side_episodes,
                              config.n_expert_episodes)
                mine = set(det) | set(heldout_seeds(seed, longest))
                if used & mine:
                    raise Table2Error(f"seed {seed}: detection/held-out seeds overlap the "
                                      "distillation's episodes")
                distilled[key] = (d, time.perf_counter() - t0, len(used))
                _log(verbose, f"seed {seed}: distilled E={scenarios}, n_s={config.n_s(row)}: "
                              f"{d.tree_.n_nodes} nodes "
                              f"({time.perf_counter() - t0:.0f} s)")
            d, fit_seconds, n_used = distilled[key]
            tree = d.tree_
            target = BEHAVIOUR_METRICS[row.behaviour][0]
            # 2. choose the options on the detection seeds
            t0 = time.perf_counter()
            base_fix = evaluate_metrics(tree, config.env_id, row.scenario, det)
            base_final = evaluate_metrics(tree, config.env_id, final, det)
            baseline = {"target": base_fix[target], "success": base_fix["success_rate"],
                        "final_success": base_final["success_rate"]}
            grid = freezing_grid(table) if row.behaviour == "freezing" else \
                oscillation_grid(config.oscillation_detection_episodes)
            candidates = []
            for cand in grid:
                n_e = cand["n_episodes"] or config.n_detection_episodes
                change = try_options(tree, row.behaviour, config.env_id, row.scenario,
                                 range(det.start, det.start + n_e), cand["options"], n_actions)
                if change.n_plus:
                    fix_m = evaluate_metrics(change.tree, config.env_id, row.scenario, det)
                    final_m = evaluate_metrics(change.tree, config.env_id, final, det)
                else:
                    fix_m, final_m = base_fix, base_final
                candidates.append({
                    "options": cand["options"], "n_episodes": cand["n_episodes"],
                    "n_found": len(change.findings), "n_plus": change.n_plus,
                    "N2": change.n2, "target": fix_m[target],
                    "success": fix_m["success_rate"], "final_success": final_m["success_rate"],
                    "collision": fix_m["collision_rate"],
                })
            chosen, kept = select_candidate(candidates, baseline, config.max_success_drop)
            _log(verbose, f"seed {seed} {row_name}: {len(candidates)} candidates on detection "
                          f"seeds ({time.perf_counter() - t0:.0f} s); chosen "
                          f"{None if chosen is None else candidates[chosen]['options']}")
            entry: dict[str, Any] = {
                "scenarios": scenarios, "sample_size": config.n_s(row),
                "tree_nodes": tree.n_nodes, "tree_depth": tree.depth,
                "best_index": int(d.best_index_), "fit_seconds": fit_seconds,
                "distillation_seeds_used": n_used,
                "detection_seeds": [det.start, det.stop - 1],
                "heldout_seeds": [test.start, test.stop - 1],
                "target_metric": target,
                "detection_baseline": {"fix_scenario": base_fix, "final_stage": base_final},
                "candidates": candidates, "chosen": chosen, "chosen_kept_success": kept,
            }
            if chosen is None:
                entry["fix"] = None
                result.per_seed[row_name][seed] = entry
                _log(verbose, f"seed {seed} {row_name}: no candidate changes a node")
                continue
            # 3. judge on held-out seeds
            pick = candidates[chosen]
            n_e = pick["n_episodes"] or config.n_detection_episodes
            report = fix_tree(tree, row.behaviour, make_env=config.env_id,
                              scenario=row.scenario, n_episodes=n_e, seed=det.start,
                              eval_episodes=config.n_test_episodes, eval_seed=test.start,
                              options=pick["options"])
            mod = report.modification
            if mod.n_plus != pick["n_plus"]:
                raise Table2Error(f"seed {seed} {row_name}: fix_tree changed {mod.n_plus} nodes, "
                                  f"the candidate {pick['n_plus']} (not deterministic?)")
            before = {k: report.before.get(k) for k in METRICS}
            after = {k: report.after.get(k) for k in METRICS}
            effs = {m: fix_efficiency(before[m], after[m], mod.n_plus, mod.n1)
                    for m in BEHAVIOUR_METRICS[row.behaviour]}
            highlight = sorted(set(mod.diff.changed) | set(mod.diff.added))
            entry["fix"] = {
                "options": pick["options"], "n_detection_episodes": n_e,
                "N1": mod.n1, "N2": mod.n2, "N+": mod.n_plus,
                "nodes_found": len(report.findings), "nodes_changed": list(mod.diff.changed),
                "nodes_added": list(mod.diff.added), "before": before, "after": after,
                "efficiency": effs,
                "success_change": after["success_rate"] - before["success_rate"],
                "collision_change": after["collision_rate"] - before["collision_rate"],
            }
            fixed_trees[(row_name, seed)] = (tree, mod.tree, highlight)
            # 4. where the behaviour arises, and what it looks like
            rates: dict[str, dict[str, Any]] = {}
            for sc in every_scenario:
                rates[sc] = {"before": evaluate_metrics(tree, config.env_id, sc, side),
                             "after": evaluate_metrics(mod.tree, config.env_id, sc, side)}
            entry["per_scenario"] = rates
            eps_before = record_episodes(tree, config.env_id, row.scenario, test, record_obs=True)
            eps_after = record_episodes(mod.tree, config.env_id, row.scenario, test, record_obs=True)
            entry["fix"]["episodes"] = {"before": episode_rows(eps_before, table, ROW_KEYS),
                                        "after": episode_rows(eps_after, table, ROW_KEYS)}
            entry["fix"]["n_leaves"] = {"before": int(tree.n_leaves),
                                        "after": int(mod.tree.n_leaves)}
            if row.behaviour == "freezing":
                default = detect_tree(tree, "freezing", actions=table)
                flagged = {"flagged_by_paper_defaults": set(default.nodes),
                           "flagged_by_chosen": set(report.findings.nodes)}
                entry["anatomy"] = {
                    "before": freeze_anatomy(eps_before, table, tree=tree, flagged=flagged),
                    "after": freeze_anatomy(eps_after, table, tree=mod.tree),
                    "n_stop_leaves": int(np.isin(
                        tree.action[tree.is_leaf], [a for a in range(table.n)
                                                    if table.is_stop(a)]).sum()),
                    "n_leaves": int(tree.n_leaves),
                }
                for part in ("before", "after"):
                    entry["anatomy"][part].pop("leaves_in_tails", None)
            else:
                slowed = slowed_leaves(mod)
                flagged_leaves = set(report.findings.nodes)
                entry["anatomy"] = {
                    "before": oscillation_coverage(eps_before, tree, flagged_leaves, table),
                    "after": oscillation_coverage(eps_after, mod.tree, slowed, table),
                    "reversal_before": oscillation_coverage(eps_before, tree, flagged_leaves,
                                                            table, rule="reversal"),
                    "reversal_after": oscillation_coverage(eps_after, mod.tree, slowed, table,
                                                           rule="reversal"),
                    "n_slowed_leaves": len(slowed),
                    "n_split": sum(1 for n in mod.notes.values()
                                   if isinstance(n, Mapping) and n.get("split")),
                }
            result.per_seed[row_name][seed] = entry
            f = entry["fix"]
            _log(verbose, f"seed {seed} {row_name}: {target} {pct(before[target])} -> "
                          f"{pct(after[target])}, N+ {f['N+']} of {f['N1']}, success "
                          f"{pct(before['success_rate'])} -> {pct(after['success_rate'])}")
    result.aggregate = aggregate(result)
    result.findings = findings(result)
    result.wall_time = time.perf_counter() - started
    write_report(result, expert_path, expert_obj, fixed_trees)
    _log(verbose, f"finished in {result.wall_time:.0f} s; report: {out / 'README.md'}")
    return result


# ---------------------------------------------------------------------------- CLI
def build_parser() -> argparse.ArgumentParser:
    """The command-line options, generated from :class:`Table2Config`'s fields (the same as
    ``msviper experiment table2``)."""
    p = argparse.ArgumentParser(
        prog="python -m msviper_gym.experiments.table2",
        description="Reproduce Table II (freezing and oscillation fixes) on trees MSVIPER "
                    "distils from the expert.",
    )
    add_arguments(p, Table2Config)
    p.add_argument("--quiet", action="store_true", help="no progress lines")
    p.add_argument("--rewrite-report", metavar="DIR", default=None,
                   help="only recompute the summaries and README of the finished run in DIR "
                        "from its results.json (runs no episode)")
    return p


def config_from_args(args: argparse.Namespace) -> Table2Config:
    """A :class:`Table2Config` from parsed arguments (defaults for those not given)."""
    config = from_arguments(Table2Config, args)
    assert isinstance(config, Table2Config)
    return config


def main(argv: Sequence[str] | None = None) -> int:
    """Run from the command line; returns the exit status."""
    argv = list(sys.argv[1:] if argv is None else argv)
    args = build_parser().parse_args(argv)
    if args.rewrite_report is not None:
        from msviper_gym.experiments.table2.readme import rewrite_report

        try:
            result = rewrite_report(args.rewrite_report)
        except MsviperError as exc:
            print(f"error: {exc}", file=sys.stderr)
            return 2
        if not args.quiet:
            print(f"[table2] report rewritten: {result.out / 'README.md'}", file=sys.stderr)
        return 0
    config = config_from_args(args)
    python = Path(sys.executable)
    try:
        python = python.relative_to(Path.cwd())
    except ValueError:
        python = Path("python")
    command = command_line([str(python), "-m", "msviper_gym.experiments.table2"], config)
    try:
        run_table2(config, command=command, verbose=not args.quiet)
    except MsviperError as exc:
        print(f"error: {exc}", file=sys.stderr)
        return 2
    return 0
