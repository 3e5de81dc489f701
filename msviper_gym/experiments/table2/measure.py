"""Table II's measurements: running a policy, summarising episodes, the fix's efficiency,
and the anatomy of frozen and oscillating episodes."""

from __future__ import annotations

from collections.abc import Mapping, Sequence
from typing import Any

import numpy as np

from msviper_gym.experiments.table2.rows import METRICS, TAIL_STEPS

__all__ = [
    "ROW_KEYS",
    "episode_rows",
    "evaluate_metrics",
    "fix_efficiency",
    "freeze_anatomy",
    "oscillation_coverage",
    "record_episodes",
    "slowed_leaves",
    "summarize_episodes",
]


# ---------------------------------------------------------------------------- running
def record_episodes(policy: Any, env_id: str, scenario: str, seeds: Sequence[int],
                    record_obs: bool) -> list[Any]:
    """Run ``policy`` once per seed through the evaluation runner (its step cap: the env's
    horizon, else 1000) and keep the episodes (with observations when ``record_obs``)."""
    from msviper_gym.evaluation import evaluate

    result = evaluate(policy, env_id, scenario, seeds=[int(s) for s in seeds],
                      record=("obs",) if record_obs else ())
    return list(result.recordings)


def summarize_episodes(episodes: Sequence[Any], table: Any) -> dict[str, Any]:
    """The :data:`METRICS` of ``episodes`` (run with the action ``table``)."""
    from msviper_gym.evaluation import summarize

    s = summarize(episode_rows(episodes, table))
    return {k: s.get(k) for k in METRICS}


#: What :func:`episode_rows` keeps of each episode's metrics.
ROW_KEYS = ("seed", "length", "success", "collision", "freezing", "stalled", "longest_stall",
            "oscillating_steps", "reversal_steps", "mean_abs_delta_omega")


def episode_rows(episodes: Sequence[Any], table: Any, keys: Sequence[str] | None = None
                 ) -> list[dict[str, Any]]:
    """Each episode's metrics (:func:`~msviper_gym.metrics.episode_metrics` with the action
    ``table``), all of them or only ``keys``."""
    from msviper_gym.evaluation import episode_metrics

    rows = [episode_metrics(ep, table.fractions[:, 1], table.fractions[:, 0]) for ep in episodes]
    return rows if keys is None else [{k: r.get(k) for k in keys} for r in rows]


def evaluate_metrics(policy: Any, env_id: str, scenario: str, seeds: range) -> dict[str, Any]:
    """The :data:`METRICS` of ``policy`` on ``scenario``, one episode per seed of ``seeds``."""
    from msviper_gym.evaluation import evaluate

    s = evaluate(policy, env_id, scenario, len(seeds), seeds.start).summary
    return {k: s.get(k) for k in METRICS}


def fix_efficiency(m1: float | None, m2: float | None, n_plus: int, n1: int) -> dict[str, Any]:
    """M1, M2, the cut (M1 - M2) / M1, e_O and e_R of a fix (with a note where undefined)."""
    from msviper_gym.metrics import MetricError, efficiency

    try:
        e_o, e_r = efficiency(m1, m2, n_plus, n1)  # type: ignore[arg-type]
    except MetricError as exc:
        return {"M1": m1, "M2": m2, "cut": None, "e_O": None, "e_R": None, "note": str(exc)}
    cut = (m1 - m2) / m1 if m1 else None  # type: ignore[operator]
    return {"M1": m1, "M2": m2, "cut": cut, "e_O": e_o, "e_R": e_r, "note": None}


def slowed_leaves(modification: Any) -> set[int]:
    """The leaves an oscillation fix gave the slower action (from the modifier's notes)."""
    out: set[int] = set()
    for key, note in modification.notes.items():
        if not isinstance(note, Mapping) or "action" not in note:
            continue
        out.add(int(note["oscillating_leaf"]) if note.get("split") else int(key))
    return out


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
                         table: Any, rule: str = "sign") -> dict[str, Any]:
    """Of the oscillating steps of ``episodes`` (run by ``tree``), the share taken at ``nodes``
    (say, the leaves a fix slowed), and the share with a slowed (0.4) turn. ``rule``: which
    steps oscillate, ``"sign"`` (the 5-action rule, :func:`~msviper_gym.metrics.oscillation_mask`)
    or ``"reversal"`` (:func:`~msviper_gym.metrics.reversal_mask`)."""
    from msviper_gym.evaluation import oscillation_mask, reversal_mask

    if rule not in ("sign", "reversal"):
        raise ValueError(f"rule must be 'sign' or 'reversal', got {rule!r}")
    marker = oscillation_mask if rule == "sign" else reversal_mask
    ang = table.fractions[:, 1]
    n_osc = at_nodes = slow = 0
    for ep in episodes:
        if ep.length == 0 or ep.obs is None:
            continue
        mask = marker(ang[ep.actions])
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
