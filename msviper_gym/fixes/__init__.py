"""Behaviour fixes: detect the nodes behind a bad behaviour, edit them, measure what it bought.

One module per behaviour, each with a detector and a modifier (registered as plugins through
msviper-gym's own entry points, see :mod:`msviper_gym.plugins`):

========================= =================================================== =============
name                      finds / changes                                     paper
========================= =================================================== =============
``freezing``              stop leaves among static obstacles → pure rotation  Alg. 2, 3
``oscillation``           leaves active while oscillating → slower action     Alg. 4, 5
``vibration``             nodes on the vibration-space boundary → ``M_c``     Alg. 8, 9
``vibration-threshold``   splits on roll/pitch rates → threshold ``+ h``      Alg. 6, 7
========================= =================================================== =============

The pipeline reads top to bottom::

    context  = DetectionContext.for_tree(tree, make_env="MSViper/Indoor-v0", scenario="blockade")
    findings = run_detector(get_detector("freezing"), context)
    change   = apply_modifier(get_modifier("freezing"), findings, context)
    change.tree.save("fixed.json")

and :func:`fix_tree` does all of it plus the before/after evaluation on held-out seeds, and
returns a :class:`FixReport` (N1, N2, N+, the target metric, success and collision before and
after, e_O, e_R) that the ``msviper fix`` command writes as JSON and Markdown.
"""

from __future__ import annotations

from collections.abc import Mapping
from dataclasses import dataclass, field
from typing import Any

from msviper_gym.actions import EXPANDED_ACTIONS, ActionTable
from msviper_gym.errors import MsviperError
from msviper_gym.fixes.freezing import FreezingDetector, FreezingModifier
from msviper_gym.fixes.oscillation import OscillationDetector, OscillationModifier
from msviper_gym.fixes.vibration import (
    VibrationSpaceDetector,
    VibrationSpaceModifier,
    VibrationThresholdDetector,
    VibrationThresholdModifier,
)
from msviper_gym.layout import FeatureLayout
from msviper_gym.plugins import (
    DetectionContext,
    Findings,
    PluginError,
    PluginRegistry,
    PluginRuntimeError,
    _jsonable,
    check_options,
    plugin_registry,
)
from msviper_gym.tree import DecisionTree, EditRecord, TreeDiff, diff_trees

__all__ = [
    "FixReport",
    "FreezingDetector",
    "FreezingModifier",
    "InvalidModificationError",
    "Modification",
    "OscillationDetector",
    "OscillationModifier",
    "SeedOverlapError",
    "VibrationSpaceDetector",
    "VibrationSpaceModifier",
    "VibrationThresholdDetector",
    "VibrationThresholdModifier",
    "apply_modifier",
    "detect_tree",
    "fix_tree",
    "run_detector",
]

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


class InvalidModificationError(PluginError, ValueError):
    """A modifier produced a tree that is invalid, or invalid for the env; it is refused."""


class SeedOverlapError(MsviperError, ValueError):
    """Evaluation seeds that overlap the detection seeds (the evaluation must be held out)."""


def _plugin_label(plugin: Any, kind: str) -> str:
    module = type(plugin).__module__.split(".")[0]
    return f"{kind} {getattr(plugin, 'name', '?')!r} ({module})"


# --------------------------------------------------------------------------- detect
def run_detector(detector: Any, context: DetectionContext) -> Findings:
    """Run ``detector`` on ``context`` with the contract's checks.

    Checks first what the detector declares (``requires`` groups, ``needs_env``), then that it
    returned :class:`~msviper_gym.plugins.Findings` of live node ids without editing the tree.

    Raises
    ------
    MissingFeatureGroupError
        The tree's layout lacks a group the detector needs (named in the message).
    MissingEnvError
        The detector needs an env and none was given.
    PluginRuntimeError
        The detector raised an unexpected exception or broke the contract.
    """
    label = _plugin_label(detector, "detector")
    requires = tuple(getattr(detector, "requires", ()) or ())
    if requires:
        context.require_layout(requires, by=f"detector {detector.name!r}")
    if getattr(detector, "needs_env", False):
        context.require_env(by=f"detector {detector.name!r}")
    tree = context.tree
    mark = tree.mark()
    try:
        findings = detector.detect(context)
    except MsviperError:
        raise
    except Exception as exc:
        raise PluginRuntimeError(f"{label} raised {type(exc).__name__}: {exc}") from exc
    if not isinstance(findings, Findings):
        raise PluginRuntimeError(
            f"{label} returned {type(findings).__name__}; detect() must return Findings"
        )
    if tree.mark() != mark:
        raise PluginRuntimeError(f"{label} edited the tree; detect() must not change it")
    for node in findings.nodes:
        if not 0 <= node < tree.node_count or tree.detached[node]:
            raise PluginRuntimeError(
                f"{label} flagged node {node}, which is not a node of the tree "
                f"(ids 0..{tree.node_count - 1}, detached ones excluded)"
            )
    return findings


# --------------------------------------------------------------------------- modify
@dataclass
class Modification:
    """The result of :func:`apply_modifier`: the edited copy and what changed."""

    tree: DecisionTree
    original: DecisionTree
    findings: Findings
    diff: TreeDiff
    edits: list[EditRecord]
    notes: dict[str, Any] = field(default_factory=dict)

    @property
    def n1(self) -> int:
        """Nodes before the modification."""
        return self.original.n_nodes

    @property
    def n2(self) -> int:
        """Nodes after."""
        return self.tree.n_nodes

    @property
    def n_plus(self) -> int:
        """N+: nodes added, removed or changed."""
        return self.diff.n_plus


def apply_modifier(
    modifier: Any,
    findings: Findings,
    context: DetectionContext,
    *,
    n_env_actions: int | None = None,
) -> Modification:
    """Run ``modifier`` on a copy of ``context.tree`` and check the result.

    ``context.tree`` is never changed. The copy must still be a valid tree (``validate()``)
    with the same features and layout, its leaves must use actions the env has (when
    ``n_env_actions`` is given), and the node ids must still correspond (no ``compact()``), so
    that N+ can be counted.

    Raises
    ------
    InvalidModificationError
        The result breaks one of these rules; nothing is returned, nothing written.
    PluginRuntimeError
        The modifier raised an unexpected exception or returned something other than a
        mapping or ``None``.
    """
    from msviper_gym.tree import TreeError

    label = _plugin_label(modifier, "modifier")
    original = context.tree
    tree = original.copy()
    mark = tree.mark()
    try:
        notes = modifier.modify(tree, findings, context)
    except MsviperError:
        raise
    except Exception as exc:
        raise PluginRuntimeError(f"{label} raised {type(exc).__name__}: {exc}") from exc
    if notes is not None and not isinstance(notes, Mapping):
        raise PluginRuntimeError(
            f"{label} returned {type(notes).__name__}; modify() returns a mapping or None"
        )
    refused = f"{label} produced an invalid tree, refused"
    try:
        tree.validate()
    except TreeError as exc:
        raise InvalidModificationError(f"{refused}: {exc}") from exc
    edits = list(tree.edit_log[mark:])
    if any(rec.kind == "compact" for rec in edits):
        raise InvalidModificationError(
            f"{refused}: it called compact(), which renumbers the nodes, so N+ cannot be counted"
        )
    if tree.n_features != original.n_features or tree.layout != original.layout:
        raise InvalidModificationError(f"{refused}: it changed the tree's features or layout")
    if n_env_actions is not None:
        used = tree.action[tree.is_leaf]
        bad = used[used >= n_env_actions]
        if bad.size:
            raise InvalidModificationError(
                f"{refused}: a leaf uses action {int(bad.max())}, but the env has only "
                f"{n_env_actions} actions (0..{n_env_actions - 1})"
            )
    diff = diff_trees(original, tree)
    return Modification(tree, original, findings, diff, edits, dict(_jsonable(notes or {})))


# --------------------------------------------------------------------------- the report
@dataclass
class FixReport:
    """Everything ``msviper fix`` reports (see :meth:`to_dict` / :meth:`to_markdown`)."""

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

    @property
    def tree(self) -> DecisionTree:
        """The modified tree."""
        return self.modification.tree

    def to_dict(self) -> dict[str, Any]:
        """JSON-ready form."""
        mod = self.modification

        def metrics(m: dict[str, Any] | None) -> dict[str, Any] | None:
            if m is None:
                return None
            return {k: m.get(k) for k in ("n_episodes", *REPORTED_METRICS)}

        return _jsonable(
            {
                "detector": self.detector,
                "modifier": self.modifier,
                "options": {k: v for k, v in self.options.items() if not callable(v)},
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
            f"- detection seeds: {_seed_text(self.detection_seeds)}; evaluation seeds "
            f"(held out): {_seed_text(self.evaluation_seeds)}",
        ]
        if d["options"]:
            lines.append(f"- options: {d['options']}")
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


def _seed_text(seeds: list[int]) -> str:
    if not seeds:
        return "–"
    if seeds == list(range(seeds[0], seeds[0] + len(seeds))):
        return f"{seeds[0]}..{seeds[-1]}" if len(seeds) > 1 else str(seeds[0])
    return ", ".join(map(str, seeds))


# --------------------------------------------------------------------------- one call
def _resolve(plugin: Any, kind: str, registry: PluginRegistry | None) -> Any:
    if isinstance(plugin, str):
        return (registry or plugin_registry()).get(kind, plugin)
    return plugin


def _probe_env(make_env: Any, scenario: str | None, seed: int) -> tuple[Any, Any, int | None]:
    """``(action_table, layout, n_actions)`` of the env the factory makes."""
    from msviper_gym.layout import get_feature_layout
    from msviper_gym.rollouts import as_env_factory, env_attr

    env = as_env_factory(make_env)(scenario, seed)
    try:
        n = getattr(env.action_space, "n", None)
        return env_attr(env, "action_table"), get_feature_layout(env), None if n is None else int(n)
    finally:
        env.close()


def _context(
    tree: DecisionTree,
    make_env: Any,
    scenario: str | None,
    n_episodes: int,
    seed: int,
    options: dict[str, Any],
    actions: ActionTable | None,
) -> tuple[DetectionContext, int | None]:
    """The context for ``tree`` (layout from the tree, else the env's) and the env's action
    count."""
    env_table = env_layout = n_env_actions = None
    if make_env is not None:
        env_table, env_layout, n_env_actions = _probe_env(make_env, scenario, int(seed))
    layout = FeatureLayout.from_list(tree.layout) if tree.layout is not None else None
    if layout is None and env_layout is not None and len(env_layout) == tree.n_features:
        layout = env_layout
    table = actions or (env_table if isinstance(env_table, ActionTable) else EXPANDED_ACTIONS)
    context = DetectionContext.for_tree(
        tree, layout=layout, actions=table, make_env=make_env, scenario=scenario,
        n_episodes=n_episodes, seed=seed, options=options,
    )
    return context, n_env_actions


def detect_tree(
    tree: DecisionTree,
    detector: Any,
    *,
    make_env: Any = None,
    scenario: str | None = None,
    n_episodes: int = 10,
    seed: int = 0,
    options: Mapping[str, Any] | None = None,
    actions: ActionTable | None = None,
    registry: PluginRegistry | None = None,
) -> Findings:
    """Run ``detector`` (an object or a name) on ``tree``; see :func:`fix_tree` for the
    parameters. Options must be declared by the detector."""
    det = _resolve(detector, "detector", registry)
    opts = check_options(dict(options or {}), det)
    context, _ = _context(tree, make_env, scenario, n_episodes, seed, opts, actions)
    return run_detector(det, context)


def fix_tree(
    tree: DecisionTree,
    detector: Any,
    modifier: Any = None,
    *,
    make_env: Any = None,
    scenario: str | None = None,
    n_episodes: int = 10,
    seed: int = 0,
    eval_episodes: int | None = None,
    eval_seed: int | None = None,
    options: Mapping[str, Any] | None = None,
    actions: ActionTable | None = None,
    registry: PluginRegistry | None = None,
) -> FixReport:
    """Detect, modify and (with an env) evaluate before and after on held-out seeds.

    Parameters
    ----------
    tree:
        The tree to fix; it is not changed (the report holds the modified copy).
    detector, modifier:
        Plugin objects or names (``modifier`` defaults to the detector's name).
    make_env, scenario:
        Env id or factory, and scenario, for detection (when the detector runs the tree) and
        for the before/after evaluation. Without an env nothing is measured.
    n_episodes, seed:
        Detection episodes ``seed .. seed + n_episodes - 1``.
    eval_episodes, eval_seed:
        Evaluation episodes (default: as many as for detection) from ``eval_seed`` (default:
        the first seed after the detection seeds). They must not overlap the detection seeds.
    options:
        Plugin options; each must be declared by the detector or the modifier.
    actions:
        The action table of the tree's ids (default: the env's, else the expanded table).

    Raises
    ------
    SeedOverlapError, UnknownOptionError, InvalidModificationError, PluginError,
    MissingFeatureGroupError
        See the messages.
    """
    from msviper_gym.metrics import DEFAULT_GAMMA, MetricError, efficiency, measure
    from msviper_gym.rollouts import describe_factory

    det = _resolve(detector, "detector", registry)
    mod = _resolve(det.name if modifier is None else modifier, "modifier", registry)
    opts = check_options(dict(options or {}), det, mod)
    n_eval = int(eval_episodes if eval_episodes is not None else n_episodes)
    detection_seeds = [int(seed) + k for k in range(int(n_episodes))]
    first_eval = int(eval_seed) if eval_seed is not None else int(seed) + int(n_episodes)
    evaluation_seeds = [first_eval + k for k in range(n_eval)]
    overlap = set(detection_seeds) & set(evaluation_seeds)
    if make_env is not None and getattr(det, "needs_env", False) and overlap:
        raise SeedOverlapError(
            f"evaluation seeds {_seed_text(evaluation_seeds)} overlap the detection seeds "
            f"{_seed_text(detection_seeds)}; choose an evaluation seed outside them"
        )
    context, n_env_actions = _context(tree, make_env, scenario, n_episodes, seed, opts, actions)
    layout = context.layout
    findings = run_detector(det, context)
    change = apply_modifier(mod, findings, context, n_env_actions=n_env_actions)
    target = getattr(det, "target_metric", None)
    before = after = None
    e_o = e_r = None
    note = None
    if make_env is not None:
        kwargs = {"layout": layout, "gamma": opts.get("gamma", DEFAULT_GAMMA)}
        before = measure(tree, make_env, scenario, n_eval, first_eval, **kwargs)
        after = measure(change.tree, make_env, scenario, n_eval, first_eval, **kwargs)
        if target is None:
            note = "the detector names no target metric"
        elif before.get(target) is None:
            note = f"the env does not report {target}"
        else:
            try:
                e_o, e_r = efficiency(before[target], after[target], change.n_plus, change.n1)
            except MetricError as exc:
                note = str(exc)
    else:
        note = "no env, nothing measured"
    return FixReport(
        detector=det.name,
        modifier=mod.name,
        findings=findings,
        modification=change,
        options=opts,
        env=None if make_env is None else describe_factory(_factory(make_env)),
        scenario=scenario,
        detection_seeds=detection_seeds if getattr(det, "needs_env", False) else [],
        evaluation_seeds=evaluation_seeds if make_env is not None else [],
        target_metric=target,
        before=before,
        after=after,
        e_o=e_o,
        e_r=e_r,
        efficiency_note=note,
    )


def _factory(make_env: Any) -> Any:
    from msviper_gym.rollouts import as_env_factory

    return as_env_factory(make_env)
