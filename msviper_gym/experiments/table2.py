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
import contextlib
import gzip
import json
import math
import os
import platform
import shlex
import sys
import time
from collections.abc import Mapping, Sequence
from dataclasses import asdict, dataclass, field
from datetime import datetime
from pathlib import Path
from typing import Any

import numpy as np

from msviper_gym.errors import MsviperError, did_you_mean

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

#: Table II of the paper (fractions, not percent).
PAPER_TABLE2: dict[str, dict[str, float]] = {
    "freezing": {"n_s": 5000, "N1": 319, "N2": 319, "N+": 12, "M1": 1.00, "M2": 0.05,
                 "e_O": 0.079, "e_R": 25.25},
    "oscillation": {"n_s": 30000, "N1": 1429, "N2": 1429, "N+": 11, "M1": 0.96, "M2": 0.06,
                    "e_O": 0.085, "e_R": 121.7},
}

#: First detection seed (distillation seed ``s`` adds ``SEED_STRIDE * s``).
DETECTION_SEED_BASE = 2**30 + 2**26
#: First held-out seed (distillation seed ``s`` adds ``SEED_STRIDE * s``).
HELDOUT_SEED_BASE = 2**30 + 2**28
SEED_STRIDE = 10_000
_SEED_CEILING = 2**31  # the distiller's selection seeds start here

#: Metrics kept from every evaluation.
METRICS = ("n_episodes", "success_rate", "collision_rate", "freezing_rate", "timeout_rate",
           "oscillation_rate", "oscillating_episode_rate", "mean_abs_delta_omega",
           "reward_per_timestep", "mean_length")
#: Steps at the end of a frozen episode that :func:`freeze_anatomy` looks at.
TAIL_STEPS = 100


class Table2Error(MsviperError, ValueError):
    """Settings the experiment cannot run with."""


@dataclass(frozen=True)
class RowSpec:
    """One row of the table: a behaviour, where it is fixed, and how its tree is distilled.

    ``extra_scenarios`` are appended to the curriculum to form E; ``sample_size`` is ``n_s``.
    """

    name: str
    behaviour: str
    scenario: str
    extra_scenarios: tuple[str, ...]
    sample_size: int
    paper: str

    def scenarios(self, curriculum: Sequence[str]) -> list[str]:
        """E: the curriculum, then the extra stages."""
        return [*curriculum, *self.extra_scenarios]


#: The rows, by name.
ROWS: dict[str, RowSpec] = {
    "freezing": RowSpec("freezing", "freezing", "blockade", (), 5000, "freezing"),
    "freezing+stress": RowSpec("freezing+stress", "freezing", "blockade", ("blockade",), 5000,
                               "freezing"),
    "oscillation": RowSpec("oscillation", "oscillation", "doorway", (), 30000, "oscillation"),
}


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
        for name in ("n_iter", "n_trajectories", "n_eval_episodes", "n_detection_episodes",
                     "n_test_episodes", "n_side_episodes", "n_expert_episodes"):
            value = getattr(self, name)
            if isinstance(value, bool) or not isinstance(value, int) or value < 1:
                raise Table2Error(f"{name} must be a positive integer, got {value!r}")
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


# ---------------------------------------------------------------------------- seeds
def detection_seeds(seed: int, n: int) -> range:
    """The ``n`` detection seeds of distillation seed ``seed``."""
    start = DETECTION_SEED_BASE + SEED_STRIDE * int(seed)
    return range(start, start + int(n))


def heldout_seeds(seed: int, n: int) -> range:
    """The ``n`` held-out seeds of distillation seed ``seed``."""
    start = HELDOUT_SEED_BASE + SEED_STRIDE * int(seed)
    return range(start, start + int(n))


def _distiller_seeds(distiller: Any) -> set[int]:
    """Every episode seed a fitted distiller trained or selected on (from ``history_``)."""
    used: set[int] = set()
    m = int(distiller.n_trajectories)
    for row in distiller.history_:
        used.update(range(int(row["rollout_seed"]), int(row["rollout_seed"]) + m))
        used.update(int(tr["seed"]) for tr in row.get("eval_trials", []))
    return used


# ---------------------------------------------------------------------------- candidates
def _action_with(table: Any, linear: float, angular: float) -> int:
    hits = np.flatnonzero(np.all(np.isclose(table.fractions, [linear, angular]), axis=1))
    if not hits.size:
        raise Table2Error(f"the action table {table.name!r} has no action ({linear}, {angular})")
    return int(hits[0])


def freezing_grid(table: Any) -> list[dict[str, Any]]:
    """The freezing candidates: every documented option of the detector and modifier that
    changes what is flagged or what it becomes.

    * ``stop_actions`` (a_F): the table's stop action (the paper's "Stop action"), or every
      action with zero linear speed (stop and the pure rotations: the robot stays where it is);
    * the static-obstacle test: ``m_a`` 0 or 2 with the paper's rule, or ``rule="forced"``;
    * ``right_action``/``left_action`` (a_R, a_L): the fastest pure rotations (Algorithm 3 as
      written), the slow-forward full turns, or the slow-forward gentle turns.
    """
    zero_linear = [a for a in range(table.n) if table.fractions[a][0] == 0.0]
    stop_sets: list[list[int] | None] = [None, zero_linear]
    tests = [{"m_a": 0, "rule": "paper"}, {"m_a": 2, "rule": "paper"},
             {"m_a": 0, "rule": "forced"}]
    turns: list[dict[str, int]] = [
        {},
        {"right_action": _action_with(table, 0.4, -1.0),
         "left_action": _action_with(table, 0.4, 1.0)},
        {"right_action": _action_with(table, 0.4, -0.4),
         "left_action": _action_with(table, 0.4, 0.4)},
    ]
    grid = []
    for stops in stop_sets:
        for test in tests:
            for turn in turns:
                opts: dict[str, Any] = dict(test)
                if stops is not None:
                    opts["stop_actions"] = list(stops)
                opts.update(turn)
                grid.append({"options": opts, "n_episodes": None})
    return grid


def oscillation_grid(n_episodes: Sequence[int]) -> list[dict[str, Any]]:
    """The oscillation candidates: Algorithm 4's ``n_e`` and window ``L`` (5, the rule's own
    length, or 10) and Algorithm 5's ``z`` (split leaves with non-oscillating visits, or
    slow the whole leaf)."""
    return [
        {"options": {"window": window, "z": z}, "n_episodes": int(n)}
        for n in n_episodes
        for window in (5, 10)
        for z in (False, True)
    ]


def select_candidate(
    candidates: Sequence[Mapping[str, Any]],
    baseline: Mapping[str, Any],
    max_success_drop: float,
) -> tuple[int | None, bool]:
    """Index of the chosen candidate and whether it kept success (see the module docstring).

    Each candidate has ``n_plus``, ``target`` (lower is better), ``success`` and
    ``final_success`` on the detection seeds; ``baseline`` has the unmodified tree's
    ``success`` and ``final_success``. Returns ``(None, False)`` when no candidate changes a
    node.
    """
    tol = 1e-9
    changing = [i for i, c in enumerate(candidates) if c["n_plus"] > 0]
    if not changing:
        return None, False

    def keeps(c: Mapping[str, Any]) -> bool:
        return (c["success"] >= baseline["success"] - max_success_drop - tol
                and c["final_success"] >= baseline["final_success"] - max_success_drop - tol)

    feasible = [i for i in changing if keeps(candidates[i])]
    pool = feasible or changing
    best = min(pool, key=lambda i: (candidates[i]["target"], candidates[i]["n_plus"], i))
    return best, bool(feasible)


# ---------------------------------------------------------------------------- statistics
def summarize_values(values: Sequence[float | None]) -> dict[str, Any]:
    """Mean, sample std (ddof = 1; 0 for one value), n and the values, ignoring ``None``."""
    known = [float(v) for v in values if v is not None and not _isnan(v)]
    if not known:
        return {"mean": None, "std": None, "n": 0, "values": list(values)}
    arr = np.asarray(known)
    return {"mean": float(arr.mean()), "std": float(arr.std(ddof=1)) if arr.size > 1 else 0.0,
            "n": int(arr.size), "values": list(values)}


def _isnan(v: Any) -> bool:
    return isinstance(v, float) and math.isnan(v)


def _efficiency(m1: float | None, m2: float | None, n_plus: int, n1: int) -> dict[str, Any]:
    from msviper_gym.metrics import MetricError, efficiency

    try:
        e_o, e_r = efficiency(m1, m2, n_plus, n1)  # type: ignore[arg-type]
    except MetricError as exc:
        return {"M1": m1, "M2": m2, "cut": None, "e_O": None, "e_R": None, "note": str(exc)}
    cut = (m1 - m2) / m1 if m1 else None  # type: ignore[operator]
    return {"M1": m1, "M2": m2, "cut": cut, "e_O": e_o, "e_R": e_r, "note": None}


# ---------------------------------------------------------------------------- anatomy
def freeze_anatomy(
    episodes: Sequence[Any],
    table: Any,
    *,
    tree: Any = None,
    flagged: Mapping[str, set[int]] | None = None,
    tail: int = TAIL_STEPS,
) -> dict[str, Any]:
    """What the frozen episodes (timed out, no success, no collision) do at their end.

    Over the last ``tail`` steps of each frozen episode: the share of stop actions, of actions
    with zero linear speed, of steps whose turn direction flips from the step before (a
    left-right dither), and of steps inside oscillating 5-action windows; with ``tree``, the
    leaves visited there and, for each named set in ``flagged``, the share of those leaves in it.
    An episode *dithers* when at least 90% of its tail has zero linear speed and at least 90%
    flips direction.
    """
    from msviper_gym.evaluation import oscillation_mask

    lin, ang = table.fractions[:, 0], table.fractions[:, 1]
    stop = np.array([table.is_stop(a) for a in range(table.n)])
    frozen = [e for e in episodes
              if e.timed_out and not e.success and not e.collision and e.length > 0]
    rows = []
    leaves_all: set[int] = set()
    for ep in frozen:
        acts = ep.actions[-tail:]
        turn = np.sign(ang[acts])
        flips = (turn[1:] != 0) & (turn[1:] == -turn[:-1])
        row = {
            "stop_share": float(stop[acts].mean()),
            "zero_linear_share": float((lin[acts] == 0).mean()),
            "flip_share": float(flips.mean()) if flips.size else 0.0,
            "oscillating_share": float(oscillation_mask(ang[acts]).mean()),
        }
        row["dithers"] = row["zero_linear_share"] >= 0.9 and row["flip_share"] >= 0.9
        if tree is not None and ep.obs is not None:
            obs = np.asarray(ep.obs).reshape(ep.length, -1)[-tail:]
            leaves = set(np.unique(tree.apply(obs)).tolist())
            leaves_all |= leaves
            row["n_leaves"] = len(leaves)
        rows.append(row)
    out: dict[str, Any] = {"n_episodes": len(episodes), "n_frozen": len(frozen),
                           "tail_steps": tail}
    for key in ("stop_share", "zero_linear_share", "flip_share", "oscillating_share"):
        out[key] = float(np.mean([r[key] for r in rows])) if rows else None
    out["n_dithering"] = int(sum(r["dithers"] for r in rows))
    if tree is not None:
        out["n_leaves_in_tails"] = len(leaves_all)
        out["leaves_in_tails"] = sorted(leaves_all)
        for name, nodes in (flagged or {}).items():
            out[f"share_of_tail_leaves_{name}"] = (
                len(leaves_all & set(nodes)) / len(leaves_all) if leaves_all else None
            )
    return out


def oscillation_coverage(episodes: Sequence[Any], tree: Any, nodes: set[int],
                         table: Any) -> dict[str, Any]:
    """Of the oscillating steps of ``episodes`` (run by ``tree``), the share taken at ``nodes``
    (say, the leaves a fix slowed), and the share with a slowed (0.4) turn."""
    from msviper_gym.evaluation import oscillation_mask

    ang = table.fractions[:, 1]
    n_osc = at_nodes = slow = 0
    for ep in episodes:
        if ep.length == 0 or ep.obs is None:
            continue
        mask = oscillation_mask(ang[ep.actions])
        if not mask.any():
            continue
        leaves = tree.apply(np.asarray(ep.obs).reshape(ep.length, -1))
        n_osc += int(mask.sum())
        at_nodes += int(np.isin(leaves[mask], list(nodes)).sum()) if nodes else 0
        slow += int((np.abs(ang[ep.actions[mask]]) == 0.4).sum())
    return {
        "oscillating_steps": n_osc,
        "share_at_nodes": at_nodes / n_osc if n_osc else None,
        "share_slow_turns": slow / n_osc if n_osc else None,
    }


# ---------------------------------------------------------------------------- running
def _record(policy: Any, env_id: str, scenario: str, seeds: Sequence[int],
            record_obs: bool) -> list[Any]:
    """Run ``policy`` once per seed (the evaluation's engine and step cap) and keep episodes."""
    from msviper_gym.rollouts import RolloutEngine, as_actor, as_env_factory, env_horizon

    factory = as_env_factory(env_id)
    probe = factory(scenario, int(seeds[0]))
    try:
        steps = int(env_horizon(probe) or 1000)
    finally:
        probe.close()
    with RolloutEngine("inprocess") as engine:
        return engine.run(as_actor(policy), factory, scenario, [int(s) for s in seeds], steps,
                          env_seed=int(seeds[0]), record_obs=record_obs)


def _summary(episodes: Sequence[Any], table: Any) -> dict[str, Any]:
    from msviper_gym.evaluation import episode_metrics, summarize

    s = summarize([episode_metrics(ep, table.fractions[:, 1]) for ep in episodes])
    return {k: s.get(k) for k in METRICS}


def _evaluate(policy: Any, env_id: str, scenario: str, seeds: range) -> dict[str, Any]:
    from msviper_gym.evaluation import evaluate

    s = evaluate(policy, env_id, scenario, len(seeds), seeds.start).summary
    return {k: s.get(k) for k in METRICS}


def _modify(tree: Any, behaviour: str, env_id: str, scenario: str, seeds: range,
            options: Mapping[str, Any], n_actions: int) -> Any:
    """Detect and modify a copy of ``tree`` with ``options`` (nothing measured)."""
    from msviper_gym.fixes import apply_modifier, run_detector
    from msviper_gym.plugins import DetectionContext, check_options, get_detector, get_modifier

    det, mod = get_detector(behaviour), get_modifier(behaviour)
    opts = check_options(dict(options), det, mod)
    context = DetectionContext.for_tree(tree, make_env=env_id, scenario=scenario,
                                        n_episodes=len(seeds), seed=seeds.start, options=opts)
    findings = run_detector(det, context)
    return apply_modifier(mod, findings, context, n_env_actions=n_actions)


def _slowed_leaves(modification: Any) -> set[int]:
    """The leaves an oscillation fix gave the slower action (from the modifier's notes)."""
    out: set[int] = set()
    for key, note in modification.notes.items():
        if not isinstance(note, Mapping) or "action" not in note:
            continue
        out.add(int(note["oscillating_leaf"]) if note.get("split") else int(key))
    return out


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


def _short(s: Mapping[str, Any]) -> str:
    return (f"success {_pct(s['success_rate'])}, collision {_pct(s['collision_rate'])}, "
            f"freezing {_pct(s['freezing_rate'])}, oscillation {_pct(s['oscillation_rate'])}")


def _pct(v: Any, digits: int = 1) -> str:
    return "–" if v is None else f"{100 * float(v):.{digits}f}%"


# ---------------------------------------------------------------------------- aggregate
_AGG_KEYS = ("N1", "N2", "N+", "M1", "M2", "cut", "e_O", "e_R", "success_before",
             "success_after", "collision_before", "collision_after", "success_change")


def _row_values(entry: Mapping[str, Any], metric: str | None = None) -> dict[str, Any]:
    f = entry.get("fix")
    if not f:
        return {k: None for k in _AGG_KEYS}
    eff = f["efficiency"][metric or entry["target_metric"]]
    return {
        "N1": f["N1"], "N2": f["N2"], "N+": f["N+"], "M1": eff["M1"], "M2": eff["M2"],
        "cut": eff["cut"], "e_O": eff["e_O"], "e_R": eff["e_R"],
        "success_before": f["before"]["success_rate"], "success_after": f["after"]["success_rate"],
        "collision_before": f["before"]["collision_rate"],
        "collision_after": f["after"]["collision_rate"], "success_change": f["success_change"],
    }


def _aggregate(result: Table2Result) -> dict[str, dict[str, Any]]:
    out: dict[str, dict[str, Any]] = {}
    for row_name, seeds in result.per_seed.items():
        metrics = [None]
        if ROWS[row_name].behaviour == "oscillation":
            metrics += ["oscillating_episode_rate", "mean_abs_delta_omega"]
        for metric in metrics:
            label = row_name if metric is None else f"{row_name}:{metric}"
            per = [_row_values(seeds[s], metric) for s in sorted(seeds)]
            out[label] = {k: summarize_values([p[k] for p in per]) for k in _AGG_KEYS}
            out[label]["n_s"] = ROWS[row_name].sample_size
    return out


# ---------------------------------------------------------------------------- findings
def findings(result: Table2Result) -> list[str]:
    """Plain statements computed from the results (whatever they say)."""
    out: list[str] = []
    drop = result.config.max_success_drop
    for row_name, seeds in result.per_seed.items():
        row = ROWS[row_name]
        agg = result.aggregate[row_name]
        fixed = [s for s in sorted(seeds) if seeds[s].get("fix")]
        n = len(seeds)
        if not fixed:
            out.append(f"`{row_name}`: no candidate option set changed any node in any seed.")
            continue
        m1, m2, cut = agg["M1"]["mean"], agg["M2"]["mean"], agg["cut"]["mean"]
        ds = agg["success_change"]["mean"]
        met = [s for s in fixed
               if (seeds[s]["fix"]["efficiency"][seeds[s]["target_metric"]]["cut"] or 0) >= 0.9
               and seeds[s]["fix"]["success_change"] >= -drop - 1e-9]
        metric = "freezing rate" if row.behaviour == "freezing" else \
            "oscillation rate (share of timesteps)"
        cuts = [seeds[s]["fix"]["efficiency"][seeds[s]["target_metric"]]["cut"] for s in fixed]
        cut_text = "undefined (M1 = 0)" if cut is None else (
            f"{100 * cut:.0f}%; per seed " + ", ".join(
                "–" if c is None else f"{100 * c:.0f}%" for c in cuts))
        out.append(
            f"`{row_name}` ({row.scenario}): the {metric} went from {_pct(m1)} to {_pct(m2)} "
            f"on held-out seeds (mean over {len(fixed)} seed{'s' if len(fixed) > 1 else ''}; "
            f"cut {cut_text}), success changed by {100 * ds:+.1f} points; "
            f"the aim (cut ≥ 90%, success down ≤ {100 * drop:.0f} points) is met in "
            f"{len(met)} of {n} seeds."
        )
        worse = [s for s in fixed if seeds[s]["candidates"][seeds[s]["chosen"]]["target"]
                 >= seeds[s]["detection_baseline"]["fix_scenario"][seeds[s]["target_metric"]]]
        if worse:
            out.append(f"`{row_name}`: in {len(worse)} of {len(fixed)} seeds "
                       f"({', '.join(map(str, worse))}) the chosen candidate did not lower the "
                       "target metric even on the detection seeds; no option set of the grid "
                       "that kept success did.")
        for s in fixed:
            e = seeds[s]
            base = e["detection_baseline"]
            changing = [c for c in e["candidates"] if c["n_plus"] > 0]
            best = min(changing, key=lambda c: c["target"])
            pick = e["candidates"][e["chosen"]]
            if best["target"] < pick["target"]:
                fix_ok = _pct(base["fix_scenario"]["success_rate"])
                final_ok = _pct(base["final_stage"]["success_rate"])
                out.append(
                    f"`{row_name}` seed {s}: the lowest target on the detection seeds "
                    f"({_pct(best['target'])}, `{_opt_text(best['options'])}`, N+ "
                    f"{best['n_plus']}) was not chosen: success {fix_ok} → "
                    f"{_pct(best['success'])} in `{row.scenario}`, {final_ok} → "
                    f"{_pct(best['final_success'])} in `{result.curriculum[-1]}`.")
        per = [seeds[s]["per_scenario"] for s in fixed if seeds[s].get("per_scenario")]
        if per:
            drops = {sc: float(np.mean([p[sc]["after"]["success_rate"]
                                        - p[sc]["before"]["success_rate"] for p in per]))
                     for sc in per[0]}
            worst = min(drops, key=lambda sc: drops[sc])
            if drops[worst] < -drop:
                fz = float(np.mean([p[worst]["after"]["freezing_rate"]
                                    - p[worst]["before"]["freezing_rate"] for p in per]))
                col = float(np.mean([p[worst]["after"]["collision_rate"]
                                     - p[worst]["before"]["collision_rate"] for p in per]))
                out.append(f"`{row_name}`: side effect: success in `{worst}` changed by "
                           f"{100 * drops[worst]:+.1f} points (freezing {100 * fz:+.1f}, "
                           f"collision {100 * col:+.1f}), the largest drop over the scenarios.")
            else:
                out.append(f"`{row_name}`: no scenario lost more than {100 * drop:.0f} points of "
                           "success on average after the fix.")
        kept = sum(1 for s in fixed if seeds[s]["chosen_kept_success"])
        if kept < len(fixed):
            out.append(f"`{row_name}`: in {len(fixed) - kept} of {len(fixed)} seeds no candidate "
                       "kept success on the detection seeds; the lowest target metric was taken.")
        if row.behaviour == "freezing":
            anat = [seeds[s]["anatomy"]["before"] for s in fixed]
            frozen = sum(a["n_frozen"] for a in anat)
            if frozen:
                dith = sum(a["n_dithering"] for a in anat)
                stop = np.mean([a["stop_share"] for a in anat if a["stop_share"] is not None])
                paper_share = [a.get("share_of_tail_leaves_flagged_by_paper_defaults")
                               for a in anat]
                paper_share = [p for p in paper_share if p is not None]
                out.append(
                    f"`{row_name}`: {dith} of {frozen} frozen held-out episodes (before the fix) "
                    f"end in an in-place left-right dither (≥ 90% zero-linear actions, ≥ 90% "
                    f"direction flips in the last {TAIL_STEPS} steps); the stop action makes "
                    f"{100 * stop:.1f}% of those steps"
                    + (f", and the paper's default detector (a_F = stop, m_A = 0) flags "
                       f"{100 * np.mean(paper_share):.0f}% of the leaves they visit."
                       if paper_share else ".")
                )
            opts = [seeds[s]["fix"]["options"] for s in fixed]
            out.append(f"`{row_name}`: options chosen on the detection seeds: "
                       + "; ".join(f"seed {s}: `{_opt_text(o)}`" for s, o in zip(fixed, opts,
                                                                                  strict=True)))
        else:
            alt = result.aggregate.get(f"{row_name}:oscillating_episode_rate", {})
            dw = result.aggregate.get(f"{row_name}:mean_abs_delta_omega", {})
            if alt and alt["M1"]["mean"] is not None:
                out.append(
                    f"`{row_name}`: episodes with any oscillation {_pct(alt['M1']['mean'])} → "
                    f"{_pct(alt['M2']['mean'])} (the paper: 96% → 6%); mean |Δω| "
                    f"{dw['M1']['mean']:.3f} → {dw['M2']['mean']:.3f}.")
            cov = [seeds[s]["anatomy"]["after"]["share_at_nodes"] for s in fixed]
            cov = [c for c in cov if c is not None]
            slow = [seeds[s]["anatomy"]["after"]["share_slow_turns"] for s in fixed]
            slow = [c for c in slow if c is not None]
            if cov:
                out.append(
                    f"`{row_name}`: after the fix, {100 * np.mean(cov):.0f}% of the oscillating "
                    "held-out steps are taken at leaves the fix slowed and "
                    f"{100 * np.mean(slow):.0f}% use a slowed (0.4) turn: Algorithm 5 keeps "
                    "each action's turn direction, and the 5-action rule counts directions, not "
                    "magnitudes.")
            opts = [seeds[s]["fix"]["options"] | {"n_e": seeds[s]["fix"]["n_detection_episodes"]}
                    for s in fixed]
            out.append(f"`{row_name}`: options chosen on the detection seeds: "
                       + "; ".join(f"seed {s}: `{_opt_text(o)}`" for s, o in zip(fixed, opts,
                                                                                  strict=True)))
    return out


def _opt_text(options: Mapping[str, Any]) -> str:
    return ", ".join(f"{k}={v}" for k, v in options.items()) or "defaults"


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


def _fmt(v: Any, kind: str = "float", digits: int = 3) -> str:
    if v is None:
        return "–"
    if kind == "pct":
        return f"{100 * float(v):.1f}%"
    if kind == "int":
        return f"{float(v):.0f}"
    return f"{float(v):.{digits}g}" if abs(float(v)) >= 1000 else f"{float(v):.{digits}f}"


def _ms(agg: Mapping[str, Any], kind: str = "float", digits: int = 3) -> str:
    if agg.get("mean") is None:
        return "–"
    if agg["n"] < 2:
        return _fmt(agg["mean"], kind, digits)
    if kind == "pct":
        return f"{100 * agg['mean']:.1f} ± {100 * agg['std']:.1f}%"
    if kind == "int":
        return f"{agg['mean']:.0f} ± {agg['std']:.0f}"
    return f"{agg['mean']:.{digits}f} ± {agg['std']:.{digits}f}"


def _table(headers: Sequence[str], rows: Sequence[Sequence[Any]]) -> str:
    lines = ["| " + " | ".join(headers) + " |",
             "|" + "|".join("---" for _ in headers) + "|"]
    lines += ["| " + " | ".join(str(c) for c in r) + " |" for r in rows]
    return "\n".join(lines)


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


def _freeze_totals(anatomies: Sequence[Mapping[str, Any]]) -> dict[str, Any]:
    """Frozen and dithering episodes, and the mean shares, over several anatomies."""
    frozen = sum(a["n_frozen"] for a in anatomies)
    out: dict[str, Any] = {"n_frozen": frozen,
                           "n_dithering": sum(a["n_dithering"] for a in anatomies),
                           "n_episodes": sum(a["n_episodes"] for a in anatomies)}
    for key in ("stop_share", "zero_linear_share", "share_of_tail_leaves_flagged_by_paper_defaults",
                "share_of_tail_leaves_flagged_by_chosen"):
        known = [a[key] for a in anatomies if a.get(key) is not None]
        out[key] = float(np.mean(known)) if known else None
    return out


def _analysis(result: Table2Result) -> list[str]:
    """The analysis paragraphs, every claim computed from the results."""
    out = []
    rows = result.config.rows
    for r in rows:
        row = ROWS[r]
        entries = [e for e in result.per_seed[r].values() if e.get("fix")]
        if not entries:
            continue
        a = result.aggregate[r]
        ex = result.expert.get(row.scenario, {})
        paper = PAPER_TABLE2[row.paper]
        e_text = "the curriculum + " + ", ".join(f"`{s}`" for s in row.extra_scenarios) \
            if row.extra_scenarios else "the curriculum only"
        if row.behaviour == "freezing":
            before = _freeze_totals([e["anatomy"]["before"] for e in entries])
            after = _freeze_totals([e["anatomy"]["after"] for e in entries])
            ex_an = ex.get("freeze_anatomy") or {}
            text = (f"- **`{r}`** (tree over {e_text}): initial freezing rate in "
                    f"`{row.scenario}` {_ms(a['M1'], 'pct')} (paper {100 * paper['M1']:.0f}%; "
                    f"expert {_pct(ex.get('freezing_rate'))}). ")
            if before["n_frozen"]:
                text += (
                    f"Of the {before['n_frozen']} frozen held-out episodes, "
                    f"{before['n_dithering']} end dithering on the spot (last {TAIL_STEPS} "
                    f"steps: {_pct(before['zero_linear_share'])} zero-linear actions, stop "
                    f"action {_pct(before['stop_share'])})")
                if ex_an.get("n_frozen"):
                    text += (f"; the expert's frozen episodes do the same "
                             f"({ex_an['n_dithering']} of {ex_an['n_frozen']} dither)")
                text += (
                    ". The paper's default detector (a_F = the stop action, m_A = 0) flags "
                    f"{_pct(before['share_of_tail_leaves_flagged_by_paper_defaults'])} of the "
                    "leaves those episodes end in, the chosen options "
                    f"{_pct(before['share_of_tail_leaves_flagged_by_chosen'])}. Algorithm 3 "
                    "gives a flagged leaf a pure rotation, which a rotating leaf already has; "
                    "the grid therefore also offers the modifier's `right_action`/"
                    "`left_action` with forward motion. ")
            else:
                text += "No held-out episode froze before the fix, so there was nothing to cut. "
            cut = a["cut"]["mean"]
            text += (f"After the fix: {_ms(a['M2'], 'pct')} freezing"
                     + (f" (cut {100 * cut:.0f}%)" if cut is not None else "")
                     + f", {after['n_frozen']} frozen episodes, success "
                     f"{_ms(a['success_before'], 'pct')} → {_ms(a['success_after'], 'pct')}.")
            out.append(text)
        else:
            alt = result.aggregate[f"{r}:oscillating_episode_rate"]
            dw = result.aggregate[f"{r}:mean_abs_delta_omega"]
            cov = [e["anatomy"]["after"]["share_at_nodes"] for e in entries
                   if e["anatomy"]["after"]["share_at_nodes"] is not None]
            slowed = [e["anatomy"]["n_slowed_leaves"] for e in entries]
            text = (f"- **`{r}`** (tree over {e_text}): in `{row.scenario}` the tree "
                    f"oscillates in {_ms(a['M1'], 'pct')} of timesteps and "
                    f"{_ms(alt['M1'], 'pct')} of episodes (paper {100 * paper['M1']:.0f}%; "
                    f"expert {_pct(ex.get('oscillation_rate'))} of timesteps, "
                    f"{_pct(ex.get('oscillating_episode_rate'))} of episodes). After the fix: "
                    f"{_ms(a['M2'], 'pct')} of timesteps, {_ms(alt['M2'], 'pct')} of episodes, "
                    f"mean |Δω| {_ms(dw['M1'])} → {_ms(dw['M2'])}. Algorithm 5 gives a leaf the "
                    "reduced-magnitude counterpart of its action, which turns the same way "
                    "(|ω| 1.0 → 0.4), while the oscillation rule looks only at turn directions: "
                    "a slowed leaf still counts as oscillating unless the slower motion changes "
                    "the path. What the edit lowers directly is |Δω|.")
            if cov:
                text += (f" After the fix {100 * float(np.mean(cov)):.0f}% of the oscillating "
                         "held-out steps are still taken at the slowed leaves.")
            n1 = a["N1"]["mean"]
            if n1 is not None:
                text += (f" The fix slowed {np.mean(slowed):.0f} leaves on average in trees of "
                         f"{n1:.0f} nodes (paper: 11 of {paper['N1']}).")
            out.append(text)
    return out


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
