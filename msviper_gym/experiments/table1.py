"""Table I of the paper: expert vs SSVIPER vs MSVIPER vs BC (vs VIPER) on Indoor-v0.

::

    msviper experiment table1 --seeds 0,1,2                      # the paper's budget
    msviper experiment table1 --seeds 0,1 --n-iter 3 --sample-size 10000 --with-viper

For every seed ``s`` and every method, top to bottom (:func:`run_table1`):

1. distil the expert with the method's preset (:mod:`msviper_gym.distill.presets`) and seed ``s``:
   SSVIPER (N iterations on the final stage), MSVIPER (N iterations on every curriculum stage,
   Algorithm 1), BC (one round of M expert trajectories on the final stage) and, with
   ``--with-viper``, VIPER (student rollouts, Q-DAgger weighting, all of D up to 200,000 samples;
   ``--viper-iter`` iterations, by default N × |E| so it gets as many iterations as MSVIPER
   rather than the reference 80: the report says which);
2. test the expert and every tree on the final stage with ``n_test`` held-out episodes, reset
   with seeds :func:`msviper_gym.seeds.test_seeds` of ``s`` (checked disjoint from every
   training and selection episode of the distillers);
3. keep the selected tree's nodes and depth, the test metrics, and the whole history (tree size
   and candidate reward against total samples).

The report gives each measure as mean ± std over the seeds beside the paper's number, the
statements of :func:`findings` (computed from the data, whatever they turn out to say), the
plot of tree size against total samples for SSVIPER and MSVIPER with its data as CSV, a
per-seed table, every setting and the exact command line.

The defaults are the paper's settings: N = 10, M = 10, n_s = 30,000, n_cv = 20.
"""

from __future__ import annotations

import os
import platform
import time
from collections.abc import Mapping, Sequence
from dataclasses import asdict, dataclass, field
from datetime import datetime
from pathlib import Path
from typing import Any, ClassVar

import numpy as np

from msviper_gym.experiments.spec import EpisodeCaps, RunSpecError, positive_int, setting

__all__ = [
    "METHODS",
    "PAPER_TABLE1",
    "Table1Config",
    "Table1Error",
    "Table1Result",
    "findings",
    "run_table1",
    "size_at_equal_samples",
]

#: Table I of the paper, obstacle avoidance rows (runtime = the paper's "Runtime(s)" column).
PAPER_TABLE1: dict[str, dict[str, float | None]] = {
    "expert": {"reward_per_timestep": 0.29, "nodes": None, "depth": None, "episode_time": 7.81},
    "ssviper": {"reward_per_timestep": 0.23, "nodes": 2651, "depth": 25, "episode_time": 8.84},
    "msviper": {"reward_per_timestep": 0.30, "nodes": 411, "depth": 16, "episode_time": 7.59},
}

#: Methods in report order (VIPER only with ``with_viper``).
METHODS = ("ssviper", "msviper", "bc", "viper")
LABELS = {
    "expert": "Expert NN",
    "ssviper": "SSVIPER",
    "msviper": "MSVIPER",
    "bc": "BC",
    "viper": "VIPER",
}
_REFERENCE_VIPER_ITER = 80


class Table1Error(RunSpecError):
    """Settings the experiment cannot run with."""


@dataclass(frozen=True)
class Table1Config(EpisodeCaps):
    """Every setting of a Table I run (written to the report): the
    :class:`~msviper_gym.experiments.spec.RunSpec` fields (env, expert, curriculum E, seeds, N,
    M, n_s, n_cv, test episodes on the final stage per policy and seed, report folder), l_t and
    the step cap (:class:`~msviper_gym.experiments.spec.EpisodeCaps`), and

    Parameters
    ----------
    with_viper, viper_iter:
        Also run VIPER, for ``viper_iter`` iterations (``None``: N × |E|).
    max_depth:
        CART depth cap of every distilled tree (``None``: grown to purity, as Algorithm 1
        states no cap); a sensitivity setting, reported with the results.
    """

    error: ClassVar[type[RunSpecError]] = Table1Error

    with_viper: bool = setting(False, "also run VIPER", check="bool")
    viper_iter: int | None = setting(
        None, "VIPER iterations (default: N x stages, as many as MSVIPER; the reference is 80)",
        check="positive_int_or_none", parse=positive_int, metavar="V")
    max_depth: int | None = setting(
        None, "CART depth cap of every tree (default: none, grown to purity as in Algorithm 1)",
        check="positive_int_or_none", parse=positive_int, metavar="D")

    def check(self) -> None:
        """VIPER's iterations only with VIPER; every seed's test seeds inside their range."""
        from msviper_gym.seeds import SeedRangeError, test_seeds

        if self.viper_iter is not None and not self.with_viper:
            raise Table1Error(
                f"--viper-iter needs --with-viper (viper_iter={self.viper_iter}, with_viper=False)"
            )
        try:
            test_seeds(max(self.seeds), self.n_test_episodes)
        except SeedRangeError as exc:
            raise Table1Error(str(exc)) from None

    @property
    def methods(self) -> tuple[str, ...]:
        """The distillation methods this run compares."""
        return METHODS if self.with_viper else METHODS[:-1]


@dataclass
class Table1Result:
    """What :func:`run_table1` measured; the report is in ``out``."""

    config: Table1Config
    out: Path
    scenarios: list[str]
    #: per seed, per policy (``expert`` and the methods): test summary, nodes, depth, history
    per_seed: dict[int, dict[str, dict[str, Any]]] = field(default_factory=dict)
    #: per policy: mean and std over seeds of every table measure
    aggregate: dict[str, dict[str, Any]] = field(default_factory=dict)
    findings: list[str] = field(default_factory=list)
    wall_time: float = 0.0
    command: str = ""

    def values(self, policy: str, key: str) -> list[Any]:
        """``key`` of ``policy`` for every seed, in seed order."""
        return [self.per_seed[s][policy].get(key) for s in self.config.seeds]


# ---------------------------------------------------------------------------- findings
def _num(x: float) -> str:
    """An integer-valued number without decimals, anything else with one."""
    return f"{x:.0f}" if float(x).is_integer() else f"{x:.1f}"


def _ratio_text(a: float, b: float) -> str:
    return f"{a / b:.1f}×" if b else "∞×"


def findings(
    ours: Mapping[str, Mapping[str, Any]],
    *,
    per_seed: Mapping[str, Sequence[Mapping[str, Any]]] | None = None,
    paper: Mapping[str, Mapping[str, Any]] = PAPER_TABLE1,
) -> list[str]:
    """Plain statements of what ``ours`` shows, next to what the paper found.

    ``ours`` maps ``expert``/``ssviper``/``msviper``/``bc``/``viper`` to measures
    (``reward_per_timestep``, ``nodes``, ``depth``, ``episode_time``; means when several seeds
    ran); ``per_seed`` maps the same names to one such mapping per seed (aligned) and adds
    seed-by-seed counts. Every statement is computed: if MSVIPER's tree is larger, it says so.
    """
    out: list[str] = []
    ss, ms, ex = ours.get("ssviper"), ours.get("msviper"), ours.get("expert")
    p_ss, p_ms, p_ex = paper.get("ssviper", {}), paper.get("msviper", {}), paper.get("expert", {})
    if ss and ms and ss.get("nodes") and ms.get("nodes"):
        n_ss, n_ms = float(ss["nodes"]), float(ms["nodes"])
        paper_text = ""
        if p_ss.get("nodes") and p_ms.get("nodes"):
            paper_text = (
                f"; in the paper MSVIPER's tree had "
                f"{_ratio_text(p_ss['nodes'], p_ms['nodes'])} fewer nodes "
                f"({p_ms['nodes']:.0f} vs {p_ss['nodes']:.0f})"
            )
        if n_ms < n_ss:
            out.append(
                f"MSVIPER's tree has {_ratio_text(n_ss, n_ms)} fewer nodes than SSVIPER's "
                f"({n_ms:.0f} vs {n_ss:.0f}){paper_text}."
            )
        elif n_ms > n_ss:
            out.append(
                f"MSVIPER's tree has {_ratio_text(n_ms, n_ss)} more nodes than SSVIPER's "
                f"({n_ms:.0f} vs {n_ss:.0f}){paper_text}."
            )
        else:
            out.append(
                f"MSVIPER's and SSVIPER's trees have the same size ({n_ms:.0f} nodes){paper_text}."
            )
    if ss and ms and ss.get("depth") is not None and ms.get("depth") is not None:
        d_ss, d_ms = float(ss["depth"]), float(ms["depth"])
        word = "shallower than" if d_ms < d_ss else "deeper than" if d_ms > d_ss else "as deep as"
        paper_text = (
            f" (paper: {p_ms['depth']:.0f} vs {p_ss['depth']:.0f})"
            if p_ss.get("depth") and p_ms.get("depth")
            else ""
        )
        out.append(
            f"MSVIPER's tree is {word} SSVIPER's: depth {_num(d_ms)} vs {_num(d_ss)}{paper_text}."
        )
    if (
        ss
        and ms
        and ss.get("reward_per_timestep") is not None
        and ms.get("reward_per_timestep") is not None
    ):
        r_ss, r_ms = float(ss["reward_per_timestep"]), float(ms["reward_per_timestep"])
        diff = r_ms - r_ss
        paper_text = (
            f" (paper: {p_ms['reward_per_timestep']:.2f} vs "
            f"{p_ss['reward_per_timestep']:.2f}, MSVIPER higher)"
            if p_ss.get("reward_per_timestep") is not None
            and p_ms.get("reward_per_timestep") is not None
            else ""
        )
        if abs(diff) < 5e-4:
            out.append(
                f"MSVIPER's and SSVIPER's reward/ts (test) are equal to three decimals "
                f"({r_ms:.3f}){paper_text}."
            )
        else:
            word = "higher" if diff > 0 else "lower"
            out.append(
                f"MSVIPER's reward/ts (test) is {word} than SSVIPER's by {abs(diff):.3f} "
                f"({r_ms:.3f} vs {r_ss:.3f}){paper_text}."
            )
    if ex and ex.get("reward_per_timestep") is not None:
        r_ex = float(ex["reward_per_timestep"])
        for name, label in (("msviper", "MSVIPER"), ("ssviper", "SSVIPER")):
            mine = ours.get(name)
            if not mine or mine.get("reward_per_timestep") is None:
                continue
            r = float(mine["reward_per_timestep"])
            p_r, p_e = (
                paper.get(name, {}).get("reward_per_timestep"),
                p_ex.get("reward_per_timestep"),
            )
            paper_text = f" (paper: {p_r / p_e:.0%})" if p_r is not None and p_e else ""
            if r_ex > 0 and r >= 0:
                out.append(
                    f"{label}'s reward/ts is {r / r_ex:.0%} of the expert's ({r:.3f} vs "
                    f"{r_ex:.3f}){paper_text}."
                )
            else:
                word = "above" if r > r_ex else "below" if r < r_ex else "equal to"
                out.append(
                    f"{label}'s reward/ts is {r:.3f}, {word} the expert's {r_ex:.3f} "
                    f"(difference {r - r_ex:+.3f}; no ratio, one of them is not "
                    f"positive){paper_text}."
                )
    for name, label in (("bc", "BC"), ("viper", "VIPER")):
        mine = ours.get(name)
        if not mine or not ms or mine.get("reward_per_timestep") is None:
            continue
        r, r_ms = float(mine["reward_per_timestep"]), float(ms["reward_per_timestep"])
        word = "higher than" if r > r_ms + 5e-4 else "lower than" if r < r_ms - 5e-4 else "equal to"
        size = f", {float(mine['nodes']):.0f} nodes" if mine.get("nodes") else ""
        out.append(f"{label}'s reward/ts is {r:.3f}{size}: {word} MSVIPER's ({r_ms:.3f}).")
    if ex and ss and ms and all(d.get("episode_time") is not None for d in (ex, ss, ms)):
        out.append(
            f"Mean episode time: expert {ex['episode_time']:.1f} s, SSVIPER "
            f"{ss['episode_time']:.1f} s, MSVIPER {ms['episode_time']:.1f} s (the paper's "
            f"runtimes: {p_ex.get('episode_time')}, {p_ss.get('episode_time')}, "
            f"{p_ms.get('episode_time')} s)."
        )
    if per_seed and per_seed.get("ssviper") and per_seed.get("msviper"):
        pairs = list(zip(per_seed["ssviper"], per_seed["msviper"], strict=True))
        n = len(pairs)
        if n > 1:
            smaller = sum(1 for a, b in pairs if b["nodes"] < a["nodes"])
            better = sum(1 for a, b in pairs if b["reward_per_timestep"] > a["reward_per_timestep"])
            out.append(
                f"Seed by seed: MSVIPER's tree is smaller than SSVIPER's in {smaller} of "
                f"{n} seeds, and its reward/ts is higher in {better} of {n}."
            )
    return out


def size_at_equal_samples(
    ssviper: Sequence[Sequence[Mapping[str, Any]]],
    msviper: Sequence[Sequence[Mapping[str, Any]]],
) -> dict[str, Any]:
    """Compare tree sizes at equal total samples (the paper's sample-size figure).

    The mean curve (iteration by iteration over seeds) of each method gives nodes against total
    samples; MSVIPER's is interpolated at SSVIPER's sample counts inside the range both cover.
    Returns the points compared, how many have the smaller MSVIPER tree and the median
    SSVIPER/MSVIPER size ratio, and a sentence saying so.
    """

    def mean_curve(histories: Sequence[Sequence[Mapping[str, Any]]]) -> tuple[Any, Any]:
        length = min(len(h) for h in histories)
        x = np.mean([[r["samples"] for r in h[:length]] for h in histories], axis=0)
        y = np.mean([[r["nodes"] for r in h[:length]] for h in histories], axis=0)
        return np.asarray(x, float), np.asarray(y, float)

    if not ssviper or not msviper or not all(ssviper) or not all(msviper):
        return {"points": 0, "text": "No histories to compare at equal samples."}
    x_ss, y_ss = mean_curve(ssviper)
    x_ms, y_ms = mean_curve(msviper)
    lo, hi = max(x_ss.min(), x_ms.min()), min(x_ss.max(), x_ms.max())
    inside = (x_ss >= lo) & (x_ss <= hi)
    if lo > hi or not inside.any():
        return {
            "points": 0,
            "text": (
                f"SSVIPER's samples ({x_ss.min():.0f}–{x_ss.max():.0f}) and MSVIPER's "
                f"({x_ms.min():.0f}–{x_ms.max():.0f}) do not overlap, so the tree sizes "
                "cannot be compared at equal samples."
            ),
        }
    xs = x_ss[inside]
    ms_at = np.interp(xs, x_ms, y_ms)
    ss_at = y_ss[inside]
    smaller = int(np.sum(ms_at < ss_at))
    ratio = float(np.median(ss_at / ms_at))
    word = "smaller" if ratio > 1 else "larger"
    where = (
        f"{len(xs)} points between {xs.min():.0f} and {xs.max():.0f} samples"
        if len(xs) > 1
        else f"1 point, {xs[0]:.0f} samples"
    )
    text = (
        f"At equal total samples ({where}), MSVIPER's trees are smaller than SSVIPER's at "
        f"{smaller} of {len(xs)} points; the median SSVIPER/MSVIPER size ratio is "
        f"{ratio:.2f} (MSVIPER {word}). The paper's figure shows MSVIPER's trees smaller for "
        "the same samples."
    )
    return {
        "points": len(xs),
        "msviper_smaller": smaller,
        "median_ratio": ratio,
        "samples": xs.tolist(),
        "ssviper_nodes": ss_at.tolist(),
        "msviper_nodes": ms_at.tolist(),
        "text": text,
    }


# ---------------------------------------------------------------------------- the run
def _distiller(
    method: str, config: Table1Config, scenarios: list[str], seed: int, verbose: bool
) -> Any:
    from msviper_gym.distill import make_distiller

    common: dict[str, Any] = dict(
        scenarios=scenarios,
        n_trajectories=config.n_trajectories,
        n_eval_episodes=config.n_eval_episodes,
        trajectory_length=config.trajectory_length,
        eval_max_steps=config.max_steps,
        max_depth=config.max_depth,
        seed=seed,
        verbose=1 if verbose else 0,
    )
    if method in ("ssviper", "msviper"):
        return make_distiller(
            method, n_iter=config.n_iter, sample_size=config.sample_size, **common
        )
    if method == "bc":
        return make_distiller("bc", **common)
    if method == "viper":
        return make_distiller("viper", n_iter=_viper_iter(config, scenarios), **common)
    from msviper_gym.errors import unknown_name_message

    raise Table1Error(unknown_name_message("method", method, METHODS))


def _iterations(method: str, config: Table1Config, scenarios: Sequence[str]) -> int:
    """Distillation iterations (trees fitted) of ``method``: the unit of the progress bar."""
    return {
        "ssviper": config.n_iter,
        "msviper": config.n_iter * len(scenarios),
        "bc": 1,
        "viper": _viper_iter(config, scenarios),
    }[method]


def _viper_iter(config: Table1Config, scenarios: Sequence[str]) -> int:
    return config.viper_iter or config.n_iter * len(scenarios)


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
    from rich.progress import (
        BarColumn,
        Progress,
        TextColumn,
        TimeElapsedColumn,
        TimeRemainingColumn,
    )

    from msviper_gym.evaluation import evaluate
    from msviper_gym.experiments.curriculum import resolve_curriculum
    from msviper_gym.experiments.expert import load_run_expert, resolve_expert_path
    from msviper_gym.report import prepare_output_dir
    from msviper_gym.seeds import test_seeds, used_seeds

    config = config or Table1Config()
    config.validate()
    started = time.perf_counter()
    expert_path = resolve_expert_path(config.expert, expert, error=Table1Error)
    out = prepare_output_dir(config.out, prefix="table1")
    expert_obj = load_run_expert(expert_path, expert)
    scenarios = resolve_curriculum(config.env_id, config.curriculum, error=Table1Error)
    final = scenarios[-1]
    result = Table1Result(config=config, out=out, scenarios=scenarios, command=command)
    console = Console()
    trees: dict[tuple[int, str], Any] = {}
    columns = (
        TextColumn("[bold]table1[/bold] {task.description}"),
        BarColumn(),
        TextColumn("{task.completed:.0f}/{task.total:.0f} iterations"),
        TimeElapsedColumn(),
        TextColumn("ETA"),
        TimeRemainingColumn(),
    )
    with Progress(*columns, console=console, disable=not verbose) as progress:
        iterations = {m: _iterations(m, config, scenarios) for m in config.methods}
        task = progress.add_task("", total=len(config.seeds) * sum(iterations.values()))
        for seed in config.seeds:
            test = test_seeds(seed, config.n_test_episodes)
            row: dict[str, dict[str, Any]] = {}
            distillers: dict[str, Any] = {}
            # 1. distil with every method
            for method in config.methods:
                progress.update(task, description=f"seed {seed}: {LABELS[method]}")
                d = _distiller(method, config, scenarios, seed, verbose)
                d.fit(expert_obj, env_id=config.env_id)
                distillers[method] = d
                trees[(seed, method)] = d.tree_
                progress.advance(task, iterations[method])
            # 2. test the expert and every tree on held-out seeds of the final stage
            train, select = used_seeds(distillers)
            if set(test) & (train | select):
                raise Table1Error(f"seed {seed}: test seeds overlap the distillation's seeds")
            policies: dict[str, Any] = {"expert": expert_obj}
            policies.update({m: d.policy_ for m, d in distillers.items()})
            for name, policy in policies.items():
                ev = evaluate(
                    policy,
                    config.env_id,
                    final,
                    config.n_test_episodes,
                    test.start,
                    max_steps=config.max_steps,
                )
                s = ev.summary
                entry = {
                    "reward_per_timestep": s["reward_per_timestep"],
                    "episode_time": s["mean_episode_time"],
                    "success_rate": s["success_rate"],
                    "collision_rate": s["collision_rate"],
                    "timeout_rate": s["timeout_rate"],
                    "test": s,
                    "nodes": None,
                    "depth": None,
                }
                # 3. what each distillation made
                if name in distillers:
                    d = distillers[name]
                    entry.update(
                        nodes=int(d.tree_.node_count),
                        depth=int(d.tree_.depth),
                        best_index=int(d.best_index_),
                        iterations=len(d.history_),
                        total_samples=int(d.history_[-1]["samples"]),
                        fit_time=float(d.fit_time_),
                        history=[
                            {k: v for k, v in r.items() if k != "eval_trials"} for r in d.history_
                        ],
                    )
                row[name] = entry
            row["_seeds"] = {
                "test_seeds": [test.start, test.stop - 1],
                "training_seeds_used": len(train),
                "selection_seeds_used": len(select),
            }
            result.per_seed[seed] = row
            if verbose:
                console.print(
                    f"seed {seed}: "
                    + "; ".join(
                        f"{LABELS[n]} {row[n]['reward_per_timestep']:.3f}"
                        + (f" ({row[n]['nodes']} nodes)" if row[n]["nodes"] else "")
                        for n in policies
                    )
                )
    result.aggregate = _aggregate(result)
    means = {
        name: {k: v["mean"] for k, v in measures.items()}
        for name, measures in result.aggregate.items()
    }
    per_seed = {
        name: [result.per_seed[s][name] for s in config.seeds] for name in ("ssviper", "msviper")
    }
    result.findings = findings(means, per_seed=per_seed)
    histories = {
        m: [result.per_seed[s][m]["history"] for s in config.seeds] for m in ("ssviper", "msviper")
    }
    equal = size_at_equal_samples(histories["ssviper"], histories["msviper"])
    result.findings.append(equal["text"])
    result.wall_time = time.perf_counter() - started
    _write_report(result, expert_path, expert_obj, trees, equal)
    if verbose:
        console.print(f"table1 finished in {result.wall_time:.0f} s; the report is")
        console.print(str(out / "README.md"), soft_wrap=True, highlight=False, markup=False)
    return result


_MEASURES = (
    "reward_per_timestep",
    "nodes",
    "depth",
    "episode_time",
    "success_rate",
    "collision_rate",
    "timeout_rate",
)


def _aggregate(result: Table1Result) -> dict[str, dict[str, Any]]:
    out: dict[str, dict[str, Any]] = {}
    for name in ("expert", *result.config.methods):
        out[name] = {}
        for key in _MEASURES:
            values = [v for v in result.values(name, key) if v is not None]
            if not values:
                out[name][key] = {"mean": None, "std": None, "n": 0, "values": []}
                continue
            arr = np.asarray(values, dtype=float)
            out[name][key] = {
                "mean": float(arr.mean()),
                "std": float(arr.std(ddof=1)) if arr.size > 1 else 0.0,
                "n": int(arr.size),
                "values": arr.tolist(),
            }
    return out


# ---------------------------------------------------------------------------- the report
_CSV_COLUMNS = (
    "method",
    "seed",
    "iteration",
    "scenario",
    "samples",
    "train_samples",
    "nodes",
    "depth",
    "reward_per_timestep",
    "selected",
)


def _write_report(
    result: Table1Result,
    expert_path: Path,
    expert: Any,
    trees: Mapping[tuple[int, str], Any],
    equal: Mapping[str, Any],
) -> None:
    from msviper_gym import report
    from msviper_gym.report import fmt, fmt_mean_std, markdown_table

    c, out = result.config, result.out
    methods = c.methods
    # trees
    (out / "trees").mkdir(parents=True, exist_ok=True)
    for (seed, method), tree in trees.items():
        tree.save(out / "trees" / f"seed{seed}-{method}.json")
    # tree size against total samples: plot and data
    runs = {
        LABELS[m]: [result.per_seed[s][m]["history"] for s in c.seeds]
        for m in ("ssviper", "msviper")
    }
    selected = {
        LABELS[m]: [result.per_seed[s][m]["best_index"] for s in c.seeds]
        for m in ("ssviper", "msviper")
    }
    report.plot_learning_curves(
        runs,
        out / "size_vs_samples.png",
        selected=selected,
        title="Tree size and candidate reward against total samples",
    )
    rows = []
    for m in ("ssviper", "msviper"):
        for s in c.seeds:
            entry = result.per_seed[s][m]
            for r in entry["history"]:
                rows.append(
                    [
                        m,
                        s,
                        r["iteration"],
                        r["scenario"],
                        r["samples"],
                        r["train_samples"],
                        r["nodes"],
                        r["depth"],
                        r["reward_per_timestep"],
                        r["iteration"] == entry["best_index"],
                    ]
                )
    report.write_csv(out / "size_vs_samples.csv", _CSV_COLUMNS, rows)
    # everything measured
    report.write_json(
        out / "results.json",
        {
            "command": result.command,
            "config": asdict(c),
            "scenarios": result.scenarios,
            "final_stage": result.scenarios[-1],
            "expert": {"path": str(expert_path), "fingerprint": expert.fingerprint()},
            "viper_iterations": _viper_iter(c, result.scenarios) if c.with_viper else None,
            "per_seed": {str(s): row for s, row in result.per_seed.items()},
            "aggregate": result.aggregate,
            "paper": PAPER_TABLE1,
            "findings": result.findings,
            "size_at_equal_samples": equal,
            "wall_time": result.wall_time,
            "created": datetime.now().isoformat(timespec="seconds"),
        },
    )
    # README
    agg = result.aggregate
    final = result.scenarios[-1]
    lines = [
        "# Table I: expert vs SSVIPER vs MSVIPER"
        + (" vs BC vs VIPER" if c.with_viper else " vs BC"),
        "",
    ]
    lines += ["Command:", "", "```", result.command or "(library call: run_table1)", "```", ""]
    paper_scale = (c.n_iter, c.n_trajectories, c.sample_size, c.n_eval_episodes) == (
        10,
        10,
        30_000,
        20,
    )
    lines.append(
        f"`{c.env_id}`, curriculum {' → '.join(f'`{s}`' for s in result.scenarios)}, tested "
        f"on the final stage `{final}` with {c.n_test_episodes} held-out episodes per policy "
        f"and seed; seeds {', '.join(map(str, c.seeds))}. N = {c.n_iter}, M = "
        f"{c.n_trajectories}, n_s = {c.sample_size:,}, n_cv = {c.n_eval_episodes}"
        + (
            " (the paper's settings)."
            if paper_scale
            else " (**not** the paper's N = 10, M = 10, n_s = 30,000, n_cv = 20)."
        )
    )
    if c.with_viper:
        k = _viper_iter(c, result.scenarios)
        lines += [
            "",
            f"VIPER ran {k} iterations"
            + (
                f", fewer than the reference {_REFERENCE_VIPER_ITER}, to bound the run "
                "time (as many iterations as MSVIPER runs)"
                if k < _REFERENCE_VIPER_ITER
                else ""
            )
            + "; rollouts by the student after the first iteration, "
            "Q-DAgger weighting, trained on all of D up to 200,000 samples.",
        ]
    lines += [
        "",
        f"## Results (mean ± std over {len(c.seeds)} seed{'s' if len(c.seeds) != 1 else ''}; the paper beside)",
        "",
    ]
    headers = [
        "policy",
        "reward/ts (test)",
        "paper",
        "nodes",
        "paper",
        "depth",
        "paper",
        "episode time (s)",
        "paper runtime (s)",
        "success",
        "collision",
    ]
    table = []
    for name in ("expert", *methods):
        p = PAPER_TABLE1.get(name, {})
        a = agg[name]
        table.append(
            [
                LABELS[name],
                fmt_mean_std(a["reward_per_timestep"]["values"]),
                fmt(p.get("reward_per_timestep"), digits=2),
                fmt_mean_std(a["nodes"]["values"], "int"),
                fmt(p.get("nodes"), "int"),
                fmt_mean_std(a["depth"]["values"], "float", 1),
                fmt(p.get("depth"), "int"),
                fmt_mean_std(a["episode_time"]["values"], "float", 2),
                fmt(p.get("episode_time"), digits=2),
                fmt_mean_std(a["success_rate"]["values"], "percent"),
                fmt_mean_std(a["collision_rate"]["values"], "percent"),
            ]
        )
    lines.append(markdown_table(headers, table))
    lines.append(
        "std: sample standard deviation over seeds (ddof = 1). reward/ts: total reward "
        "over total steps of the test episodes. The paper's BC and VIPER rows do not "
        "exist (n/a)."
    )
    lines += ["", "## What the numbers show", ""]
    lines += [f"- {t}" for t in result.findings]
    lines += [
        "",
        "## Tree size against total samples",
        "",
        "![tree size against total samples](size_vs_samples.png)",
        "",
        "Each point is one iteration's candidate tree, mean over seeds (band: ±1 std), "
        "against the samples aggregated in D; stars mark the selected trees. Data: "
        "[`size_vs_samples.csv`](size_vs_samples.csv).",
    ]
    lines += ["", "## Per seed", ""]
    seed_rows = []
    for s in c.seeds:
        for name in ("expert", *methods):
            e = result.per_seed[s][name]
            seed_rows.append(
                [
                    s,
                    LABELS[name],
                    fmt(e["reward_per_timestep"]),
                    fmt(e["nodes"], "int"),
                    fmt(e["depth"], "int"),
                    fmt(e["episode_time"], digits=2),
                    fmt(e.get("total_samples"), "int"),
                    fmt(e.get("fit_time"), digits=1),
                ]
            )
    lines.append(
        markdown_table(
            [
                "seed",
                "policy",
                "reward/ts",
                "nodes",
                "depth",
                "episode time (s)",
                "samples in D",
                "distil time (s)",
            ],
            seed_rows,
        )
    )
    lines += ["", "## Settings", ""]
    settings = [[k, f"`{v}`"] for k, v in asdict(c).items()]
    settings.append(["expert (resolved)", f"`{expert_path}`"])
    settings.append(["expert fingerprint", f"`{expert.fingerprint()}`"])
    settings.append(
        [
            "test seeds",
            "; ".join(
                f"seed {s}: {r['_seeds']['test_seeds'][0]} … {r['_seeds']['test_seeds'][1]}"
                for s, r in result.per_seed.items()
            )
            + " (checked disjoint from training and selection)",
        ]
    )
    lines.append(markdown_table(["setting", "value"], settings, align=["l", "l"]))
    lines += [
        "",
        f"Wall time: {result.wall_time:.0f} s on {platform.platform()} ({os.cpu_count()} CPUs).",
        "",
        "Files: `results.json` (every measure, per seed and aggregated), "
        "`size_vs_samples.png` and `.csv`, `trees/seed<S>-<method>.json` (the selected "
        "trees, `DecisionTree.load`).",
        "",
    ]
    report.write_text(out / "README.md", "\n".join(lines))
