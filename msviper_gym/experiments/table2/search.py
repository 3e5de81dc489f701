"""Table II's option search: the candidate grids, trying one on a tree, choosing one
(:mod:`msviper_gym.experiments.table2`, step 2)."""

from __future__ import annotations

from collections.abc import Mapping, Sequence
from typing import Any

import numpy as np

from msviper_gym.experiments.table2.config import Table2Error

__all__ = ["action_with", "freezing_grid", "oscillation_grid", "select_candidate", "try_options"]


# ---------------------------------------------------------------------------- candidates
def action_with(table: Any, linear: float, angular: float) -> int:
    """The first action of ``table`` with fractions (``linear``, ``angular``)."""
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
        {"right_action": action_with(table, 0.4, -1.0),
         "left_action": action_with(table, 0.4, 1.0)},
        {"right_action": action_with(table, 0.4, -0.4),
         "left_action": action_with(table, 0.4, 0.4)},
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
    """The oscillation candidates: Algorithm 4's ``n_e``, its predicate ``F_O`` with window
    ``L`` (the authors' sign rule with L = 5, the rule's own length, or 10; the reversal rule
    with L = 10, the rule's own span) and Algorithm 5's ``z`` (split leaves with
    non-oscillating visits, or slow the whole leaf)."""
    return [
        {"options": {"predicate": predicate, "window": window, "z": z}, "n_episodes": int(n)}
        for n in n_episodes
        for predicate, window in (("sign", 5), ("sign", 10), ("reversal", 10))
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


def try_options(tree: Any, behaviour: str, env_id: str, scenario: str, seeds: range,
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
