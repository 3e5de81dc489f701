"""Table II of the paper: fixing freezing and oscillation by editing distilled trees.

::

    python -m msviper_gym.experiments.table2 --out reports/table2      # the committed report
    python -m msviper_gym.experiments.table2 --seeds 0 --rows oscillation --test-episodes 50

Every number comes from trees that MSVIPER distilled from the trained expert, never from a
hand-built tree. For every distillation seed ``s`` and every row of :data:`ROWS`, top to bottom
(:func:`run_table2`):

1. **distil** with the ``msviper`` preset and seed ``s``: N iterations of M expert trajectories
   on every stage of the scenario list E, ``n_s`` samples per tree, the best of all candidates
   by ``n_cv`` trials. E is the env's curriculum, plus, for the ``freezing+stress`` row, the
   stress stage ``blockade`` (MSVIPER's own multi-scenario idea applied to the stage in which
   freezing shows). ``n_s`` is the paper's for each row (5,000 freezing, 30,000 oscillation);
2. **choose the plugin options on detection seeds**: every candidate of the row's grid
   (:func:`freezing_grid`, :func:`oscillation_grid`: the detectors' and modifiers' documented
   options) is detected, applied to a copy of the tree, and measured on the detection episodes
   of the fix scenario and of the final curriculum stage. :func:`select_candidate` keeps the
   candidates that change at least one node and lose at most ``max_success_drop`` of success in
   either scenario, and among them takes the lowest target metric (ties: fewer N+, then grid
   order). When none keeps success, the lowest target metric is taken and the report says so;
3. **judge on held-out seeds**: :func:`msviper_gym.fixes.fix_tree` with the chosen options
   measures the tree before and after on held-out episodes of the fix scenario (seeds disjoint
   from the detection seeds and from every distillation episode, checked): the target metric
   M1 → M2, N1, N2, N+, e_O, e_R, success and collision;
4. **show where the behaviour arises**: the expert and every tree (before and after its fix) on
   held-out episodes of every curriculum and stress scenario, and what the frozen and
   oscillating episodes look like (:func:`freeze_anatomy`, :func:`oscillation_coverage`).

The target metrics are the detectors' own: the freezing rate (share of episodes that time out
without success or collision) and the oscillation rate (share of timesteps inside oscillating
5-action windows, ``C_osc``'s first form). For oscillation the report also gives the share of
episodes with any oscillation (the efficiency section's "% of trials where oscillation occurs")
and the mean ``|Δω|`` (``C_osc``'s second form), each with its own e_O and e_R.

Seeds: detection episodes of distillation seed ``s`` are reset with
``DETECTION_SEED_BASE + 10_000 s + k``, held-out ones with ``HELDOUT_SEED_BASE + 10_000 s + k``;
both lie between the distiller's training seeds (below 2**30 + M) and its selection seeds (from
2**31). The expert is one policy for all seeds, so it is measured once, on the held-out seeds of
the first distillation seed.
"""

from __future__ import annotations

import argparse
import shlex
import sys
import time
from collections.abc import Mapping, Sequence
from dataclasses import dataclass, field
from datetime import datetime
from pathlib import Path
from typing import Any

import numpy as np

from msviper_gym._settings import check_positive_ints
from msviper_gym.errors import MsviperError, did_you_mean
from msviper_gym.experiments._table2_findings import _AGG_KEYS as _AGG_KEYS
from msviper_gym.experiments._table2_findings import _aggregate, findings, summarize_values
from msviper_gym.experiments._table2_findings import _analysis as _analysis
from msviper_gym.experiments._table2_findings import _freeze_totals as _freeze_totals
from msviper_gym.experiments._table2_findings import _isnan as _isnan
from msviper_gym.experiments._table2_findings import _row_values as _row_values
from msviper_gym.experiments._table2_format import _fmt as _fmt
from msviper_gym.experiments._table2_format import _ms as _ms
from msviper_gym.experiments._table2_format import _opt_text as _opt_text
from msviper_gym.experiments._table2_format import _pct, _short
from msviper_gym.experiments._table2_format import _table as _table
from msviper_gym.experiments._table2_measure import (
    _efficiency,
    _evaluate,
    _record,
    _slowed_leaves,
    _summary,
    freeze_anatomy,
    oscillation_coverage,
)
from msviper_gym.experiments._table2_report import _jsonable as _jsonable
from msviper_gym.experiments._table2_report import _readme as _readme
from msviper_gym.experiments._table2_report import _write_gz as _write_gz
from msviper_gym.experiments._table2_report import _write_report
from msviper_gym.experiments._table2_search import _action_with as _action_with
from msviper_gym.experiments._table2_search import (
    _modify,
    freezing_grid,
    oscillation_grid,
    select_candidate,
)
from msviper_gym.experiments._table2_spec import (
    _SEED_CEILING,
    DETECTION_SEED_BASE,
    HELDOUT_SEED_BASE,
    METRICS,
    PAPER_TABLE2,
    ROWS,
    SEED_STRIDE,
    RowSpec,
    Table2Error,
    _distiller_seeds,
    detection_seeds,
    heldout_seeds,
)
from msviper_gym.experiments._table2_spec import TAIL_STEPS as TAIL_STEPS

__all__ = [
    "DETECTION_SEED_BASE",
    "HELDOUT_SEED_BASE",
    "PAPER_TABLE2",
    "ROWS",
    "RowSpec",
    "Table2Config",
    "Table2Error",
    "Table2Result",
    "freeze_anatomy",
    "freezing_grid",
    "main",
    "oscillation_coverage",
    "oscillation_grid",
    "run_table2",
    "select_candidate",
    "summarize_values",
]


@dataclass(frozen=True)
class Table2Config:
    """Every setting of a Table II run (written to the report).

    Parameters
    ----------
    expert:
        Path of the expert's SB3 ``.zip``; ``None``: the shipped Indoor expert.
    out:
        Report directory; ``None``: ``reports/table2-<timestamp>``.
    overwrite:
        Allow a non-empty ``out`` (the files this experiment writes are replaced).
    seeds:
        Distillation seeds.
    rows:
        Names of :data:`ROWS` to run.
    env_id, curriculum, stress:
        The env, its curriculum (``None``: the env's own order) and its stress stages.
    n_iter, n_trajectories, n_eval_episodes:
        N, M and n_cv of the ``msviper`` preset (the paper: 10, 10, 20).
    n_detection_episodes:
        Detection episodes per scenario (option choice; the oscillation detector runs on the
        first ``n_e`` of them).
    oscillation_detection_episodes:
        The ``n_e`` values of Algorithm 4 tried.
    n_test_episodes:
        Held-out episodes of the fix scenario (before and after).
    n_side_episodes, n_expert_episodes:
        Held-out episodes per scenario for the per-scenario rates of trees and of the expert.
    max_success_drop:
        Success a fix may lose on the detection seeds (fraction) and still be chosen.
    """

    expert: str | None = None
    out: str | None = None
    overwrite: bool = False
    seeds: tuple[int, ...] = (0, 1, 2)
    rows: tuple[str, ...] = ("freezing", "freezing+stress", "oscillation")
    env_id: str = "MSViper/Indoor-v0"
    curriculum: tuple[str, ...] | None = None
    stress: tuple[str, ...] = ("blockade", "doorway")
    n_iter: int = 10
    n_trajectories: int = 10
    n_eval_episodes: int = 20
    n_detection_episodes: int = 100
    oscillation_detection_episodes: tuple[int, ...] = (50, 100)
    n_test_episodes: int = 200
    n_side_episodes: int = 100
    n_expert_episodes: int = 50
    max_success_drop: float = 0.02

    def validate(self) -> None:
        """Raise :class:`Table2Error` for a setting out of range."""
        if not self.seeds or len(set(self.seeds)) != len(self.seeds):
            raise Table2Error(f"give distinct seeds (--seeds 0,1,2), got {list(self.seeds)}")
        for s in self.seeds:
            if isinstance(s, bool) or not isinstance(s, int) or s < 0:
                raise Table2Error(f"seeds must be integers >= 0, got {s!r}")
        if not self.rows:
            raise Table2Error("give at least one row (--rows freezing,oscillation)")
        for r in self.rows:
            if r not in ROWS:
                raise Table2Error(
                    f"unknown row {r!r}; expected some of {list(ROWS)}." + did_you_mean(r, ROWS)
                )
        check_positive_ints(
            self,
            ("n_iter", "n_trajectories", "n_eval_episodes", "n_detection_episodes",
             "n_test_episodes", "n_side_episodes", "n_expert_episodes"),
            Table2Error,
        )  # fmt: skip
        if not self.oscillation_detection_episodes or any(
            not isinstance(n, int) or not 1 <= n <= self.n_detection_episodes
            for n in self.oscillation_detection_episodes
        ):
            raise Table2Error(
                "oscillation_detection_episodes must be integers in 1.."
                f"{self.n_detection_episodes} (n_detection_episodes), got "
                f"{list(self.oscillation_detection_episodes)}"
            )
        if not 0 <= self.max_success_drop <= 1:
            raise Table2Error(f"max_success_drop must be in [0, 1], got {self.max_success_drop}")
        largest = max(self.n_detection_episodes, self.n_test_episodes, self.n_side_episodes,
                      self.n_expert_episodes)
        if largest > SEED_STRIDE:
            raise Table2Error(f"at most {SEED_STRIDE} episodes per seed set, got {largest}")
        if HELDOUT_SEED_BASE + SEED_STRIDE * (max(self.seeds) + 1) >= _SEED_CEILING:
            raise Table2Error(f"seed {max(self.seeds)} is too large for the held-out seed range")


@dataclass
class Table2Result:
    """What :func:`run_table2` measured; the report is in ``out``."""

    config: Table2Config
    out: Path
    curriculum: list[str]
    #: per row, per seed: the fix (held-out before/after, sizes, efficiencies), the options
    #: chosen and every candidate tried, the per-scenario rates and the anatomy
    per_seed: dict[str, dict[int, dict[str, Any]]] = field(default_factory=dict)
    #: per row: mean/std/values over seeds of every table measure
    aggregate: dict[str, dict[str, Any]] = field(default_factory=dict)
    #: the expert on every scenario (held-out seeds of the first distillation seed)
    expert: dict[str, Any] = field(default_factory=dict)
    findings: list[str] = field(default_factory=list)
    wall_time: float = 0.0
    command: str = ""


# ---------------------------------------------------------------------------- running
def _log(verbose: bool, text: str) -> None:
    if verbose:
        print(f"[table2] {text}", file=sys.stderr, flush=True)


def _scenario_lists(config: Table2Config) -> tuple[list[str], list[str]]:
    from msviper_gym.rollouts import as_env_factory

    curriculum = list(config.curriculum) if config.curriculum is not None else \
        list(as_env_factory(config.env_id).scenario_names() or [])
    if not curriculum:
        raise Table2Error(f"{config.env_id} declares no curriculum; give the stages (curriculum)")
    stress = [s for s in config.stress if s not in curriculum]
    extra = [s for r in config.rows for s in (*ROWS[r].extra_scenarios, ROWS[r].scenario)]
    every = [*curriculum, *stress, *[s for s in dict.fromkeys(extra) if s not in curriculum
                                     and s not in stress]]
    return curriculum, every


def resolve_expert_path(path: str | None) -> Path:
    """``path``, or the shipped Indoor expert; checked to exist."""
    if path is not None:
        if not Path(path).is_file():
            raise Table2Error(f"expert file {path!r} does not exist; expected an SB3 model .zip")
        return Path(path)
    from msviper_gym.resources import expert_path

    try:
        return expert_path("indoor")
    except FileNotFoundError as exc:
        raise Table2Error(f"{exc}; pass --expert ZIP to use another expert") from None


_WRITTEN = ("README.md", "results.json")
_WRITTEN_DIRS = ("trees",)


def _prepare_out(config: Table2Config) -> Path:
    out = Path(config.out) if config.out else \
        Path("reports") / f"table2-{datetime.now().strftime('%Y%m%d-%H%M%S')}"
    if out.exists() and not out.is_dir():
        raise Table2Error(f"--out {str(out)!r} is a file, expected a directory")
    if out.exists() and any(out.iterdir()):
        if not config.overwrite:
            raise Table2Error(f"--out {str(out)!r} is not empty; pass --overwrite to replace "
                              "the report in it")
        for name in _WRITTEN:
            (out / name).unlink(missing_ok=True)
        for name in _WRITTEN_DIRS:
            folder = out / name
            if folder.is_dir():
                for f in folder.iterdir():
                    if f.is_file():
                        f.unlink()
    out.mkdir(parents=True, exist_ok=True)
    return out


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
    from msviper_gym.experts import as_expert, load_expert
    from msviper_gym.fixes import detect_tree, fix_tree
    from msviper_gym.rollouts import as_env_factory, env_attr

    config = config or Table2Config()
    config.validate()
    started = time.perf_counter()
    expert_path = Path(str(getattr(expert, "name", "expert"))) if expert is not None \
        else resolve_expert_path(config.expert)
    curriculum, every_scenario = _scenario_lists(config)
    out = _prepare_out(config)
    expert_obj = as_expert(expert) if expert is not None else load_expert(expert_path)
    probe = as_env_factory(config.env_id)(curriculum[-1], 0)
    try:
        table = env_attr(probe, "action_table") or EXPANDED_ACTIONS
        n_actions = int(probe.action_space.n)
    finally:
        probe.close()
    final = curriculum[-1]
    result = Table2Result(config=config, out=out, curriculum=curriculum, command=command)
    result.per_seed = {r: {} for r in config.rows}
    fixed_trees: dict[tuple[str, int], tuple[Any, Any, list[int]]] = {}

    # the expert, once, on the held-out seeds of the first distillation seed
    first = config.seeds[0]
    expert_seeds = heldout_seeds(first, config.n_expert_episodes)
    for sc in every_scenario:
        t0 = time.perf_counter()
        eps = _record(expert_obj, config.env_id, sc, expert_seeds, record_obs=False)
        result.expert[sc] = _summary(eps, table)
        if sc in {ROWS[r].scenario for r in config.rows}:
            result.expert[sc]["freeze_anatomy"] = freeze_anatomy(eps, table)
        _log(verbose, f"expert on {sc}: {_short(result.expert[sc])} "
                      f"({time.perf_counter() - t0:.0f} s)")

    for seed in config.seeds:
        det = detection_seeds(seed, config.n_detection_episodes)
        test = heldout_seeds(seed, config.n_test_episodes)
        side = heldout_seeds(seed, config.n_side_episodes)
        distilled: dict[tuple[tuple[str, ...], int], Any] = {}
        for row_name in config.rows:
            row = ROWS[row_name]
            scenarios = row.scenarios(curriculum)
            key = (tuple(scenarios), row.sample_size)
            # 1. distil
            if key not in distilled:
                t0 = time.perf_counter()
                d = make_distiller("msviper", scenarios=scenarios, sample_size=row.sample_size,
                                   n_iter=config.n_iter, n_trajectories=config.n_trajectories,
                                   n_eval_episodes=config.n_eval_episodes, seed=seed)
                d.fit(expert_obj, env_id=config.env_id)
                used = _distiller_seeds(d)
                longest = max(config.n_test_episodes, config.n_side_episodes,
                              config.n_expert_episodes)
                mine = set(det) | set(heldout_seeds(seed, longest))
                if used & mine:
                    raise Table2Error(f"seed {seed}: detection/held-out seeds overlap the "
                                      "distillation's episodes")
                distilled[key] = (d, time.perf_counter() - t0, len(used))
                _log(verbose, f"seed {seed}: distilled E={scenarios}, n_s={row.sample_size}: "
                              f"{d.decision_tree_.n_nodes} nodes "
                              f"({time.perf_counter() - t0:.0f} s)")
            d, fit_seconds, n_used = distilled[key]
            tree = d.decision_tree_
            target = "freezing_rate" if row.behaviour == "freezing" else "oscillation_rate"
            # 2. choose the options on the detection seeds
            t0 = time.perf_counter()
            base_fix = _evaluate(tree, config.env_id, row.scenario, det)
            base_final = _evaluate(tree, config.env_id, final, det)
            baseline = {"target": base_fix[target], "success": base_fix["success_rate"],
                        "final_success": base_final["success_rate"]}
            grid = freezing_grid(table) if row.behaviour == "freezing" else \
                oscillation_grid(config.oscillation_detection_episodes)
            candidates = []
            for cand in grid:
                n_e = cand["n_episodes"] or config.n_detection_episodes
                change = _modify(tree, row.behaviour, config.env_id, row.scenario,
                                 range(det.start, det.start + n_e), cand["options"], n_actions)
                if change.n_plus:
                    fix_m = _evaluate(change.tree, config.env_id, row.scenario, det)
                    final_m = _evaluate(change.tree, config.env_id, final, det)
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
                "scenarios": scenarios, "sample_size": row.sample_size,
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
            effs = {m: _efficiency(before[m], after[m], mod.n_plus, mod.n1)
                    for m in (target, *(("oscillating_episode_rate", "mean_abs_delta_omega")
                                        if row.behaviour == "oscillation" else ()))}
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
                rates[sc] = {"before": _evaluate(tree, config.env_id, sc, side),
                             "after": _evaluate(mod.tree, config.env_id, sc, side)}
            entry["per_scenario"] = rates
            eps_before = _record(tree, config.env_id, row.scenario, test, record_obs=True)
            eps_after = _record(mod.tree, config.env_id, row.scenario, test, record_obs=True)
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
                slowed = _slowed_leaves(mod)
                flagged_leaves = set(report.findings.nodes)
                entry["anatomy"] = {
                    "before": oscillation_coverage(eps_before, tree, flagged_leaves, table),
                    "after": oscillation_coverage(eps_after, mod.tree, slowed, table),
                    "n_slowed_leaves": len(slowed),
                    "n_split": sum(1 for n in mod.notes.values()
                                   if isinstance(n, Mapping) and n.get("split")),
                }
            result.per_seed[row_name][seed] = entry
            f = entry["fix"]
            _log(verbose, f"seed {seed} {row_name}: {target} {_pct(before[target])} -> "
                          f"{_pct(after[target])}, N+ {f['N+']} of {f['N1']}, success "
                          f"{_pct(before['success_rate'])} -> {_pct(after['success_rate'])}")
    result.aggregate = _aggregate(result)
    result.findings = findings(result)
    result.wall_time = time.perf_counter() - started
    _write_report(result, expert_path, expert_obj, fixed_trees)
    _log(verbose, f"finished in {result.wall_time:.0f} s; report: {out / 'README.md'}")
    return result


# ---------------------------------------------------------------------------- CLI
def _int_list(text: str) -> tuple[int, ...]:
    try:
        return tuple(int(t) for t in text.split(",") if t.strip())
    except ValueError:
        raise argparse.ArgumentTypeError(
            f"expected comma-separated integers, got {text!r}"
        ) from None


def _name_list(text: str) -> tuple[str, ...]:
    return tuple(t.strip() for t in text.split(",") if t.strip())


def build_parser() -> argparse.ArgumentParser:
    """The command-line options (the same names the ``msviper experiment table2`` CLI uses)."""
    d = Table2Config()
    p = argparse.ArgumentParser(
        prog="python -m msviper_gym.experiments.table2",
        description="Reproduce Table II (freezing and oscillation fixes) on trees MSVIPER "
                    "distils from the expert.",
    )
    p.add_argument("--expert", default=None, help="SB3 expert .zip (default: the shipped one)")
    p.add_argument("--out", default=None, help="report directory (default: reports/table2-TS)")
    p.add_argument("--overwrite", action="store_true", help="replace a report in --out")
    p.add_argument("--seeds", type=_int_list, default=d.seeds, help="distillation seeds, 0,1,2")
    p.add_argument("--rows", type=_name_list, default=d.rows,
                   help=f"rows to run, some of {','.join(ROWS)}")
    p.add_argument("--n-iter", type=int, default=d.n_iter, help="N per scenario")
    p.add_argument("--n-trajectories", type=int, default=d.n_trajectories, help="M")
    p.add_argument("--n-eval-episodes", type=int, default=d.n_eval_episodes, help="n_cv")
    p.add_argument("--detection-episodes", type=int, default=d.n_detection_episodes)
    p.add_argument("--oscillation-ne", type=_int_list, default=d.oscillation_detection_episodes,
                   help="n_e values tried by the oscillation detector")
    p.add_argument("--test-episodes", type=int, default=d.n_test_episodes)
    p.add_argument("--side-episodes", type=int, default=d.n_side_episodes)
    p.add_argument("--expert-episodes", type=int, default=d.n_expert_episodes)
    p.add_argument("--max-success-drop", type=float, default=d.max_success_drop)
    p.add_argument("--quiet", action="store_true", help="no progress lines")
    return p


def config_from_args(args: argparse.Namespace) -> Table2Config:
    """A :class:`Table2Config` from parsed arguments."""
    return Table2Config(
        expert=args.expert, out=args.out, overwrite=args.overwrite, seeds=tuple(args.seeds),
        rows=tuple(args.rows), n_iter=args.n_iter, n_trajectories=args.n_trajectories,
        n_eval_episodes=args.n_eval_episodes, n_detection_episodes=args.detection_episodes,
        oscillation_detection_episodes=tuple(args.oscillation_ne),
        n_test_episodes=args.test_episodes, n_side_episodes=args.side_episodes,
        n_expert_episodes=args.expert_episodes, max_success_drop=args.max_success_drop,
    )


def main(argv: Sequence[str] | None = None) -> int:
    """Run from the command line; returns the exit status."""
    argv = list(sys.argv[1:] if argv is None else argv)
    args = build_parser().parse_args(argv)
    config = config_from_args(args)
    python = Path(sys.executable)
    try:
        python = python.relative_to(Path.cwd())
    except ValueError:
        python = Path("python")
    command = f"{python} -m msviper_gym.experiments.table2" + (
        " " + shlex.join(argv) if argv else "")
    try:
        run_table2(config, command=command, verbose=not args.quiet)
    except MsviperError as exc:
        print(f"error: {exc}", file=sys.stderr)
        return 2
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
