"""The fix report: what ``msviper fix`` writes as ``<out stem>.report.json`` and ``.report.md``.

:class:`FixReport` is what :func:`msviper_gym.fixes.pipeline.fix_tree` returns. Its JSON form
(:meth:`FixReport.to_dict`) has these keys:

=================================== ==========================================================
key                                 meaning
=================================== ==========================================================
``detector``, ``modifier``          the plugins' names
``options``                         every option the pair ran with: those given, and the
                                    declared defaults of the others (callables left out)
``options_given``                   the options given (``--option``), as checked
``env``, ``scenario``               what the tree was run and measured in (``null``: none)
``sources``                         files involved (the CLI adds ``tree`` and ``out``)
``detection_seeds``                 seeds of the detection episodes (``[]``: no rollouts)
``evaluation_seeds``                held-out seeds of the before/after measurement
``nodes_found``, ``findings``       the flagged nodes, and the detector's findings
``nodes_changed/added/removed``     the tree diff
``edits``                           the modifier's edit log (kind, nodes, before, after)
``notes``                           what the modifier returned
``N1``, ``N2``, ``N+``              nodes before, after, and added/removed/changed
``target_metric``, ``M1``, ``M2``   the detector's target metric, before and after
``before``, ``after``               episode count and :data:`REPORTED_METRICS`
``e_O``, ``e_R``                    the paper's efficiencies (``efficiency_note`` says why not)
=================================== ==========================================================
"""

from __future__ import annotations

from dataclasses import dataclass, field
from typing import TYPE_CHECKING, Any

from msviper_gym.fixes.contract import Findings, _jsonable

if TYPE_CHECKING:  # pragma: no cover
    from msviper_gym.evaluation import EvaluationResult
    from msviper_gym.fixes.pipeline import Modification
    from msviper_gym.tree import DecisionTree

__all__ = ["REPORTED_METRICS", "FixReport", "seed_text"]

#: Metrics every fix report shows before and after, besides the target metric.
REPORTED_METRICS = (
    "success_rate",
    "collision_rate",
    "freezing_rate",
    "oscillation_rate",
    "mean_abs_delta_omega",
    "vibration",
    "reward_per_timestep",
)


def seed_text(seeds: list[int]) -> str:
    """``"3..7"`` for a run of consecutive seeds, else the seeds separated by commas."""
    if not seeds:
        return "–"
    if seeds == list(range(seeds[0], seeds[0] + len(seeds))):
        return f"{seeds[0]}..{seeds[-1]}" if len(seeds) > 1 else str(seeds[0])
    return ", ".join(map(str, seeds))


def _shown(options: dict[str, Any]) -> dict[str, Any]:
    return {k: v for k, v in options.items() if not callable(v)}


@dataclass
class FixReport:
    """Everything ``msviper fix`` reports (see :meth:`to_dict` / :meth:`to_markdown`).

    ``options`` are the options given (checked against the plugins' declarations);
    ``options_used`` adds the declared defaults of the others, which is what ran.
    ``before`` / ``after`` are the measured summaries; ``before_run`` / ``after_run`` the
    evaluation runs behind them (:class:`~msviper_gym.evaluation.EvaluationResult`, with a row
    per held-out episode, e.g. ``report.before_run.first("freezing")`` for the first seed the
    original tree froze in), ``None`` without an env. The runs are not part of the JSON.
    """

    detector: str
    modifier: str
    findings: Findings
    modification: Modification
    options: dict[str, Any]
    env: str | None
    scenario: str | None
    detection_seeds: list[int]
    evaluation_seeds: list[int]
    target_metric: str | None
    before: dict[str, Any] | None
    after: dict[str, Any] | None
    e_o: float | None
    e_r: float | None
    efficiency_note: str | None = None
    sources: dict[str, Any] = field(default_factory=dict)
    options_used: dict[str, Any] | None = None
    before_run: EvaluationResult | None = field(default=None, repr=False)
    after_run: EvaluationResult | None = field(default=None, repr=False)

    def __post_init__(self) -> None:
        if self.options_used is None:
            self.options_used = dict(self.options)

    @property
    def tree(self) -> DecisionTree:
        """The modified tree."""
        return self.modification.tree

    def to_dict(self) -> dict[str, Any]:
        """JSON-ready form (the keys are listed in the module docstring)."""
        mod = self.modification

        def metrics(m: dict[str, Any] | None) -> dict[str, Any] | None:
            if m is None:
                return None
            return {k: m.get(k) for k in ("n_episodes", *REPORTED_METRICS)}

        return _jsonable(
            {
                "detector": self.detector,
                "modifier": self.modifier,
                "options": _shown(dict(self.options_used or {})),
                "options_given": _shown(self.options),
                "env": self.env,
                "scenario": self.scenario,
                "sources": self.sources,
                "detection_seeds": self.detection_seeds,
                "evaluation_seeds": self.evaluation_seeds,
                "nodes_found": list(self.findings.nodes),
                "findings": self.findings.to_dict(),
                "nodes_changed": list(mod.diff.changed),
                "nodes_added": list(mod.diff.added),
                "nodes_removed": list(mod.diff.removed),
                "edits": [
                    {"kind": r.kind, "nodes": list(r.nodes), "before": r.before, "after": r.after}
                    for r in mod.edits
                ],
                "notes": mod.notes,
                "N1": mod.n1,
                "N2": mod.n2,
                "N+": mod.n_plus,
                "target_metric": self.target_metric,
                "M1": None if self.before is None or self.target_metric is None
                else self.before.get(self.target_metric),
                "M2": None if self.after is None or self.target_metric is None
                else self.after.get(self.target_metric),
                "before": metrics(self.before),
                "after": metrics(self.after),
                "e_O": self.e_o,
                "e_R": self.e_r,
                "efficiency_note": self.efficiency_note,
            }
        )

    def to_markdown(self) -> str:
        """A short human-readable report."""
        d = self.to_dict()

        def fmt(v: Any) -> str:
            if v is None:
                return "–"
            if isinstance(v, float):
                return f"{v:.4g}"
            return str(v)

        lines = [
            f"# Tree modification: {self.detector} → {self.modifier}",
            "",
            f"- env: {fmt(self.env)}, scenario: {fmt(self.scenario)}",
            f"- detection seeds: {seed_text(self.detection_seeds)}; evaluation seeds "
            f"(held out): {seed_text(self.evaluation_seeds)}",
        ]
        if d["options"]:
            defaults = [k for k in d["options"] if k not in d["options_given"]]
            lines.append(
                f"- options: {d['options']}"
                + (f" (defaults: {', '.join(defaults)})" if defaults else "")
            )
        lines += [
            "",
            "## Size",
            "",
            "| N1 | N2 | N+ |",
            "|---:|---:|---:|",
            f"| {d['N1']} | {d['N2']} | {d['N+']} |",
            "",
            "## Metrics (held-out seeds)",
            "",
        ]
        if self.before is None or self.after is None:
            lines.append("No env was given, so nothing was measured.")
        else:
            lines += ["| metric | before | after |", "|---|---:|---:|"]
            for key in REPORTED_METRICS:
                mark = " (target)" if key == self.target_metric else ""
                lines.append(
                    f"| {key}{mark} | {fmt(self.before.get(key))} | {fmt(self.after.get(key))} |"
                )
        lines += [
            "",
            f"- target metric: {fmt(self.target_metric)} (M1 = {fmt(d['M1'])}, "
            f"M2 = {fmt(d['M2'])})",
            f"- e_O = {fmt(self.e_o)}, e_R = {fmt(self.e_r)}"
            + (f" ({self.efficiency_note})" if self.efficiency_note else ""),
            "",
            f"## Nodes found ({len(self.findings)})",
            "",
        ]
        if self.findings.items:
            lines += ["| node | reason |", "|---:|---|"]
            lines += [f"| {f.node} | {f.reason} |" for f in self.findings.items]
        else:
            lines.append("None.")
        lines += ["", f"## Edits ({len(self.modification.edits)})", ""]
        if self.modification.edits:
            lines += ["| edit | nodes | before | after |", "|---|---|---|---|"]
            for r in d["edits"]:
                lines.append(
                    f"| {r['kind']} | {', '.join(map(str, r['nodes']))} | {r['before']} | "
                    f"{r['after']} |"
                )
        else:
            lines.append("None.")
        return "\n".join(lines) + "\n"
