"""Run Table I: distil with every method and seed, test on held-out episodes, sweep, report.

For every seed ``s`` and every method of the config, top to bottom (:func:`run_table1`):

1. distil the expert with the method's preset (:mod:`msviper_gym.distill.presets`), the shared
   budget and capacity, seed ``s``, in the env of the expert's manifest (its ``env_kwargs``, e.g.
   the 6-action set), with a run directory ``out/runs/seed<s>-<method>`` (so a killed run
   resumes, and the dataset D is kept for steps 3-4);
2. test the expert and the selected tree on the final stage with ``n_test`` held-out episodes,
   reset with :func:`msviper_gym.seeds.test_seeds` of ``s`` (checked disjoint from every
   training and selection episode), keeping every episode's row;
3. the capacity sweep (:mod:`.sweep`): the tree refit at each capacity on the method's own D',
   each tested on the same held-out episodes;
4. the tree size against final-stage samples (:mod:`.curves`).

Every measure is written to ``results.json`` first; the README and the figures are drawn from
it (:mod:`.write`). Every number of the run is one of our defaults, fixed before running: the
budget of 400 expert-labelled trajectories, 128 leaves, M = 10, n_s = 30,000, n_cv = 20 (the
paper gives none of them for Table I).
"""

from __future__ import annotations

import json
import os
import platform
import time
from dataclasses import asdict, dataclass, field
from datetime import datetime
from pathlib import Path
from typing import Any

from msviper_gym.experiments.table1.config import (
    EPISODE_KEYS,
    LABELS,
    Table1Config,
    Table1Error,
    paper_row,
)

__all__ = ["Table1Result", "expert_env_kwargs", "run_table1"]

#: The files and folders a Table I report writes (``--resume`` rewrites them; ``runs/`` stays).
WRITTEN = ("README.md", "results.json", "capacity_sweep.png", "size_vs_samples.png",
           "size_vs_samples.csv", "capacity_sweep.csv", "trees/", ".gitignore")


@dataclass
class Table1Result:
    """What :func:`run_table1` measured (``data`` is ``results.json``); the report is in
    ``out``."""

    config: Table1Config
    out: Path
    data: dict[str, Any] = field(default_factory=dict)
    wall_time: float = 0.0
    command: str = ""


def expert_env_kwargs(expert_path: Path) -> dict[str, Any]:
    """The ``env_kwargs`` the expert was trained with (its ``manifest.json`` beside the
    ``.zip``), so the tree is distilled and tested in the expert's action set; ``{}`` without
    a manifest (:func:`msviper_gym.experiments.expert.expert_env_kwargs`)."""
    from msviper_gym.experiments.expert import expert_env_kwargs as read

    return read(expert_path, error=Table1Error)


#: BC spends its budget in one iteration of every trajectory: N and M do not apply to it.
_BC_OWN = ("n_iter", "n_trajectories")


def _distiller(method: str, config: Table1Config, scenarios: list[str], seed: int,
               run_dir: Path) -> Any:
    """The method's preset with the run's shared settings; N/M/n_s/n_cv only when given, so
    the presets' own budgets and sample sizes hold."""
    from msviper_gym.distill import make_distiller

    overrides: dict[str, Any] = dict(
        scenarios=scenarios,
        budget=config.budget,
        max_leaf_nodes=config.max_leaf_nodes,
        trajectory_length=config.trajectory_length,
        eval_max_steps=config.max_steps,
        seed=seed,
        run_dir=str(run_dir),
        verbose=0,
    )
    for key in ("n_iter", "n_trajectories", "sample_size", "n_eval_episodes"):
        value = getattr(config, key)
        if value is not None and not (method == "bc" and key in _BC_OWN):
            overrides[key] = value
    return make_distiller(method, **overrides)


def _episode_rows(ev: Any) -> list[dict[str, Any]]:
    """Every test episode's row: :data:`EPISODE_KEYS` and the per-episode info the env
    declares (FindFollow-v0's ``following_share``)."""
    keep = (*EPISODE_KEYS, *ev.info.get("episode_info", ()))
    return [{k: row.get(k) for k in keep} for row in ev.episodes]


def _test(policy: Any, factory: Any, scenario: str, config: Table1Config, start: int,
          cache: Path | None) -> dict[str, Any]:
    """The test summary and episode rows of ``policy`` (read from ``cache`` when there)."""
    from msviper_gym.evaluation import evaluate

    if cache is not None and cache.is_file():
        return json.loads(cache.read_text())
    ev = evaluate(policy, factory, scenario, config.n_test_episodes, start,
                  max_steps=config.max_steps)
    s = ev.summary
    entry = {
        "reward_per_timestep": s["reward_per_timestep"],
        "episode_time": s["mean_episode_time"],
        "success_rate": s["success_rate"],
        "collision_rate": s["collision_rate"],
        "timeout_rate": s["timeout_rate"],
        "mean_length": s["mean_length"],
        # the means of the env's declared per-episode info (``mean_following_share``)
        **{f"mean_{k}": s.get(f"mean_{k}") for k in ev.info.get("episode_info", ())},
        "episodes": _episode_rows(ev),
    }
    if cache is not None:
        from msviper_gym import report

        report.write_json(cache, entry)
    return entry


def run_table1(
    config: Table1Config | None = None,
    *,
    expert: Any = None,
    command: str = "",
    verbose: bool = True,
) -> Table1Result:
    """Run the Table I experiment and write its report; see the module docstring.

    ``expert`` (an Expert, SB3 model or callable) replaces loading ``config.expert``.
    """
    from rich.console import Console

    from msviper_gym.experiments.curriculum import resolve_curriculum
    from msviper_gym.experiments.expert import load_run_expert, resolve_expert_path
    from msviper_gym.experiments.table1.curves import final_stage_rows, size_against_samples
    from msviper_gym.experiments.table1.sweep import refit_trees
    from msviper_gym.experiments.table1.write import write_report
    from msviper_gym.report import prepare_output_dir
    from msviper_gym.rollouts import GymEnvFactory
    from msviper_gym.seeds import test_seeds, used_seeds

    config = config or Table1Config()
    config.validate()
    started = time.perf_counter()
    console = Console()
    expert_path = resolve_expert_path(config.expert, expert, error=Table1Error)
    if config.resume and config.out is None:
        raise Table1Error("--resume needs --out, the folder of the run to resume")
    out = prepare_output_dir(config.out, prefix="table1", overwrite=config.resume,
                             written=WRITTEN)
    (out / ".gitignore").write_text("# the distillation run directories (datasets D)\nruns/\n")
    expert_obj = load_run_expert(expert_path, expert)
    env_kwargs = expert_env_kwargs(expert_path) if expert is None else {}
    factory = GymEnvFactory(config.env_id, **env_kwargs)
    scenarios = resolve_curriculum(config.env_id, config.curriculum, error=Table1Error)
    final = scenarios[-1]
    capacities = () if config.no_sweep else tuple(sorted(set(config.capacities)))
    per_seed: dict[str, dict[str, Any]] = {}
    trees: dict[str, Any] = {}

    def say(text: str) -> None:
        if verbose:
            console.print(f"[{datetime.now():%H:%M:%S}] {text}", highlight=False, markup=False)

    for seed in config.seeds:
        test = test_seeds(seed, config.n_test_episodes)
        row: dict[str, Any] = {}
        distillers: dict[str, Any] = {}
        for method in config.methods:
            run_dir = out / "runs" / f"seed{seed}-{method}"
            t0 = time.perf_counter()
            d = _distiller(method, config, scenarios, seed, run_dir)
            d.fit(expert_obj, factory, resume=True)
            distillers[method] = d
            trees[f"seed{seed}-{method}"] = d.tree_
            say(f"seed {seed} {LABELS[method]}: {d.tree_.node_count} nodes, depth "
                f"{d.tree_.depth}, {len(d.history_)} iterations, {d.history_[-1]['samples']} "
                f"samples ({time.perf_counter() - t0:.0f} s)")
        train, select = used_seeds(distillers)
        if set(test) & (train | select):
            raise Table1Error(f"seed {seed}: test seeds overlap the distillation's seeds")
        cache_root = out / "runs"
        entry = _test(expert_obj, factory, final, config, test.start,
                      cache_root / f"seed{seed}-expert-test.json")
        row["expert"] = {**entry, "nodes": None, "depth": None}
        say(f"seed {seed} expert: reward/ts {entry['reward_per_timestep']:.3f}, success "
            f"{entry['success_rate']:.0%}")
        for method, d in distillers.items():
            run_dir = out / "runs" / f"seed{seed}-{method}"
            entry = _test(d.policy_, factory, final, config, test.start, run_dir / "test.json")
            entry.update(
                nodes=int(d.tree_.node_count),
                depth=int(d.tree_.depth),
                best_index=int(d.best_index_),
                iterations=len(d.history_),
                total_samples=int(d.history_[-1]["samples"]),
                final_stage_samples=int(sum(
                    r["new_samples"] for r in d.history_ if r["stage"] == len(d.scenarios_) - 1)),
                fit_time=float(d.fit_time_),
                history=[{k: v for k, v in r.items() if k not in ("eval_trials",
                                                                   "capacity_search")}
                         for r in d.history_],
            )
            say(f"seed {seed} {LABELS[method]}: reward/ts {entry['reward_per_timestep']:.3f}, "
                f"success {entry['success_rate']:.0%}, {entry['nodes']} nodes")
            # 3. the capacity sweep (the default capacity is the selected tree: reuse its test)
            sweep: dict[str, Any] = {}
            if capacities:
                refits = refit_trees(d, run_dir, capacities)
                for cap, tree in refits.items():
                    if cap == config.max_leaf_nodes:
                        test_entry = {k: v for k, v in entry.items() if k in (
                            "reward_per_timestep", "success_rate", "collision_rate",
                            "episode_time", "episodes")}
                    else:
                        test_entry = _test(tree, factory, final, config, test.start,
                                           run_dir / f"sweep-{cap}.json")
                    sweep[str(cap)] = {**test_entry, "nodes": int(tree.node_count),
                                       "depth": int(tree.depth)}
                say(f"seed {seed} {LABELS[method]} sweep: " + ", ".join(
                    f"{c}: {v['reward_per_timestep']:.3f}" for c, v in sweep.items()))
            entry["sweep"] = sweep
            # 4. tree size against final-stage samples
            X, y = final_stage_rows(d, run_dir)
            entry["size_curve"] = size_against_samples(X, y, config.curve_samples, seed)
            entry["final_stage_rows"] = len(y)
            row[method] = entry
        row["_seeds"] = {
            "test_seeds": [test.start, test.stop - 1],
            "training_seeds_used": len(train),
            "selection_seeds_used": len(select),
        }
        per_seed[str(seed)] = row

    wall = time.perf_counter() - started
    data = {
        "command": command,
        "config": asdict(config),
        "scenarios": scenarios,
        "final_stage": final,
        "expert": {"path": str(expert_path), "fingerprint": expert_obj.fingerprint(),
                   "env_kwargs": env_kwargs,
                   "n_actions": int(next(iter(trees.values())).n_actions) if trees else None},
        "presets": _preset_settings(config),
        "per_seed": per_seed,
        "paper": (row.to_dict() if (row := paper_row(config.env_id)) is not None else None),
        "wall_time": wall,
        "machine": f"{platform.platform()} ({os.cpu_count()} CPUs)",
        "created": datetime.now().isoformat(timespec="seconds"),
    }
    from msviper_gym import report

    # Compact: the per-episode rows of every seed and method make an indented file twice as
    # large (2.4 MB for the committed 3-seed table), and the README is the readable view.
    report.write_json(out / "results.json", data, indent=None)
    (out / "trees").mkdir(parents=True, exist_ok=True)
    for name, tree in trees.items():
        tree.save(out / "trees" / f"{name}.json")
    write_report(data, out)
    say(f"table1 finished in {wall:.0f} s; the report is {out / 'README.md'}")
    return Table1Result(config=config, out=out, data=data, wall_time=wall, command=command)


def _preset_settings(config: Table1Config) -> dict[str, Any]:
    """Each method's Distiller settings as run (preset, then the run's overrides)."""
    from msviper_gym.distill.presets import PRESETS

    out = {}
    for m in config.methods:
        s = dict(PRESETS[m])
        s.update(budget=config.budget, max_leaf_nodes=config.max_leaf_nodes)
        for key in ("n_iter", "n_trajectories", "sample_size", "n_eval_episodes"):
            if getattr(config, key) is not None and not (m == "bc" and key in _BC_OWN):
                s[key] = getattr(config, key)
        out[m] = s
    return out
