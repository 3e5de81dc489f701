"""The report of a demo run: README.md, metrics.json and the files they link, written by
:func:`write_report`, the last step of :data:`msviper_gym.experiments.demo.PIPELINE`.

README.md puts the results table first, then the pictures, the trees and every setting (see
:func:`_readme`); metrics.json holds everything measured (see :func:`metrics_document`). Both
read the :class:`~msviper_gym.experiments.demo.DemoRun` the earlier steps filled in; this module
imports nothing from :mod:`msviper_gym.experiments.demo` (it is the other way round).
"""

from __future__ import annotations

import os
import platform
import time
from collections.abc import Mapping, Sequence
from dataclasses import asdict
from datetime import datetime
from pathlib import Path
from typing import TYPE_CHECKING, Any

from msviper_gym._provenance import package_versions as _versions

if TYPE_CHECKING:
    from msviper_gym.experiments.demo import DemoRun, PolicyEntry

__all__ = ["FIXED_LABELS", "LABELS", "metrics_document", "write_report"]


#: Display names of the policies the demo makes.
LABELS = {
    "expert": "Expert NN",
    "ssviper": "SSVIPER",
    "msviper": "MSVIPER",
    "msviper_fixed": "MSVIPER, freezing fixed",
}

#: Display name of the fixed MSVIPER tree, by the fix that edited it.
FIXED_LABELS = {
    "freezing": LABELS["msviper_fixed"],
    "vibration": "MSVIPER, vibration fixed",
}


#: Levels of the MSVIPER tree drawn in the report's picture.
TREE_PICTURE_DEPTH = 4


def write_report(run: DemoRun) -> None:
    """Write the report directory (see :func:`_readme` for what README.md holds)."""
    from msviper_gym import report

    out = run.out
    files: dict[str, str] = {}
    # trees: text, DOT, JSON
    for name, entry in run.policies.items():
        if entry.tree is not None:
            for kind, path in report.write_tree_files(entry.tree, out / "trees", name).items():
                files[f"tree {name} {kind}"] = _rel(path, out)
    # the top levels of the MSVIPER tree as a picture (matplotlib only)
    main = run.policies.get("msviper")
    if main is not None and main.tree is not None:
        files["plot tree top"] = _rel(
            report.plot_tree_top(
                main.tree,
                out / "plots" / "msviper_tree_top.png",
                max_depth=TREE_PICTURE_DEPTH,
                title=(
                    f"MSVIPER tree: top {TREE_PICTURE_DEPTH} levels of {main.tree.n_nodes} "
                    f"nodes ({main.tree.n_leaves} leaves, depth {main.tree.depth})"
                ),
            ),
            out,
        )
    # tree size and reward against samples, and its data
    histories = {LABELS.get(k, k): [d.history_] for k, d in run.distillers.items()}
    if histories:
        selected = {LABELS.get(k, k): [d.best_index_] for k, d in run.distillers.items()}
        files["plot learning curves"] = _rel(
            report.plot_learning_curves(
                histories,
                out / "plots" / "learning_curves.png",
                selected=selected,
                title=f"Tree size and reward against samples ({run.config.env_id})",
            ),
            out,
        )
        files["data learning curves"] = _rel(
            report.write_csv(
                out / "plots" / "learning_curves.csv", _CURVE_COLUMNS, _curve_rows(run.distillers)
            ),
            out,
        )
    # trajectories
    for name, traj in run.trajectories.items():
        files[f"trajectory {name}"] = _rel(
            report.plot_trajectory(traj, out / "trajectories" / f"{name}.png"), out
        )
    if run.trajectories:
        files["trajectories compared"] = _rel(
            report.plot_trajectories(
                {run.policies[k].label: t for k, t in run.trajectories.items()},
                out / "trajectories" / "all.png",
            ),
            out,
        )
        files["trajectory data"] = _rel(
            report.write_json(
                out / "trajectories" / "trajectories.json",
                {k: _trajectory_data(t) for k, t in run.trajectories.items()},
            ),
            out,
        )
    # the freezing fix: its report, the edited tree with the edited nodes highlighted, and the
    # same episode before and after
    if run.fix is not None:
        from msviper_gym.tree.export import export_graphviz

        kind = run.fix_kind or "freezing"
        env = _env_demo(run)
        fix_dir = out / "fix"
        files["fix report"] = _rel(
            report.write_json(fix_dir / f"{kind}.json", run.fix.to_dict()), out
        )
        report.write_text(fix_dir / f"{kind}.md", run.fix.to_markdown())
        files["fix report text"] = _rel(fix_dir / f"{kind}.md", out)
        edited = run.fix.modification.diff.nodes
        report.write_text(
            fix_dir / "msviper_fixed.dot", export_graphviz(run.fix.tree, highlight=edited)
        )
        files["fix tree dot"] = _rel(fix_dir / "msviper_fixed.dot", out)
        for key, traj in run.fix_trajectories.items():
            files[f"fix trajectory {key}"] = _rel(
                report.plot_trajectory(traj, fix_dir / f"{key}.png"), out
            )
        if len(run.fix_trajectories) == 2:
            files["fix trajectories compared"] = _rel(
                report.plot_trajectories(
                    {t.policy: t for t in run.fix_trajectories.values()},
                    fix_dir / "before_after.png",
                    **_series_options(env),
                ),
                out,
            )
        if env.series is not None and run.fix_trajectories:
            files["fix trajectory data"] = _rel(
                report.write_json(fix_dir / "trajectories.json",
                                  {k: _trajectory_data(t) for k, t in
                                   run.fix_trajectories.items()}),
                out,
            )
    # the verification: the witness, the repaired tree, both verifications
    v = run.verification
    if v.get("report") is not None:
        files["verify witness"] = _rel(v["witness_picture"], out)
        for kind, path in report.write_tree_files(
            v["report"].tree, out / "verify", "msviper_repaired"
        ).items():
            files[f"verify tree {kind}"] = _rel(path, out)
        files["verify results"] = _rel(
            report.write_json(out / "verify" / "verification.json", verification_document(run)),
            out,
        )
    # every test episode, then every metric
    files["episodes"] = _rel(
        report.write_json(
            out / "episodes.json",
            {
                name: {stage: ev.to_dict() for stage, ev in stages.items()}
                for name, stages in run.evaluations.items()
            },
        ),
        out,
    )
    files["metrics"] = "metrics.json"
    files["report"] = "README.md"
    run.files = files
    run.wall_time = time.perf_counter() - run.started
    report.write_json(out / "metrics.json", metrics_document(run))
    report.write_text(out / "README.md", _readme(run))


_CURVE_COLUMNS = (
    "method",
    "iteration",
    "scenario",
    "samples",
    "train_samples",
    "nodes",
    "depth",
    "reward_per_timestep",
    "success_rate",
    "selected",
)


def _curve_rows(distillers: Mapping[str, Any]) -> list[list[Any]]:
    rows = []
    for name, d in distillers.items():
        for row in d.history_:
            rows.append(
                [
                    name,
                    row["iteration"],
                    row["scenario"],
                    row["samples"],
                    row["train_samples"],
                    row["nodes"],
                    row["depth"],
                    row["reward_per_timestep"],
                    row["success_rate"],
                    row["iteration"] == d.best_index_,
                ]
            )
    return rows


def _env_demo(run: DemoRun) -> Any:
    """What the demo does in the run's env (``run.env_demo``, an ``EnvDemo``)."""
    return run.env_demo


def _series_options(env: Any) -> dict[str, Any]:
    """``plot_trajectories`` options of the env's :class:`EnvDemo` (none for Indoor)."""
    out: dict[str, Any] = {}
    if env.series is not None:
        out.update(series=env.series, series_label=env.series_label)
    if env.crop is not None:
        out["crop"] = env.crop
    return out


def _trajectory_data(traj: Any) -> dict[str, Any]:
    """A trajectory for ``trajectories.json``: its summary, the robot's path and, where the
    env gives them, the followed person's path and the per-step series."""
    data = {**traj.summary(), "path": traj.poses[:, :2]}
    if traj.target_path is not None:
        data["person_path"] = traj.target_path
    for key, values in traj.series.items():
        data[key] = values
    return data


def _rel(path: Path, root: Path) -> str:
    return path.relative_to(root).as_posix()


def _tree_shape(entry: PolicyEntry) -> tuple[int | None, int | None]:
    if entry.tree is None:
        return None, None
    return int(entry.tree.node_count), int(entry.tree.depth)


def _history_rows(history: Sequence[Mapping[str, Any]]) -> list[dict[str, Any]]:
    return [{k: v for k, v in row.items() if k != "eval_trials"} for row in history]


def metrics_document(run: DemoRun) -> dict[str, Any]:
    """Everything measured, in one JSON document."""
    policies = {}
    for name, entry in run.policies.items():
        nodes, depth = _tree_shape(entry)
        policies[name] = {
            "label": entry.label,
            "source": entry.source,
            "nodes": nodes,
            "depth": depth,
            "test": {stage: ev.summary for stage, ev in run.evaluations.get(name, {}).items()},
        }
    distillation = {
        name: {
            "params": {k: v for k, v in d.get_params().items() if k != "verbose"},
            "best_index": d.best_index_,
            "selection": d.selection_,
            "dataset": d.dataset_,
            "scenarios": d.scenarios_,
            "eval_scenarios": d.eval_scenarios_,
            "fit_time": d.fit_time_,
            "history": _history_rows(d.history_),
        }
        for name, d in run.distillers.items()
    }
    return {
        "command": run.command,
        "config": asdict(run.config),
        "expert": run.expert_info,
        "env_id": run.config.env_id,
        "scenarios": run.scenarios,
        "final_stage": run.final_stage if run.scenarios else None,
        "test_stages": run.test_stages if run.scenarios else [],
        "seeds": run.seeds,
        "policies": policies,
        "distillation": distillation,
        "trajectories": {k: t.summary() for k, t in run.trajectories.items()},
        "env_kwargs": run.env_kwargs,
        "fix_kind": run.fix_kind,
        "fix_plan": run.fix_plan,
        "verification": verification_document(run) if run.verification else None,
        "files": run.files,
        "step_times": run.step_times,
        "wall_time": run.wall_time,
        "versions": _versions(),
        "platform": platform.platform(),
        "created": datetime.now().isoformat(timespec="seconds"),
    }


def verification_document(run: DemoRun) -> dict[str, Any]:
    """The verify-and-repair step as JSON: the chosen property, both verifications of the
    whole spec, the repair's notes and N+, the measured before/after."""
    v = run.verification
    out: dict[str, Any] = {"spec": v.get("spec"), "skipped": v.get("skipped"),
                           "note": v.get("note")}
    for key in ("before", "after"):
        if v.get(key) is not None:
            out[f"verification_{key}"] = v[key].to_dict(max_violations=3)
    if v.get("property") is not None:
        out["property"] = v["property"].name
        out["repair_spec"] = v.get("repair_spec")
        out["witness"] = v["witness"].to_dict(v["before"].compiled.domain)
    rep = v.get("report")
    if rep is not None:
        mod = rep.modification
        out["repair"] = {"n_plus": mod.n_plus, "n1": mod.n1, "n2": mod.n2, "notes": mod.notes}
        out["measured"] = v.get("measured")
    return out


def _readme(run: DemoRun) -> str:
    """README.md: the results table first, then the pictures, the trees and every setting."""
    from msviper_gym.report import fmt, markdown_table
    from msviper_gym.tree.export import export_text

    c = run.config
    final = run.final_stage
    lines = [f"# MSVIPER demo: {c.env_id}", ""]
    ms = run.distillers.get("msviper")
    ss = run.distillers.get("ssviper")
    size = (
        f" The selected MSVIPER tree has **{ms.tree_.n_nodes} nodes** ({ms.tree_.n_leaves} "
        f"leaves, depth {ms.tree_.depth})." if ms is not None else ""
    )
    budget = (
        f"the same budget of {c.budget} expert-labelled trajectories each"
        if c.budget is not None else f"N = {c.n_iter} iterations per stage"
    )
    lines.append(
        f"The expert `{run.expert_path.name}` was distilled into decision trees with SSVIPER "
        f"(VIPER on the final stage, `{final}`"
        + (f", {len(ss.history_)} iterations" if ss is not None else "")
        + f") and MSVIPER (DAgger on each stage of {' → '.join(f'`{s}`' for s in run.scenarios)}"
        + (f", {len(ms.history_)} iterations" if ms is not None else "")
        + f", linear stage weights): {budget}, at most {c.max_leaf_nodes} leaves, M = "
        f"{c.n_trajectories or 10} trajectories per iteration, n_s = "
        f"{c.sample_size or 30_000:,} samples per tree, the best candidate by n_cv = "
        f"{c.n_eval_episodes or 20} trials on the final stage. These are our defaults (the "
        "paper gives none of them for Table I). "
        f"Every policy was then tested on {c.n_test_episodes} held-out episodes per stage "
        "(seeds no training or selection episode used)." + size
        + (
            " **Quick budget** (`--quick`): the numbers only show that the pipeline runs."
            if c.quick
            else ""
        )
    )
    lines += [
        "",
        f"## Results on the final stage (`{final}`, {c.n_test_episodes} test episodes)",
        "",
    ]
    env = _env_demo(run)
    headers = [
        "policy",
        "reward/ts (test)",
        "nodes",
        "depth",
        "episode time (s)",
        "success",
        "collision",
        "timeout",
    ]
    if env.series is not None:
        headers.append(env.series_label or env.series)
    rows = []
    ours: dict[str, dict[str, Any]] = {}
    for name, entry in run.policies.items():
        s = run.summary(name)
        nodes, depth = _tree_shape(entry)
        ours[name] = {
            "reward_per_timestep": s["reward_per_timestep"],
            "nodes": nodes,
            "depth": depth,
            "episode_time": s["mean_episode_time"],
        }
        rows.append(
            [
                entry.label,
                fmt(s["reward_per_timestep"]),
                fmt(nodes, "int"),
                fmt(depth, "int"),
                fmt(s["mean_episode_time"], digits=2),
                fmt(s["success_rate"], "percent"),
                fmt(s["collision_rate"], "percent"),
                fmt(s["timeout_rate"], "percent"),
                *([fmt(s.get(env.series))] if env.series is not None else []),
            ]
        )
    lines.append(markdown_table(headers, rows))
    lines.append(
        "reward/ts: total reward over total steps of all test episodes (Table I's measure); "
        "episode time: mean simulated seconds per episode; success, collision and timeout: "
        "share of test episodes ending so."
        + (
            f" Episodes were cut at {c.max_steps} steps (`max_steps`), so some end in none of "
            "the three."
            if c.max_steps
            else ""
        )
        + (
            f" {env.series_label or env.series}: `info[{env.series!r}]` averaged over every "
            "step of every test episode."
            if env.series is not None
            else ""
        )
    )
    paper = _paper_table1(c.env_id)
    lines += ["", "What these numbers show (computed from the table above):", ""]
    lines += [f"- {text}" for text in _findings(ours, paper)]
    if paper is not None:
        name, rows_ = paper
        lines += ["", f"The paper's Table I ({name}), for reference:", ""]
        lines.append(
            markdown_table(
                ["policy", "reward/ts (test)", "nodes", "depth", "runtime (s)"],
                [
                    [
                        LABELS.get(k, k),
                        fmt(v["reward_per_timestep"], digits=2),
                        fmt(v["nodes"], "int"),
                        fmt(v["depth"], "int"),
                        fmt(v["episode_time"], digits=2),
                    ]
                    for k, v in rows_.items()
                ],
            )
        )
    if len(run.test_stages) > 1:
        lines += [
            "",
            "## Every stage",
            "",
            f"reward/ts (test) and success rate per stage, {c.n_test_episodes} episodes each:",
            "",
        ]
        stage_rows = []
        for name, entry in run.policies.items():
            cells = [entry.label]
            for stage in run.test_stages:
                s = run.summary(name, stage)
                cells.append(
                    f"{fmt(s['reward_per_timestep'])} · {fmt(s['success_rate'], 'percent')}"
                )
            stage_rows.append(cells)
        lines.append(markdown_table(["policy", *[f"`{s}`" for s in run.test_stages]], stage_rows))
    if run.fix_plan:
        lines += (_vibration_section(run) if run.fix_kind == "vibration" else _fix_section(run))
    if run.verification:
        lines += _verify_section(run)
    if "plot learning curves" in run.files:
        lines += [
            "",
            "## Tree size and reward against samples",
            "",
            f"![tree size and reward against samples]({run.files['plot learning curves']})",
            "",
            "One point per iteration (candidate tree): its node count and its reward/ts in "
            "the selection trials, against the samples aggregated in D so far; the star is "
            "the selected tree; dotted lines mark where MSVIPER moves to the next stage. "
            "Both methods' selection trials run on the final stage. "
            f"Data: [`{run.files['data learning curves']}`]"
            f"({run.files['data learning curves']}).",
        ]
    if run.trajectories:
        lines += [
            "",
            f"## Trajectories (`{final}`, seed {c.test_seed})",
            "",
            "Every policy from the same start in the same world (test episode 0). The "
            "background is the env's own rendering at the start; the line is the robot's "
            "path, " + _tracks_text(run) + "; the end marker is a star "
            "(goal reached), a cross (collision) or a square (timeout).",
            "",
            f"![all policies]({run.files['trajectories compared']})",
            "",
        ]
        for name, traj in run.trajectories.items():
            label = run.policies[name].label
            lines.append(
                f"**{label}**: {traj.outcome} after {traj.duration:.1f} s, reward "
                f"{traj.total_reward:.2f}."
            )
            lines += ["", f"![{label}]({run.files[f'trajectory {name}']})", ""]
    trees = [(n, e) for n, e in run.policies.items() if e.tree is not None]
    if trees:
        lines += ["## The trees", ""]
        for name, entry in trees:
            nodes, depth = _tree_shape(entry)
            lines.append(
                f"**{entry.label}** ({nodes} nodes, depth {depth}; {entry.source}): "
                f"[text]({run.files[f'tree {name} text']}), "
                f"[Graphviz DOT]({run.files[f'tree {name} dot']}) (`dot -Tsvg`), "
                f"[JSON]({run.files[f'tree {name} json']}) (`DecisionTree.load`, "
                "`msviper tree show`)."
            )
            lines.append("")
        main = run.policies.get("msviper", trees[-1][1])
        if "plot tree top" in run.files:
            lines += [
                f"The top {TREE_PICTURE_DEPTH} levels of the {main.label} tree (left branch: "
                "the test holds; grey boxes stand for the subtree below, with its stored "
                "majority action):",
                "",
                f"![the top of the MSVIPER tree]({run.files['plot tree top']})",
                "",
            ]
        lines += [
            f"The top of the {main.label} tree (depth ≤ 3):",
            "",
            "```",
            export_text(main.tree, max_depth=3, decimals=2).rstrip(),
            "```",
            "",
        ]
    lines += ["## Settings and seeds", ""]
    settings = [
        ["command", f"`{run.command}`" if run.command else "(library call)"],
        ["env", f"`{c.env_id}`"],
        ["env kwargs (from the expert's manifest.json)", f"`{run.env_kwargs}`"],
        ["action set", f"{run.actions.name} ({run.actions.n} actions)" if run.actions
         is not None else "n/a"],
        ["expert", f"`{run.expert_info.get('path')}`"],
        ["expert sha256", f"`{run.expert_info.get('sha256')}`"],
        ["expert fingerprint", f"`{run.expert_info.get('fingerprint')}`"],
        ["curriculum E", " → ".join(run.scenarios)],
        ["budget (expert-labelled trajectories per method)", c.budget or "none (N x M per stage)"],
        ["capacity (max leaves)", c.max_leaf_nodes],
        ["N (iterations per stage)", c.n_iter or "from the budget"],
        ["M (trajectories per iteration)", c.n_trajectories or "the presets' (10)"],
        ["l_t (trajectory length)", c.trajectory_length or "env time limit"],
        ["n_s (samples per tree)", f"{c.sample_size:,}" if c.sample_size else "the presets' "
         "(30,000)"],
        ["n_cv (selection trials per candidate)", c.n_eval_episodes or "the presets' (20)"],
        ["test episodes per stage", c.n_test_episodes],
        ["test stages", ", ".join(run.test_stages)],
        ["episode step cap", c.max_steps or "env time limit"],
        ["seed (distillation)", c.seed],
        [
            "training episode seeds",
            _range(run.seeds.get("training_seed_range"))
            + f" ({run.seeds.get('training_seeds_used', 0)} seeds)",
        ],
        [
            "selection trial seeds",
            _range(run.seeds.get("selection_seed_range"))
            + f" ({run.seeds.get('selection_seeds_used', 0)} seeds)",
        ],
        [
            "test episode seeds",
            _range(run.seeds.get("test_seeds")) + " (checked: disjoint from the two above)",
        ],
        ["trajectory seed", c.test_seed],
    ]
    lines.append(markdown_table(["setting", "value"], settings, align=["l", "l"]))
    manifest = run.expert_info.get("manifest")
    if isinstance(manifest, Mapping):
        keys = [k for k in ("command", "seed", "commit", "wall_seconds") if k in manifest]
        if keys:
            lines += [
                "",
                "The expert's manifest: "
                + "; ".join(f"{k}: `{_manifest_value(manifest[k])}`" for k in keys)
                + ".",
            ]
    lines += ["", "## Run", ""]
    lines.append(
        markdown_table(
            ["step", "time (s)"],
            [[name, f"{seconds:.1f}"] for name, seconds in run.step_times.items()],
        )
    )
    total = run.wall_time if run.wall_time is not None else time.perf_counter() - run.started
    versions = ", ".join(f"{k} {v}" for k, v in _versions().items())
    lines += [
        "",
        f"Wall time before writing the report: {total:.1f} s. {versions}. "
        f"{platform.platform()}; {_cpus()} CPUs.",
        "",
    ]
    lines += ["## Files", ""]
    lines += [
        f"- [`{path}`]({path}): {_describe_file(key, run)}"
        for key, path in sorted(run.files.items(), key=lambda x: x[1])
    ]
    return "\n".join(lines) + "\n"


_FILE_TEXT = {
    "plot tree top": "the top levels of the MSVIPER tree (picture)",
    "plot learning curves": "tree size and candidate reward against samples (plot)",
    "data learning curves": "the data of that plot, one row per iteration (CSV)",
    "trajectories compared": "every policy's path on the trajectory seed, one picture",
    "trajectory data": "the trajectories' outcomes and paths (JSON)",
    "episodes": "every test episode of every policy on every stage (JSON)",
    "metrics": "every setting, seed, history and measure of the run (JSON)",
    "report": "this report",
    "fix trajectory data": "the fix's two episodes: paths and the per-step series (JSON)",
    "verify witness": "the witness of the violated property, as the robot sees it (picture)",
    "verify results": "both verifications, the witness, the repair's edits, the measures (JSON)",
}
_TREE_TEXT = {
    "text": "as text (`export_text`)",
    "dot": "as Graphviz DOT (`export_graphviz`)",
    "json": "as JSON (`DecisionTree.load`)",
}


def _fix_section(run: DemoRun) -> list[str]:
    """README lines of the detect-and-fix step."""
    from msviper_gym.metrics import STALL_SECONDS
    from msviper_gym.report import fmt

    c, fix, plan = run.config, run.fix, run.fix_plan
    det = plan["detection"]
    d0, d1 = plan["detection_seeds"]
    lines = [
        "",
        f"## Detect and fix: freezing in `{c.fix_scenario}`",
        "",
        f"The freezing detector (Algorithm 2, from the leaves' boxes and the feature layout) "
        f"flags **{plan['findings']} leaves** of the MSVIPER tree. Options "
        f"`{plan['options'] or '{}'}`: {plan['why']} (the rule: `fix_options` in "
        "`msviper_gym/experiments/demo.py`). Measured first on "
        f"{c.n_fix_detection_episodes} detection episodes of `{c.fix_scenario}` (seeds "
        f"{d0}–{d1}), the tree froze in **{fmt(det['freezing_rate'], 'percent')}** of them as "
        "the paper counts freezing (the episode timed out without success or collision) and "
        f"**{fmt(det['stall_rate'], 'percent')}** stalled (no translation for "
        f"{STALL_SECONDS:g} s); success {fmt(det['success_rate'], 'percent')}, collision "
        f"{fmt(det['collision_rate'], 'percent')}.",
    ]
    if fix is None:
        lines += [
            "",
            "**Nothing to fix: the fix is not applied.** The tree froze and stalled in no "
            "detection episode, so the flagged leaves are not where this tree freezes, "
            "and turning them would only change behaviour elsewhere (an earlier run edited 21 "
            "such leaves: freezing 0% → 0%, success 96% → 90%). `--fix-always` applies it "
            "anyway.",
        ]
        return lines
    mod = fix.modification
    lines += [
        "",
        ("The tree froze or stalled there, so the fix is applied: " if plan["froze"] else
         "The tree froze in no detection episode; the fix is applied because of "
         "`--fix-always`: ")
        + f"the modifier (Algorithm 3) turned the flagged leaves, editing N+ = {mod.n_plus} of "
        f"N1 = {mod.n1} nodes (N2 = {mod.n2}), without retraining. Measured on "
        f"{c.n_fix_episodes} held-out `{c.fix_scenario}` episodes "
        f"(seeds {fix.evaluation_seeds[0]}–{fix.evaluation_seeds[-1]}), the same for both trees:",
        "",
    ]
    kinds = {"reward_per_timestep": "float"}
    metrics = [
        (key, label, kinds.get(key, "percent"))
        for key, label in (
            ("freezing_rate", "freezing (paper's count)"),
            ("stall_rate", f"stalled (no translation for {STALL_SECONDS:g} s)"),
            ("success_rate", "success"),
            ("collision_rate", "collision"),
            ("reward_per_timestep", "reward/ts"),
        )
    ]
    lines += _measured_fix_lines(run, metrics)
    if "fix trajectories compared" in run.files:
        seed = run.seeds.get("fix_trajectory_seed")
        lines += [
            "",
            f"The same `{c.fix_scenario}` episode (seed {seed}: the first held-out episode in "
            "which the original tree froze, if one did) before and after the fix:",
            "",
            f"![before and after the fix]({run.files['fix trajectories compared']})",
        ]
    return lines


def _tracks_text(run: DemoRun) -> str:
    """What the trajectory pictures draw besides the robot's path, from what the env gave."""
    trajs = list(run.trajectories.values())
    if any(t.target_path is not None for t in trajs):
        return ("the dashed red line is the person's path in the first policy's episode "
                "(ring: start, disc: end), orange lines are the other walkers' tracks")
    if any(t.heights is not None for t in trajs):
        return "the thin lines are the terrain's height contours"
    return "orange lines are the pedestrians' tracks"


def _measured_fix_lines(run: DemoRun, metrics: list[tuple[str, str, str]],
                        note: str = "") -> list[str]:
    """The part every fix section shares: ``metrics`` (``(key, name, format)``) before and
    after the fix, e_O and e_R (then ``note``), the fixed tree's row, and the fix's files."""
    from msviper_gym.report import fmt, markdown_table

    fix = run.fix
    before, after = fix.before or {}, fix.after or {}
    rows = [[name, fmt(before.get(key), kind), fmt(after.get(key), kind)]
            for key, name, kind in metrics]
    lines = [
        markdown_table(["metric", "before", "after"], rows),
        "",
        f"e_O = {fmt(fix.e_o, 'float', 4)}, e_R = {fmt(fix.e_r)}"
        + (f" ({fix.efficiency_note})" if fix.efficiency_note else "")
        + "." + (f" {note}" if note else ""),
        "",
    ]
    if "msviper_fixed" in run.policies:
        lines.append(
            "The fixed tree is also tested on every curriculum stage above (row "
            f'"{run.policies["msviper_fixed"].label}").'
        )
    links = [f"[`{run.files[key]}`]({run.files[key]})" for key in sorted(run.files)
             if key.startswith("fix ")]
    return [*lines, "", "Files: " + ", ".join(links)
            + " (the edited tree's DOT highlights the edited nodes)."]


def _vibration_section(run: DemoRun) -> list[str]:
    """README lines of the detect-and-fix step in an env whose fix is vibration (Terrain)."""
    from msviper_gym.report import fmt, markdown_table

    c, fix, plan = run.config, run.fix, run.fix_plan
    env = _env_demo(run)
    label = env.series_label or "V_b"
    det = plan["detection"]
    d0, d1 = plan["detection_seeds"]
    lines = [
        "",
        f"## Detect and fix: vibration in `{c.fix_scenario}`",
        "",
        f"In `{c.env_id}` the fix is the vibration-space fix (Algorithms 8, 9): {plan['why']}. "
        f"Measured first on {c.n_fix_detection_episodes} detection episodes of "
        f"`{c.fix_scenario}` (seeds {d0}–{d1}), the MSVIPER tree's {label} is "
        f"**{fmt(det['vibration'])}** (the mean over every step of "
        "Σ_k 0.9^k (|ω_roll| + |ω_pitch|), k = 0..3), success "
        f"{fmt(det['success_rate'], 'percent')}. Its options are chosen as Table III chooses "
        f"them (`msviper experiment table3`), on these detection episodes only: each of the "
        f"{len(plan['candidates'])} candidates (threshold V × mapping) is applied to a copy of "
        "the tree and measured there; among those that change a node and lose at most "
        f"{fmt(plan['max_success_drop'], 'percent')} of success the lowest {label} wins:",
        "",
    ]
    rows = [
        [f"`{cand['options']}`", fmt(cand["n_found"], "int"), fmt(cand["n_plus"], "int"),
         fmt(cand["target"]), fmt(cand["success"], "percent"),
         "**yes**" if k == plan["chosen"] else ""]
        for k, cand in enumerate(plan["candidates"])
    ]
    lines.append(markdown_table(
        ["options", "nodes flagged", "N+", f"{label} (detection)", "success (detection)",
         "chosen"],
        rows))
    if fix is None:
        reason = ("no candidate changes a node" if plan["chosen"] is None else
                  f"the chosen candidate does not lower {label} on the detection episodes")
        lines += ["", f"**Nothing to fix: the fix is not applied** ({reason}; `--fix-always` "
                  "applies the chosen candidate anyway)."]
        return lines
    mod = fix.modification
    lines += [
        "",
        ("The chosen candidate lowers it there, so the fix is applied: " if plan["lowers"] else
         "The fix is applied because of `--fix-always`: ")
        + f"N+ = {mod.n_plus} of N1 = {mod.n1} nodes (N2 = {mod.n2}), without retraining. "
        f"Measured on {c.n_fix_episodes} held-out `{c.fix_scenario}` episodes (seeds "
        f"{fix.evaluation_seeds[0]}–{fix.evaluation_seeds[-1]}), the same for both trees:",
        "",
    ]
    metrics = [
        ("vibration", label, "float"),
        ("success_rate", "success", "percent"),
        ("collision_rate", "collision / flipped", "percent"),
        ("timeout_rate", "timeout", "percent"),
        ("mean_length", "steps per episode", "float"),
        ("reward_per_timestep", "reward/ts", "float"),
    ]
    lines += _measured_fix_lines(
        run, metrics, "The paper's Table III: V_b 0.53 → 0.48 with N+ = 1 on a 17-node tree."
    )
    if "fix trajectories compared" in run.files:
        seed = run.seeds.get("fix_trajectory_seed")
        means = {k: t.series.get(env.series) for k, t in run.fix_trajectories.items()}
        text = ", ".join(f"{k} {fmt(float(v.mean()) if v is not None and len(v) else None)}"
                         for k, v in means.items())
        lines += [
            "",
            f"The first held-out `{c.fix_scenario}` episode (seed {seed}) before and after the "
            "fix, on the terrain (the env's shaded heightmap with height contours; the red "
            f"disc is the goal), and {label} along each path below (its mean over the "
            f"episode: {text}):",
            "",
            f"![before and after the fix]({run.files['fix trajectories compared']})",
        ]
    return lines


def _verify_section(run: DemoRun) -> list[str]:
    """README lines of the verify-and-repair step."""
    from msviper_gym.report import fmt, markdown_table

    c, v = run.config, run.verification
    lines = ["", f"## Verify and repair: `{v['spec']}`", ""]
    if v.get("skipped"):
        return [*lines, f"Not run: {v['skipped']}."]
    before = v["before"]
    intro = (
        f"Every property of `{v['spec']}` decided exactly on the MSVIPER tree's "
        f"{len(before.boxes)} leaf boxes (`msviper verify`)"
    )
    if v.get("property") is None:
        return [*lines, intro + f": {v['note']}.", "", _status_table(before, None)]
    prop, pr, rep = v["property"], v["result_before"], v["report"]
    mod, w = rep.modification, v["witness"]
    claim = f"{prop.claim.kind} {', '.join(map(str, prop.claim.actions))}".strip()
    lines += [
        intro + "; the demo repairs the **first property in file order that the tree "
        "violates** (the rule: `first_violated` in `msviper_gym/experiments/demo.py`):",
        "",
        f"> **{prop.name}** — {prop.description}",
        f"> Claim: `{claim}`.",
        "",
        f"1. **Verified: violated** by {len(pr.violating)} of the {pr.meeting} leaves whose box "
        f"meets the region. The first witness (leaf {w.leaf}, action `{w.action_name}`), an "
        "observation the tree sends to that leaf, checked by running the tree on it:",
        "",
        f"   ![witness]({run.files['verify witness']})",
        "",
        f"2. **Repaired** with the `verified-repair` modifier through the fix pipeline "
        "(`fix_tree`), for this property together with every property that held before "
        f"({', '.join(f'`{n}`' for n in v['repair_spec'] if n != prop.name) or 'none'}), so "
        "the repair cannot break one that held; the other violated properties are left as "
        f"they are. The repair may assign only the env's {run.actions.n} action ids. Each "
        "violating leaf is split along the region's faces and its part inside gets the "
        "allowed action closest to its own, so N+ counts the new split nodes too: "
        f"**N+ = {mod.n_plus}** of N1 = {mod.n1} nodes (N2 = {mod.n2}).",
        f"3. **Verified again: {v['after'][pr.name].status}** (proved over every leaf), and "
        "every property that held still holds.",
        "",
        "Every property before and after the repair:",
        "",
        _status_table(before, v["after"]),
        "",
        f"Measured on the {c.n_test_episodes} held-out `{run.final_stage}` test episodes "
        "(the results table's seeds; before = the MSVIPER row):",
        "",
    ]
    m = v["measured"]
    rows = [
        [label, fmt(m["before"].get(key), kind), fmt(m["after"].get(key), kind)]
        for key, label, kind in (
            ("success_rate", "success", "percent"),
            ("collision_rate", "collision", "percent"),
            ("timeout_rate", "timeout", "percent"),
            ("reward_per_timestep", "reward/ts", "float"),
        )
    ]
    lines.append(markdown_table(["metric", "before", "after"], rows))
    links = [f"[`{run.files[k]}`]({run.files[k]})" for k in sorted(run.files)
             if k.startswith("verify ")]
    lines += ["", "Files: " + ", ".join(links) + "."]
    return lines


def _status_table(before: Any, after: Any) -> str:
    from msviper_gym.report import markdown_table

    rows = []
    for r in before:
        row = [f"`{r.name}`", f"{r.status} ({len(r.violating)} leaves)"]
        if after is not None:
            a = after[r.name]
            row.append(f"{a.status} ({len(a.violating)} leaves)")
        rows.append(row)
    headers = ["property", "before"] + (["after"] if after is not None else [])
    return markdown_table(headers, rows, align=["l"] * len(headers))


def _paper_table1(env_id: str) -> tuple[str, Mapping[str, Mapping[str, Any]]] | None:
    """The paper's Table I rows for ``env_id`` (its environment's name and the rows), ``None``
    for an env the paper's Table I has no row for."""
    from msviper_gym.experiments.table1 import paper_row

    row = paper_row(env_id.rpartition(":")[2])
    return (row.environment.lower(), row.rows) if row is not None else None


def _findings(
    ours: Mapping[str, Mapping[str, Any]],
    paper: tuple[str, Mapping[str, Mapping[str, Any]]] | None = None,
) -> list[str]:
    """Plain statements of one demo run's table (computed, whatever they say), beside the
    paper's Table I rows ``paper`` (:func:`_paper_table1`) where it has them."""
    from msviper_gym.experiments.table1 import LABELS as T1_LABELS

    out: list[str] = []
    rows = paper[1] if paper is not None else None
    ex = ours.get("expert", {}).get("reward_per_timestep")
    for name in ("msviper", "ssviper"):
        mine = ours.get(name)
        if not mine or ex is None:
            continue
        r = mine["reward_per_timestep"]
        share = f"{r / ex:.0%} of the expert's" if ex > 0 and r >= 0 else f"{r - ex:+.3f} vs the expert"
        theirs = ""
        if rows is not None and name in rows:
            p, p_ex = rows[name]["reward_per_timestep"], rows["expert"]["reward_per_timestep"]
            theirs = (f" (the paper: {p / p_ex:.0%} of its expert, "
                      f"{rows[name]['nodes']:.0f} nodes)")
        out.append(
            f"{T1_LABELS[name]}'s reward/ts is {r:.3f}, {share} ({ex:.3f}), with "
            f"{mine['nodes']} nodes{theirs}."
        )
    ms, ss = ours.get("msviper"), ours.get("ssviper")
    if ms and ss:
        diff = ms["reward_per_timestep"] - ss["reward_per_timestep"]
        word = (
            "higher than" if diff > 5e-4 else "lower than" if diff < -5e-4
            else "equal to three decimals to"
        )
        out.append(
            f"MSVIPER's reward/ts is {word} SSVIPER's ({diff:+.3f}) in this one run; "
            "Table I (reports/table1) compares them over three seeds with intervals."
        )
    return out


def _describe_file(key: str, run: DemoRun) -> str:
    """What the report file with id ``key`` holds."""
    if key in _FILE_TEXT:
        return _FILE_TEXT[key]
    kind, _, rest = key.partition(" ")
    if kind == "tree":
        name, _, fmt_ = rest.rpartition(" ")
        return f"the {_label(run, name)} tree {_TREE_TEXT.get(fmt_, fmt_)}"
    if kind == "verify" and rest.startswith("tree "):
        return f"the repaired MSVIPER tree {_TREE_TEXT.get(rest[5:], rest[5:])}"
    if kind == "trajectory":
        return f"the {_label(run, rest)} trajectory, with frames"
    return key


def _label(run: DemoRun, name: str) -> str:
    entry = run.policies.get(name)
    return entry.label if entry is not None else name


def _manifest_value(value: Any) -> str:
    """A manifest entry for the README: a command given as a list reads as a command line."""
    if isinstance(value, list) and all(isinstance(v, str) for v in value):
        import shlex

        return shlex.join(value)
    return str(value)


def _range(pair: Sequence[int] | None) -> str:
    return f"{pair[0]} … {pair[1]}" if pair else "n/a"


def _cpus() -> int:
    return os.cpu_count() or 1
