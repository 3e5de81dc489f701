"""Table III of the paper: vibration and oscillation fixed in a tree distilled on rough terrain.

::

    msviper experiment table3 --out reports/table3            # 3 seeds, the shipped Terrain expert
    msviper experiment table3 --workers 3 --out reports/table3  # the same, the seeds at once

Every number comes from trees that MSVIPER distilled from the trained Terrain expert. For every
distillation seed ``s`` (:func:`run_table3`):

1. **distil** with the ``msviper`` preset and seed ``s`` over the curriculum E (flat, slopes,
   bumps, rough), ``n_s`` = 10,000 samples per tree as in the paper, a budget of
   expert-labelled trajectories shared over the stages (``n_iter`` replaces it), the best
   candidate by ``n_cv`` trials on the final stage; the capacity is the preset's unless
   ``max_leaves`` is given (the paper's tree has 17 nodes, 9 leaves);
2. **choose each fix's options on detection seeds only**: every candidate of the row's grid
   (:func:`vibration_grid`, :func:`threshold_grid`, and Table II's
   :func:`~msviper_gym.experiments.table2.oscillation_grid`) is applied to a copy of the tree
   and measured on the detection episodes of the fix scenario (default the final stage,
   ``rough``); among the candidates that change a node and lose at most ``max_success_drop``
   of success the lowest target metric wins (ties: fewer N+, then grid order), Table II's
   :func:`~msviper_gym.experiments.table2.select_candidate`;
3. **judge on held-out seeds**: :func:`msviper_gym.fixes.fix_tree` with the chosen options
   measures the tree before and after on held-out episodes: V_b (mean over all steps of
   ``Σ_k γ^k (|ω_roll| + |ω_pitch|)`` at lags 0..3), the oscillation measures (the sign rule's
   share of timesteps, the paper's ``C_osc``, and the reversal rule's share and mean ``|Δω|``
   beside it), N1, N2, N+, e_O and e_R (:func:`msviper_gym.metrics.efficiency`) of the row's
   target, success and time to goal (mean simulated seconds of the successful episodes).

The rows (:data:`ROWS`): ``vibration`` (Algorithms 8, 9: the vibration space), and
``vibration-threshold`` (Algorithms 6, 7: shifted roll/pitch-rate thresholds), both targeting
V_b; ``oscillation`` (Algorithms 4, 5) targeting the sign rule's share of oscillating steps.

Seeds: the fix experiments' detection and held-out ranges of :mod:`msviper_gym.seeds`
(:func:`~msviper_gym.seeds.detection_seeds`, :func:`~msviper_gym.seeds.heldout_seeds`), checked
disjoint from every episode the distillation used. The expert is measured once, on the
held-out seeds of the first distillation seed.
"""

from __future__ import annotations

import sys
import time
from collections.abc import Mapping, Sequence
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any, ClassVar

import numpy as np

from msviper_gym.experiments.spec import (
    RunSpec,
    RunSpecError,
    fraction,
    int_list,
    name_list,
    positive_int,
    setting,
)
from msviper_gym.report import display_path

__all__ = [
    "MEASURES",
    "PAPER_TABLE3",
    "ROWS",
    "Table3Config",
    "Table3Error",
    "Table3Result",
    "run_table3",
    "threshold_grid",
    "vibration_grid",
]

#: The paper's Table III (its printed e_O of the vibration row, −0.084, contradicts
#: e_O = (|M2 − M1| / M1) / N+ = 0.094, and its e_R 8.29 the formula's 1.60; kept as printed).
PAPER_TABLE3: dict[str, Any] = {
    "tree_nodes": 17,
    "n_s": 10_000,
    "vibration": {"M1": 0.53, "M2": 0.48, "N+": 1, "e_O": -0.084, "e_R": 8.29},
    "oscillation": {"M1": 0.092, "M2": 0.076, "N+": 2, "e_O": 0.089, "e_R": 1.51},
}

#: Per row: (detector and modifier name, target metric, the paper's row it stands beside).
ROWS: dict[str, tuple[str, str, str]] = {
    "vibration": ("vibration", "vibration", "vibration"),
    "vibration-threshold": ("vibration-threshold", "vibration", "vibration"),
    "oscillation": ("oscillation", "oscillation_rate", "oscillation"),
}

#: The behaviour measures reported before and after every fix, each with M1, M2, e_O, e_R.
MEASURES = ("vibration", "oscillation_rate", "reversal_oscillation_rate", "mean_abs_delta_omega")
#: Summary keys kept from every measurement.
KEPT = (*MEASURES, "n_episodes", "success_rate", "collision_rate", "timeout_rate",
        "reward_per_timestep", "mean_length")
#: What a run writes into its folder (replaced with ``overwrite``).
WRITTEN = ("README.md", "results.json", "trees/")


class Table3Error(RunSpecError):
    """Settings Table III cannot run with."""


def _float_list(text: str) -> tuple[float, ...]:
    import argparse

    try:
        values = tuple(float(p) for p in text.split(",") if p.strip())
    except ValueError:
        raise argparse.ArgumentTypeError(f"expected numbers separated by commas, got {text!r}") \
            from None
    if not values:
        raise argparse.ArgumentTypeError(f"expected numbers separated by commas, got {text!r}")
    return values


@dataclass(frozen=True)
class Table3Config(RunSpec):
    """Every setting of a Table III run (written to the report): the
    :class:`~msviper_gym.experiments.spec.RunSpec` fields and

    Parameters
    ----------
    budget:
        Expert-labelled trajectories of each distillation (default 400); ``n_iter`` replaces it.
    max_leaves:
        The tree's capacity (default: the ``msviper`` preset's).
    scenario:
        Where the fixes are chosen and judged (default: the final curriculum stage).
    rows:
        Names of :data:`ROWS` to run.
    n_detection_episodes:
        Detection episodes (option choice); the oscillation detector runs on the first ``n_e``.
    oscillation_detection_episodes:
        The ``n_e`` values of Algorithm 4 tried.
    vibration_thresholds, threshold_shifts:
        The grids of V (Algorithm 8) and h (Algorithm 7).
    max_success_drop:
        Success a fix may lose on the detection seeds and still be chosen.
    workers:
        Distillation seeds run at once, each in its own process (default 1: one after the
        other in this process); a seed's results do not depend on it.
    overwrite:
        Allow a non-empty ``out``.
    """

    error: ClassVar[type[RunSpecError]] = Table3Error

    env_id: str = setting("MSViper/Terrain-v0", "the env to distil and test in", check="text",
                          flag="--env", metavar="ID")
    expert: str | None = setting(
        None, "the expert's SB3 model .zip (default: the shipped Terrain expert)",
        check="text_or_none", metavar="ZIP")
    sample_size: int = setting(10_000, "samples per tree n_s (default 10000, the paper's)",
                               check="positive_int", parse=positive_int, metavar="NS")
    n_iter: int | None = setting(  # type: ignore[assignment]
        None, "iterations per stage N, replacing the budget (default: budget / (M x |E|))",
        check="positive_int_or_none", parse=positive_int, metavar="N")
    budget: int | None = setting(
        400, "expert-labelled trajectories per distillation (default 400)",
        check="positive_int_or_none", parse=positive_int, metavar="B")
    max_leaves: int | None = setting(
        None, "tree capacity in leaves (default: the msviper preset's)",
        check="positive_int_or_none", parse=positive_int, metavar="L")
    n_test_episodes: int = setting(
        100, "held-out episodes before and after each fix (default 100)",
        check="positive_int", parse=positive_int, flag="--test-episodes", metavar="T")
    scenario: str | None = setting(
        None, "the scenario the fixes are chosen and judged in (default: the final stage)",
        check="text_or_none", metavar="NAME")
    rows: tuple[str, ...] = setting(
        tuple(ROWS), f"rows to run, some of {','.join(ROWS)} (default all)", check="some_of",
        choices=tuple(ROWS), parse=name_list, metavar="R,R,..")
    n_detection_episodes: int = setting(
        50, "detection episodes, for the option choice (default 50)", check="positive_int",
        parse=positive_int, flag="--detection-episodes", metavar="D")
    oscillation_detection_episodes: tuple[int, ...] = setting(
        (25, 50), "n_e values tried by the oscillation detector (default 25,50)",
        check="positive_ints", parse=int_list, flag="--oscillation-ne", metavar="N,N,..")
    vibration_thresholds: tuple[float, ...] = setting(
        (0.25, 0.5, 1.0, 2.0), "V values tried by the vibration-space detector (default "
        "0.25,0.5,1,2)", check="positive_numbers", parse=_float_list, flag="--vibration-v",
        metavar="V,V,..")
    threshold_shifts: tuple[float, ...] = setting(
        (0.05, 0.1, 0.2, -0.05, -0.1, -0.2), "h values tried by the threshold shift (default "
        "0.05,0.1,0.2,-0.05,-0.1,-0.2; a list starting with a minus: --shift-h=-0.1,0.1)", check="numbers", parse=_float_list, flag="--shift-h",
        metavar="H,H,..")
    max_success_drop: float = setting(
        0.02, "success a fix may lose on the detection seeds and still be chosen (default "
        "0.02)", check="fraction", parse=fraction, metavar="F")
    workers: int = setting(
        1, "seeds run at once, each in its own worker process (default 1: in this process; "
        "the results are the same)", check="positive_int", parse=positive_int, metavar="W")
    overwrite: bool = setting(False, "replace a report in --out", check="bool")

    def validate(self) -> None:
        """Raise :class:`Table3Error` (one line) for the first setting out of range: every
        field's declared check (the two grids': numbers, V positive), then :meth:`check`."""
        from msviper_gym.experiments.spec import check_value, spec_fields

        for f in spec_fields(self):
            value = getattr(self, f.name)
            kind = f.metadata["check"]
            if kind in ("numbers", "positive_numbers"):
                ok = (isinstance(value, tuple | list) and bool(value)
                      and all(isinstance(v, int | float) and not isinstance(v, bool)
                              and bool(np.isfinite(v)) and (v > 0 or kind == "numbers")
                              for v in value))
                problem = None if ok else (
                    f"{f.name} must be a non-empty list of "
                    f"{'positive' if kind == 'positive_numbers' else 'finite'} numbers, "
                    f"got {value!r}")
            else:
                problem = check_value(f.name, kind, value, f.metadata["choices"])
            if problem:
                raise self.error(problem)
        self.check()

    def check(self) -> None:
        """A budget or N, n_e within the detection episodes, seeds inside their ranges."""
        from msviper_gym.seeds import SeedRangeError, detection_seeds, heldout_seeds

        if self.budget is None and self.n_iter is None:
            raise Table3Error("give budget or n_iter (both are None)")
        if any(n > self.n_detection_episodes for n in self.oscillation_detection_episodes):
            raise Table3Error(
                f"oscillation_detection_episodes must be integers in 1..{self.n_detection_episodes}"
                f" (n_detection_episodes), got {list(self.oscillation_detection_episodes)}"
            )
        try:
            detection_seeds(max(self.seeds), self.n_detection_episodes)
            heldout_seeds(max(self.seeds), self.n_test_episodes)
        except SeedRangeError as exc:
            raise Table3Error(str(exc)) from None


@dataclass
class Table3Result:
    """What :func:`run_table3` measured; the report is in ``out``."""

    config: Table3Config
    out: Path
    curriculum: list[str]
    scenario: str
    per_seed: dict[str, dict[int, dict[str, Any]]] = field(default_factory=dict)
    aggregate: dict[str, dict[str, Any]] = field(default_factory=dict)
    expert: dict[str, Any] = field(default_factory=dict)
    wall_time: float = 0.0
    command: str = ""


# ---------------------------------------------------------------------------- grids
def vibration_grid(thresholds: Sequence[float]) -> list[dict[str, Any]]:
    """The vibration-space candidates: V of Algorithm 8 and Algorithm 9's mapping (each
    action's reduced counterpart, or the paper's literal ``M_c``)."""
    return [{"options": {"threshold": float(v), "mapping": m}, "n_episodes": None}
            for v in thresholds for m in ("reduced", "paper")]


def threshold_grid(shifts: Sequence[float]) -> list[dict[str, Any]]:
    """The threshold-shift candidates: h of Algorithm 7."""
    return [{"options": {"h": float(h)}, "n_episodes": None} for h in shifts]


def _grid(row: str, config: Table3Config) -> list[dict[str, Any]]:
    from msviper_gym.experiments.table2 import oscillation_grid

    if row == "vibration":
        return vibration_grid(config.vibration_thresholds)
    if row == "vibration-threshold":
        return threshold_grid(config.threshold_shifts)
    return oscillation_grid(config.oscillation_detection_episodes)


# ---------------------------------------------------------------------------- measuring
def time_to_goal(rows: Sequence[Mapping[str, Any]], dt: float | None) -> float | None:
    """Mean simulated seconds (steps x ``dt``; steps when ``dt`` is ``None``) of the successful
    episodes among ``rows``; ``None`` when none succeeded."""
    lengths = [float(r["length"]) for r in rows if r.get("success")]
    if not lengths:
        return None
    return float(np.mean(lengths)) * (dt if dt is not None else 1.0)


def _summary(run: Any, dt: float | None) -> dict[str, Any]:
    out = {k: run.summary.get(k) for k in KEPT}
    out["time_to_goal"] = time_to_goal(run.episodes, dt)
    return out


def _measure(policy: Any, config: Table3Config, scenario: str, seeds: range, info: Any
             ) -> dict[str, Any]:
    from msviper_gym.evaluation import measure_episodes

    run = measure_episodes(policy, config.env_id, scenario, seeds=list(seeds),
                           layout=info.layout, env_info=info)
    return _summary(run, info.dt)


def _log(verbose: bool, text: str) -> None:
    if verbose:
        print(f"[table3] {text}", file=sys.stderr, flush=True)


def _num(v: Any, digits: int = 3) -> str:
    if v is None:
        return "–"
    if isinstance(v, float):
        return f"{v:.{digits}f}"
    return str(v)


# ---------------------------------------------------------------------------- the run
def _run_seed(config: Table3Config, seed: int, expert_obj: Any, curriculum: list[str],
              scenario: str, info: Any, verbose: bool
              ) -> tuple[dict[str, dict[str, Any]], dict[str, Any]]:
    """One distillation seed: distil, choose every row's options on the detection seeds, fix
    and judge on the held-out seeds; return the rows' entries and the trees by name."""
    from msviper_gym.distill import make_distiller
    from msviper_gym.experiments.table2 import select_candidate
    from msviper_gym.experiments.table2.measure import fix_efficiency
    from msviper_gym.experiments.table2.search import try_options
    from msviper_gym.fixes import fix_tree
    from msviper_gym.seeds import detection_seeds, distiller_seeds, heldout_seeds

    n_actions = int(info.n_actions)
    entries: dict[str, dict[str, Any]] = {}
    trees: dict[str, Any] = {}
    det = detection_seeds(seed, config.n_detection_episodes)
    test = heldout_seeds(seed, config.n_test_episodes)
    t0 = time.perf_counter()
    size = ({"n_iter": config.n_iter, "budget": None} if config.n_iter is not None
            else {"budget": config.budget})
    if config.max_leaves is not None:
        size["max_leaf_nodes"] = config.max_leaves
    d = make_distiller("msviper", scenarios=curriculum, sample_size=config.sample_size,
                       n_trajectories=config.n_trajectories,
                       n_eval_episodes=config.n_eval_episodes, seed=seed, **size)
    d.fit(expert_obj, env_id=config.env_id)
    used = set().union(*distiller_seeds(d))
    if used & (set(det) | set(test)):
        raise Table3Error(f"seed {seed}: detection/held-out seeds overlap the "
                          "distillation's episodes")
    tree = d.tree_
    fit_seconds = time.perf_counter() - t0
    trees[f"seed{seed}-msviper"] = tree
    _log(verbose, f"seed {seed}: distilled {tree.n_nodes} nodes ({fit_seconds:.0f} s)")
    baseline_det = _measure(tree, config, scenario, det, info)
    for row in config.rows:
        behaviour, target, _paper = ROWS[row]
        t0 = time.perf_counter()
        baseline = {"target": baseline_det[target], "success": baseline_det["success_rate"],
                    "final_success": baseline_det["success_rate"]}
        candidates = []
        for cand in _grid(row, config):
            n_e = cand["n_episodes"] or config.n_detection_episodes
            change = try_options(tree, behaviour, config.env_id, scenario,
                                 range(det.start, det.start + n_e), cand["options"],
                                 n_actions)
            m = (_measure(change.tree, config, scenario, det, info) if change.n_plus
                 else baseline_det)
            candidates.append({
                "options": cand["options"], "n_episodes": cand["n_episodes"],
                "n_found": len(change.findings), "n_plus": change.n_plus, "N2": change.n2,
                "target": m[target], "success": m["success_rate"],
                "final_success": m["success_rate"],
            })
        chosen, kept = select_candidate(candidates, baseline, config.max_success_drop)
        entry: dict[str, Any] = {
            "tree_nodes": int(tree.n_nodes), "tree_depth": int(tree.depth),
            "sample_size": config.sample_size, "fit_seconds": fit_seconds,
            "distillation_seeds_used": len(used), "target_metric": target,
            "detection_seeds": [det.start, det.stop - 1],
            "heldout_seeds": [test.start, test.stop - 1],
            "detection_baseline": baseline_det, "candidates": candidates,
            "chosen": chosen, "chosen_kept_success": kept, "fix": None,
        }
        entries[row] = entry
        if chosen is None:
            _log(verbose, f"seed {seed} {row}: no candidate changes a node")
            continue
        pick = candidates[chosen]
        n_e = pick["n_episodes"] or config.n_detection_episodes
        report = fix_tree(tree, behaviour, make_env=config.env_id, scenario=scenario,
                          n_episodes=n_e, seed=det.start,
                          eval_episodes=config.n_test_episodes, eval_seed=test.start,
                          options=pick["options"])
        mod = report.modification
        before = _summary(report.before_run, info.dt)
        after = _summary(report.after_run, info.dt)
        entry["fix"] = {
            "options": pick["options"], "N1": mod.n1, "N2": mod.n2, "N+": mod.n_plus,
            "nodes_found": len(report.findings), "before": before, "after": after,
            "efficiency": {m: fix_efficiency(before[m], after[m], mod.n_plus, mod.n1)
                           for m in MEASURES},
        }
        trees[f"seed{seed}-{row}"] = mod.tree
        _log(verbose, f"seed {seed} {row}: {target} {_num(before[target])} -> "
                      f"{_num(after[target])}, N+ {mod.n_plus} of {mod.n1}, options "
                      f"{pick['options']} ({time.perf_counter() - t0:.0f} s)")
    return entries, trees


def _seed_in_worker(config: Table3Config, seed: int, expert_path: str, curriculum: list[str],
                    scenario: str, verbose: bool
                    ) -> tuple[dict[str, dict[str, Any]], dict[str, Any]]:
    """:func:`_run_seed` in a worker process: the expert loaded from its file, the env probed."""
    from msviper_gym.experiments.expert import load_run_expert
    from msviper_gym.rollouts import probe_env

    info = probe_env(config.env_id, scenario)
    return _run_seed(config, seed, load_run_expert(Path(expert_path), None), curriculum,
                     scenario, info, verbose)


def run_table3(
    config: Table3Config | None = None,
    *,
    expert: Any = None,
    command: str = "",
    verbose: bool = True,
) -> Table3Result:
    """Run Table III and write its report (``README.md``, ``results.json``, the trees); see
    the module docstring. ``expert`` (an Expert, SB3 model or callable) replaces loading
    ``config.expert``."""
    from msviper_gym.experiments.curriculum import resolve_curriculum
    from msviper_gym.experiments.expert import load_run_expert, resolve_expert_path
    from msviper_gym.report import prepare_output_dir
    from msviper_gym.rollouts import probe_env
    from msviper_gym.seeds import heldout_seeds

    config = config or Table3Config()
    config.validate()
    if expert is not None and min(config.workers, len(config.seeds)) > 1:
        raise Table3Error("workers > 1 loads the expert from its file in every worker; give "
                          "config.expert (a path) instead of an expert object, or workers 1")
    started = time.perf_counter()
    expert_path = resolve_expert_path(
        config.expert if expert is None else None, expert, error=Table3Error, env_id=config.env_id)
    curriculum = resolve_curriculum(config.env_id, config.curriculum, error=Table3Error)
    scenario = config.scenario or curriculum[-1]
    info = probe_env(config.env_id, scenario)
    if info.layout is None:
        raise Table3Error(f"{config.env_id} has no feature layout; the vibration fixes need its "
                          "roll/pitch-rate features")
    out = prepare_output_dir(config.out, prefix="table3", overwrite=config.overwrite,
                             written=WRITTEN)
    expert_obj = load_run_expert(expert_path, expert)
    result = Table3Result(config=config, out=out, curriculum=curriculum, scenario=scenario,
                          command=command)
    result.per_seed = {r: {} for r in config.rows}
    trees: dict[str, Any] = {}

    first = config.seeds[0]
    t0 = time.perf_counter()
    result.expert = _measure(expert_obj, config, scenario,
                             heldout_seeds(first, config.n_test_episodes), info)
    _log(verbose, f"expert on {scenario}: V_b {_num(result.expert['vibration'])}, success "
                  f"{_num(result.expert['success_rate'], 2)} ({time.perf_counter() - t0:.0f} s)")

    workers = min(config.workers, len(config.seeds))
    if workers > 1:
        import multiprocessing
        from concurrent.futures import ProcessPoolExecutor

        with ProcessPoolExecutor(max_workers=workers,
                                 mp_context=multiprocessing.get_context("spawn")) as pool:
            futures = [pool.submit(_seed_in_worker, config, seed, str(expert_path), curriculum,
                                   scenario, verbose) for seed in config.seeds]
            outcomes = [f.result() for f in futures]
    else:
        outcomes = [_run_seed(config, seed, expert_obj, curriculum, scenario, info, verbose)
                    for seed in config.seeds]
    for seed, (entries, seed_trees) in zip(config.seeds, outcomes, strict=True):
        for row, entry in entries.items():
            result.per_seed[row][seed] = entry
        trees.update(seed_trees)
    result.aggregate = aggregate(result)
    result.wall_time = time.perf_counter() - started
    write_report(result, expert_path, trees)
    _log(verbose, f"finished in {result.wall_time:.0f} s; report: {out / 'README.md'}")
    return result


# ---------------------------------------------------------------------------- summaries
def _stats(values: Sequence[Any]) -> dict[str, Any]:
    vals = [float(v) for v in values if v is not None]
    return {"mean": float(np.mean(vals)) if vals else None,
            "std": float(np.std(vals, ddof=1)) if len(vals) > 1 else None,
            "values": [None if v is None else float(v) for v in values]}


def aggregate(result: Table3Result) -> dict[str, dict[str, Any]]:
    """Per row, over the seeds with a fix: mean/std/values of N1, N2, N+, every measure's M1,
    M2, e_O and e_R, success and time to goal before and after."""
    out: dict[str, dict[str, Any]] = {}
    for row, per in result.per_seed.items():
        fixes = [e["fix"] for e in per.values() if e["fix"] is not None]
        agg: dict[str, Any] = {"n_seeds": len(per), "n_fixed": len(fixes)}
        for key in ("N1", "N2", "N+"):
            agg[key] = _stats([f[key] for f in fixes])
        for m in MEASURES:
            for k in ("M1", "M2", "e_O", "e_R"):
                agg[f"{m}.{k}"] = _stats([f["efficiency"][m][k] for f in fixes])
        for k in ("success_rate", "collision_rate", "time_to_goal"):
            agg[f"{k}.before"] = _stats([f["before"][k] for f in fixes])
            agg[f"{k}.after"] = _stats([f["after"][k] for f in fixes])
        out[row] = agg
    return out


def _ms(stat: Mapping[str, Any], digits: int = 3) -> str:
    if stat["mean"] is None:
        return "–"
    text = f"{stat['mean']:.{digits}f}"
    return text + (f" ± {stat['std']:.{digits}f}" if stat["std"] is not None else "")


def readme_text(result: Table3Result, expert_path: Path) -> str:
    """The report: the table beside the paper's, the expert, the options chosen, the command."""
    c = result.config
    paper = PAPER_TABLE3
    lines = [
        "# Table III: vibration and oscillation fixed in a distilled Terrain tree",
        "",
        f"Env `{c.env_id}`, expert `{display_path(expert_path)}`, curriculum E = {', '.join(result.curriculum)};"
        f" fixes chosen on {c.n_detection_episodes} detection episodes and judged on "
        f"{c.n_test_episodes} held-out episodes of `{result.scenario}` per seed; seeds "
        f"{', '.join(map(str, c.seeds))}; n_s = {c.sample_size}; "
        + (f"N = {c.n_iter} iterations per stage" if c.n_iter is not None
           else f"budget {c.budget} trajectories")
        + f" (M = {c.n_trajectories}, n_cv = {c.n_eval_episodes}). Mean ± std over seeds.",
        "",
        "| row | nodes N1 | N2 | N+ | measure | M1 | M2 | e_O | e_R | success before → after |"
        " time to goal (s) before → after |",
        "|---|---|---|---|---|---|---|---|---|---|---|",
    ]
    for row, agg in result.aggregate.items():
        target = ROWS[row][1]
        if not agg["n_fixed"]:
            lines.append(f"| {row} | – | – | 0 | {target} | – | – | – | – | – | – |")
            continue
        lines.append(
            f"| {row} | {_ms(agg['N1'], 1)} | {_ms(agg['N2'], 1)} | {_ms(agg['N+'], 1)} | "
            f"{target} | {_ms(agg[f'{target}.M1'])} | {_ms(agg[f'{target}.M2'])} | "
            f"{_ms(agg[f'{target}.e_O'])} | {_ms(agg[f'{target}.e_R'], 2)} | "
            f"{_ms(agg['success_rate.before'], 2)} → {_ms(agg['success_rate.after'], 2)} | "
            f"{_ms(agg['time_to_goal.before'], 1)} → {_ms(agg['time_to_goal.after'], 1)} |")
    for name in ("vibration", "oscillation"):
        p = paper[name]
        lines.append(f"| paper: {name} | {paper['tree_nodes']} | {paper['tree_nodes']} | "
                     f"{p['N+']} | {name} | {p['M1']} | {p['M2']} | {p['e_O']} | {p['e_R']} |"
                     " – | – |")
    lines += [
        "",
        "The paper's vibration row prints e_O −0.084 and e_R 8.29; its own M1, M2 and N+ give "
        "e_O = (|M2 − M1| / M1) / N+ = 0.094 and e_R = e_O × N1 = 1.60, so those two are not "
        "targets. V_b is the mean over all steps of Σ_k 0.9^k (|ω_roll| + |ω_pitch|), k = 0..3 "
        "(rad/s); oscillation_rate is the share of timesteps in oscillating 5-action windows "
        "(the paper's C_osc sign rule).",
        "",
        "## Every measure before and after",
        "",
        "| row | measure | M1 | M2 | e_O | e_R |",
        "|---|---|---|---|---|---|",
    ]
    for row, agg in result.aggregate.items():
        if not agg["n_fixed"]:
            continue
        for m in MEASURES:
            lines.append(f"| {row} | {m} | {_ms(agg[f'{m}.M1'])} | {_ms(agg[f'{m}.M2'])} | "
                         f"{_ms(agg[f'{m}.e_O'])} | {_ms(agg[f'{m}.e_R'], 2)} |")
    e = result.expert
    lines += [
        "",
        f"The expert on the same held-out seeds (first seed's): V_b {_num(e.get('vibration'))},"
        f" oscillation_rate {_num(e.get('oscillation_rate'))}, success "
        f"{_num(e.get('success_rate'), 2)}, time to goal {_num(e.get('time_to_goal'), 1)} s.",
        "",
        "## Options chosen (detection seeds only)",
        "",
        "| row | seed | tree nodes | candidates | chosen options | kept success | N+ |",
        "|---|---|---|---|---|---|---|",
    ]
    for row, per in result.per_seed.items():
        for seed, entry in per.items():
            fix = entry["fix"]
            lines.append(
                f"| {row} | {seed} | {entry['tree_nodes']} | {len(entry['candidates'])} | "
                f"{'none changes a node' if fix is None else fix['options']} | "
                f"{entry['chosen_kept_success']} | {0 if fix is None else fix['N+']} |")
    lines += [
        "",
        f"Wall time {result.wall_time / 60:.1f} min. Reproduce with:",
        "",
        "```",
        result.command or "msviper experiment table3",
        "```",
        "",
    ]
    return "\n".join(lines)


def write_report(result: Table3Result, expert_path: Path, trees: Mapping[str, Any]) -> None:
    """``README.md``, ``results.json`` and ``trees/<name>.json`` into ``result.out``."""
    import dataclasses

    from msviper_gym._jsonio import write_json
    from msviper_gym.tree import save_tree

    out = result.out
    (out / "trees").mkdir(parents=True, exist_ok=True)
    for name, tree in trees.items():
        save_tree(tree, out / "trees" / f"{name}.json")
    config = {f.name: getattr(result.config, f.name) for f in dataclasses.fields(result.config)}
    write_json(out / "results.json", {
        "command": result.command, "config": config, "expert_path": display_path(expert_path),
        "curriculum": result.curriculum, "scenario": result.scenario,
        "paper": PAPER_TABLE3, "expert": result.expert, "aggregate": result.aggregate,
        "per_seed": {r: {str(s): e for s, e in per.items()}
                     for r, per in result.per_seed.items()},
        "wall_time": result.wall_time,
    })
    (out / "README.md").write_text(readme_text(result, expert_path), encoding="utf-8")
