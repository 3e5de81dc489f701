"""The highway experiment's numbers over seeds and its report (``README.md``, ``results.json``).

* :func:`aggregate`: per policy and scenario, the mean and 95% t interval over seeds of reward
  per timestep, collision rate and mean speed (and over the four scenarios' mean, ``"all"``);
* :func:`cross_failures`: per tree and scenario, in how many seeds the tree fails there
  (:func:`~msviper_gym.experiments.highway.fails` against the expert on the same seeds);
* :func:`write_report`: both files, rewritten after every finished (seed, method);
* :func:`merge_reports`: one report from runs of the same settings on different seeds (seeds
  run side by side in separate processes; every policy of a seed is measured in one run):
  ``python -m msviper_gym.experiments.highway_report --out reports/highway RUN_DIR ...``.
"""

from __future__ import annotations

from collections.abc import Mapping
from pathlib import Path
from typing import Any

import numpy as np

from msviper_gym.experiments.table1.intervals import t_interval
from msviper_gym.report import (
    display_path,
    fmt,
    fmt_interval,
    markdown_table,
    write_json,
    write_text,
)

__all__ = ["MEASURES", "aggregate", "cross_failures", "load_result", "merge_reports",
           "write_report"]

#: The measures of every table: key, heading, cell kind, bounds of its interval.
MEASURES: tuple[tuple[str, str, str, tuple[float, float] | None], ...] = (
    ("reward_per_timestep", "reward/ts", "float", None),
    ("collision_rate", "collision", "percent", (0.0, 1.0)),
    ("mean_speed", "speed (m/s)", "speed", None),
)


def _policies(result: Any) -> list[str]:
    names: list[str] = []
    for per in result.per_seed.values():
        for name in per:
            if name not in names:
                names.append(name)
    return names


def aggregate(result: Any) -> dict[str, dict[str, dict[str, Any]]]:
    """``{policy: {scenario or "all": {measure: t_interval}}}`` over the seeds that measured
    the policy; ``"all"`` is the mean over the scenarios of each seed. Tree policies also get
    ``{"tree": {"n_nodes": ..., "depth": ...}}``."""
    out: dict[str, dict[str, dict[str, Any]]] = {}
    for name in _policies(result):
        runs = [per[name] for per in result.per_seed.values() if name in per]
        entry: dict[str, dict[str, Any]] = {}
        for sc in [*result.curriculum, "all"]:
            entry[sc] = {}
            for key, _head, _kind, bounds in MEASURES:
                if sc == "all":
                    values = [float(np.mean([r[s][key] for s in result.curriculum])) for r in runs
                              if all(r[s][key] is not None for s in result.curriculum)]
                else:
                    values = [r[sc][key] for r in runs if r[sc][key] is not None]
                entry[sc][key] = t_interval(values, bounds=bounds)
        sizes = [t[name] for t in result.trees.values() if name in t]
        if sizes:
            entry["tree"] = {k: t_interval([s[k] for s in sizes])
                             for k in ("n_nodes", "n_leaves", "depth", "fit_seconds")}
        out[name] = entry
    return out


def cross_failures(result: Any) -> dict[str, dict[str, Any]]:
    """``{tree: {scenario: {"failed": k, "seeds": n}}}``: in how many of the ``n`` seeds that
    tested the tree it fails on the scenario (against the expert on the same seeds)."""
    from msviper_gym.experiments.highway import fails

    cfg = result.config
    out: dict[str, dict[str, Any]] = {}
    for name in _policies(result):
        if name == "expert":
            continue
        row: dict[str, Any] = {}
        for sc in result.curriculum:
            flags = [fails(per[name][sc], per["expert"][sc], collision=cfg.fail_collision,
                           reward=cfg.fail_reward)
                     for per in result.per_seed.values() if name in per]
            row[sc] = {"failed": int(sum(flags)), "seeds": len(flags)}
        out[name] = row
    return out


def _label(name: str, hardest: str) -> str:
    if name == f"ssviper[{hardest}]":
        return f"SSVIPER[{hardest}] (hardest alone)"
    return {"msviper": "MSVIPER (all of E)", "viper": f"VIPER[{hardest}]",
            "bc": f"BC[{hardest}]", "expert": "expert (DQN)"}.get(
        name, name.replace("ssviper", "SSVIPER"))


def _interval(stat: Mapping[str, Any], kind: str) -> str:
    if kind == "speed":
        return fmt_interval(stat["mean"], stat["lo"], stat["hi"], "float", digits=1)
    return fmt_interval(stat["mean"], stat["lo"], stat["hi"], kind)


def _scenario_table(result: Any, sc: str) -> str:
    rows = []
    for name, entry in result.aggregate.items():
        cells = [_label(name, result.hardest)]
        cells += [_interval(entry[sc][key], kind) for key, _h, kind, _b in MEASURES]
        tree = entry.get("tree")
        cells.append("–" if tree is None else fmt(tree["n_nodes"]["mean"], "int"))
        if sc != "all":
            fail = result.failures.get(name, {}).get(sc)
            cells.append("–" if fail is None else f"{fail['failed']}/{fail['seeds']}")
        rows.append(cells)
    headers = ["policy", *[h for _k, h, _kd, _b in MEASURES], "nodes"]
    if sc != "all":
        headers.append("fails (seeds)")
    return markdown_table(headers, rows)


def _failure_matrix(result: Any) -> str:
    rows = []
    for name, row in result.failures.items():
        cells = [_label(name, result.hardest)]
        for sc in result.curriculum:
            f = row[sc]
            cells.append(f"{f['failed']}/{f['seeds']}")
        total = sum(1 for sc in result.curriculum if row[sc]["failed"] * 2 > row[sc]["seeds"])
        cells.append(str(total))
        rows.append(cells)
    return markdown_table(["tree", *result.curriculum, "scenarios failed in most seeds"], rows)


def _per_seed_table(result: Any) -> str:
    rows = []
    for seed, per in result.per_seed.items():
        for name, by_sc in per.items():
            tree = result.trees.get(seed, {}).get(name)
            rows.append([seed, _label(name, result.hardest),
                         *[f"{fmt(by_sc[sc]['reward_per_timestep'])} / "
                           f"{fmt(by_sc[sc]['collision_rate'], 'percent')} / "
                           f"{fmt(by_sc[sc]['mean_speed'], digits=1)}" for sc in result.curriculum],
                         "–" if tree is None else tree["n_nodes"],
                         "–" if tree is None else tree["selected"],
                         "–" if tree is None else f"{tree['fit_seconds']:.0f}"])
    return markdown_table(["seed", "policy", *result.curriculum, "nodes", "selected from",
                           "fit s"], rows)


def write_report(result: Any, *, expert_path: Path, env_file: str) -> None:
    """Write ``results.json`` and ``README.md`` into ``result.out``."""
    cfg = result.config
    done, started = result.finished_seeds, list(result.per_seed)
    write_json(result.out / "results.json", {
        "command": result.command,
        "config": {k: v for k, v in vars(cfg).items()},
        "expert": display_path(expert_path),
        "env_file": display_path(env_file),
        "curriculum": result.curriculum,
        "hardest": result.hardest,
        "finished_seeds": done,
        "per_seed": result.per_seed,
        "trees": result.trees,
        "aggregate": result.aggregate,
        "failures": result.failures,
        "wall_seconds": round(result.wall_time, 1),
        "sources": result.sources,
    }, indent=None)
    unfinished = [s for s in cfg.seeds if s not in done]
    status = (f"All {len(done)} seeds finished." if not unfinished else
              f"**Finished seeds: {done or 'none'}; not finished: {unfinished}** (seeds "
              f"started: {started}; a seed's rows below come from the methods it finished).")
    lines = [
        f"# highway-env: one tree for {len(result.curriculum)} scenarios (MSVIPER vs SSVIPER "
        "vs VIPER vs BC)",
        "",
        "Reproduce with:",
        "",
        "```",
        result.command or "msviper experiment highway",
        "```",
        "",
        status + f" Wall time {result.wall_time / 60:.1f} min"
        + (" (the longest of the merged runs, which ran side by side)." if result.sources
           else "."),
        "",
        *([f"Merged from {len(result.sources)} runs of the same settings on different seeds "
           f"({', '.join(f'`{s}`' for s in result.sources)}; one command per run above). "
           "Every policy of a seed was measured in the same run, on the same episodes.", ""]
          if result.sources else []),
        f"Expert `{display_path(expert_path)}`, scenario file `{display_path(env_file)}`, "
        f"curriculum E = {', '.join(result.curriculum)} (the final stage, `{result.hardest}`, is "
        "the one SSVIPER, VIPER and BC are trained on). Every method at the same capacity "
        f"({cfg.max_leaves} leaves, at most {2 * cfg.max_leaves - 1} nodes) and the same budget "
        f"of {cfg.budget if cfg.n_iter is None else 'N x M x |E|'} expert-labelled trajectories "
        f"(M = {cfg.n_trajectories}); n_s = {cfg.sample_size}, n_cv = {cfg.n_eval_episodes} "
        "selection episodes of the final stage; each policy tested on "
        f"{cfg.n_test_episodes} held-out episodes of every scenario per seed (seeds "
        "`msviper_gym.seeds.test_seeds`, the same for every policy, disjoint from every "
        "training and selection episode).",
        "",
        "Cells: mean over seeds [95% t interval over seeds]; collision = share of episodes "
        "that end in a crash; speed = mean ego speed over the episode's steps. A tree *fails* "
        f"on a scenario where its collision rate exceeds the expert's by more than "
        f"{cfg.fail_collision:.0%} points or its reward/ts is below {cfg.fail_reward:.0%} of "
        "the expert's, on the same seeds (rule fixed before the run); `fails` counts seeds.",
        "",
    ]
    if result.aggregate:
        for sc in [*result.curriculum, "all"]:
            title = "mean over the scenarios" if sc == "all" else sc
            lines += [f"## {title}", "", _scenario_table(result, sc)]
        lines += ["## Which trees fail where (seeds failed / seeds tested)", "",
                  _failure_matrix(result),
                  "## Per seed (reward/ts / collision / speed per scenario)", "",
                  _per_seed_table(result)]
    write_text(result.out / "README.md", "\n".join(lines) + "\n")


# ---------------------------------------------------------------------------- merging runs
def load_result(folder: str | Path) -> tuple[Any, dict[str, Any]]:
    """A finished or cut-short run's :class:`~msviper_gym.experiments.highway.HighwayResult`
    read back from its ``results.json``, and the file's data."""
    import json

    from msviper_gym.experiments.highway import HighwayConfig, HighwayError, HighwayResult

    path = Path(folder) / "results.json"
    if not path.is_file():
        raise HighwayError(f"{path} does not exist; expected the folder of a highway run")
    data = json.loads(path.read_text(encoding="utf-8"))
    settings = {k: tuple(v) if isinstance(v, list) else v for k, v in data["config"].items()}
    result = HighwayResult(
        config=HighwayConfig(**settings), out=Path(folder), curriculum=list(data["curriculum"]),
        hardest=data["hardest"], command=data["command"],
        per_seed={int(s): v for s, v in data["per_seed"].items()},
        trees={int(s): v for s, v in data["trees"].items()},
        finished_seeds=[int(s) for s in data["finished_seeds"]],
        wall_time=float(data["wall_seconds"]))
    return result, data


def merge_reports(out: str | Path, folders: list[str | Path]) -> Any:
    """One report in ``out`` from the runs in ``folders``: the same settings but their seeds
    and report folder (else a one-line error naming the first difference); each seed taken
    from the first run that finished it (a seed no run finished, from the first run that has
    it). The trees are copied into ``out/trees``; the README lists every run's command."""
    import dataclasses
    import shutil

    from msviper_gym.experiments.highway import HighwayError, HighwayResult

    runs = [load_result(f) for f in folders]
    if not runs:
        raise HighwayError("merge needs at least one run folder")
    first, data = runs[0]
    ignore = {"seeds", "out", "overwrite"}
    for other, _ in runs[1:]:
        for f in dataclasses.fields(first.config):
            if f.name not in ignore and getattr(other.config, f.name) != getattr(first.config, f.name):
                raise HighwayError(
                    f"{other.out}: {f.name} = {getattr(other.config, f.name)!r}, but "
                    f"{first.out} has {getattr(first.config, f.name)!r}; only runs of the same "
                    "settings merge")
    owner: dict[int, HighwayResult] = {}
    for run, _ in runs:
        for seed in run.per_seed:
            if seed not in owner or (seed in run.finished_seeds
                                     and seed not in owner[seed].finished_seeds):
                owner[seed] = run
    seeds = sorted(owner)
    config = dataclasses.replace(first.config, seeds=tuple(seeds), out=str(out))
    merged = HighwayResult(
        config=config, out=Path(out), curriculum=first.curriculum, hardest=first.hardest,
        command="\n".join(dict.fromkeys(run.command for run, _ in runs)),
        per_seed={s: owner[s].per_seed[s] for s in seeds},
        trees={s: owner[s].trees.get(s, {}) for s in seeds},
        finished_seeds=[s for s in seeds if s in owner[s].finished_seeds],
        wall_time=max(run.wall_time for run, _ in runs),
        sources=[display_path(run.out) for run, _ in runs])
    trees = merged.out / "trees"
    trees.mkdir(parents=True, exist_ok=True)
    for seed in seeds:
        source = owner[seed].out / "trees"
        if source.resolve() != trees.resolve():
            for f in source.glob(f"seed{seed}-*"):
                shutil.copy2(f, trees / f.name)
    merged.aggregate = aggregate(merged)
    merged.failures = cross_failures(merged)
    write_report(merged, expert_path=Path(data["expert"]), env_file=data["env_file"])
    return merged


def main(argv: list[str] | None = None) -> int:
    """``python -m msviper_gym.experiments.highway_report --out DIR RUN_DIR [RUN_DIR ...]``:
    merge highway runs of different seeds into one report."""
    import argparse

    parser = argparse.ArgumentParser(prog="python -m msviper_gym.experiments.highway_report",
                                     description=main.__doc__)
    parser.add_argument("--out", required=True)
    parser.add_argument("runs", nargs="+")
    args = parser.parse_args(argv)
    merged = merge_reports(args.out, args.runs)
    print(merged.out / "README.md")
    return 0


if __name__ == "__main__":  # pragma: no cover
    raise SystemExit(main())
