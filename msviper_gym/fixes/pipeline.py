"""The fix pipeline: run a detector, apply a modifier, measure before and after.

It reads top to bottom::

    context  = DetectionContext.for_tree(tree, make_env="MSViper/Indoor-v0", scenario="blockade")
    findings = run_detector(get_detector("freezing"), context)
    change   = apply_modifier(get_modifier("freezing"), findings, context)
    change.tree.save("fixed.json")

and :func:`fix_tree` does all of it plus the before/after evaluation on held-out seeds, and
returns a :class:`~msviper_gym.fixes.report.FixReport` (N1, N2, N+, the target metric, success
and collision before and after, e_O, e_R) that the ``msviper fix`` command writes as JSON and
Markdown. The env is probed once (:func:`msviper_gym.rollouts.probe_env`: action table, layout,
horizon) and both trees are measured by the evaluation runner
(:func:`msviper_gym.evaluation.measure_episodes`) on the same held-out seeds; the report keeps
the per-episode rows of both runs.

Each plugin runs with its declared option defaults filled in under the options given
(:func:`~msviper_gym.fixes.contract.with_declared_defaults`). What a plugin does wrong is
refused with a :class:`~msviper_gym.fixes.contract.PluginRuntimeError` or
:class:`~msviper_gym.fixes.contract.InvalidModificationError` that names the plugin and its
distribution, as load failures do.
"""

from __future__ import annotations

from collections.abc import Mapping
from dataclasses import dataclass, field
from typing import TYPE_CHECKING, Any

from msviper_gym.actions import EXPANDED_ACTIONS, ActionTable
from msviper_gym.errors import MsviperError
from msviper_gym.fixes.contract import (
    DetectionContext,
    Findings,
    InvalidModificationError,
    PluginRuntimeError,
    _jsonable,
    check_action_options,
    check_options,
    plugin_options,
    with_declared_defaults,
)
from msviper_gym.fixes.discovery import PluginRegistry, plugin_label, plugin_registry
from msviper_gym.fixes.report import FixReport, seed_text
from msviper_gym.layout import FeatureLayout
from msviper_gym.tree import DecisionTree, EditRecord, TreeDiff, diff_trees

if TYPE_CHECKING:  # pragma: no cover
    from msviper_gym.rollouts import EnvInfo

__all__ = [
    "Modification",
    "SeedOverlapError",
    "apply_modifier",
    "check_plugin_options",
    "detect_tree",
    "fix_tree",
    "run_detector",
]


class SeedOverlapError(MsviperError, ValueError):
    """Evaluation seeds that overlap the detection seeds (the evaluation must be held out)."""


# --------------------------------------------------------------------------- detect
def run_detector(detector: Any, context: DetectionContext) -> Findings:
    """Run ``detector`` on ``context`` with the contract's checks.

    Checks first what the detector declares (``requires`` groups, ``needs_env``), then that it
    returned :class:`~msviper_gym.fixes.contract.Findings` of live node ids without editing the
    tree. The detector sees ``context`` with its declared option defaults filled in.

    Raises
    ------
    MissingFeatureGroupError
        The tree's layout lacks a group the detector needs (named in the message).
    MissingEnvError
        The detector needs an env and none was given.
    PluginRuntimeError
        The detector raised an unexpected exception or broke the contract.
    """
    requires = tuple(getattr(detector, "requires", ()) or ())
    if requires:
        context.require_layout(requires, by=f"detector {detector.name!r}")
    if getattr(detector, "needs_env", False):
        context.require_env(by=f"detector {detector.name!r}")
    context = with_declared_defaults(context, detector)
    tree = context.tree
    mark = tree.mark()
    try:
        findings = detector.detect(context)
    except MsviperError:
        raise
    except Exception as exc:
        raise PluginRuntimeError(
            f"{plugin_label(detector, 'detector')} raised {type(exc).__name__}: {exc}"
        ) from exc
    if not isinstance(findings, Findings):
        raise PluginRuntimeError(
            f"{plugin_label(detector, 'detector')} returned {type(findings).__name__}; "
            "detect() must return Findings"
        )
    if tree.mark() != mark:
        raise PluginRuntimeError(
            f"{plugin_label(detector, 'detector')} edited the tree; detect() must not change it"
        )
    for node in findings.nodes:
        if not 0 <= node < tree.node_count or tree.detached[node]:
            raise PluginRuntimeError(
                f"{plugin_label(detector, 'detector')} flagged node {node}, which is not a node "
                f"of the tree (ids 0..{tree.node_count - 1}, detached ones excluded)"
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
    that N+ can be counted. The modifier sees ``context`` with its declared option defaults
    filled in.

    Raises
    ------
    InvalidModificationError
        The result breaks one of these rules; nothing is returned, nothing written.
    PluginRuntimeError
        The modifier raised an unexpected exception or returned something other than a
        mapping or ``None``.
    """
    from msviper_gym.tree import TreeError

    context = with_declared_defaults(context, modifier)
    original = context.tree
    tree = original.copy()
    mark = tree.mark()
    try:
        notes = modifier.modify(tree, findings, context)
    except MsviperError:
        raise
    except Exception as exc:
        raise PluginRuntimeError(
            f"{plugin_label(modifier, 'modifier')} raised {type(exc).__name__}: {exc}"
        ) from exc
    if notes is not None and not isinstance(notes, Mapping):
        raise PluginRuntimeError(
            f"{plugin_label(modifier, 'modifier')} returned {type(notes).__name__}; modify() "
            "returns a mapping or None"
        )

    def refused(why: str) -> InvalidModificationError:
        return InvalidModificationError(
            f"{plugin_label(modifier, 'modifier')} produced an invalid tree, refused: {why}"
        )

    try:
        tree.validate()
    except TreeError as exc:
        raise refused(str(exc)) from exc
    edits = list(tree.edit_log[mark:])
    if any(rec.kind == "compact" for rec in edits):
        raise refused("it called compact(), which renumbers the nodes, so N+ cannot be counted")
    if tree.n_features != original.n_features or tree.layout != original.layout:
        raise refused("it changed the tree's features or layout")
    if n_env_actions is not None:
        used = tree.action[tree.is_leaf]
        bad = used[used >= n_env_actions]
        if bad.size:
            raise refused(
                f"a leaf uses action {int(bad.max())}, but the env has only {n_env_actions} "
                f"actions (0..{n_env_actions - 1})"
            )
    diff = diff_trees(original, tree)
    return Modification(tree, original, findings, diff, edits, dict(_jsonable(notes or {})))


# --------------------------------------------------------------------------- one call
def _resolve(plugin: Any, kind: str, registry: PluginRegistry | None) -> Any:
    if isinstance(plugin, str):
        return (registry or plugin_registry()).get(kind, plugin)
    return plugin


def check_plugin_options(
    plugin: Any, options: Mapping[str, Any], actions: ActionTable, n_actions: int
) -> None:
    """Run ``plugin.check_options(options, actions, n_actions)`` where the plugin has one.

    ``options`` get the plugin's declared defaults under them first, so the hook sees every
    value the plugin will read. The project's own errors (an
    :class:`~msviper_gym.fixes.contract.OptionError` above all) pass through; any other
    exception is a :class:`~msviper_gym.fixes.contract.PluginRuntimeError` naming the plugin.
    """
    hook = getattr(plugin, "check_options", None)
    if not callable(hook):
        return
    merged = {**plugin_options(plugin), **dict(options)}
    try:
        hook(merged, actions, int(n_actions))
    except MsviperError:
        raise
    except Exception as exc:
        kind = "modifier" if callable(getattr(plugin, "modify", None)) else "detector"
        raise PluginRuntimeError(
            f"{plugin_label(plugin, kind)} check_options raised {type(exc).__name__}: {exc}"
        ) from exc


def _context(
    tree: DecisionTree,
    make_env: Any,
    scenario: str | None,
    n_episodes: int,
    seed: int,
    options: dict[str, Any],
    actions: ActionTable | None,
    plugins: tuple[Any, ...] = (),
) -> tuple[DetectionContext, EnvInfo | None]:
    """The context for ``tree`` (layout from the tree, else the env's) and what the env probe
    read (action table, layout, action count, horizon), ``None`` without an env.

    The action options of ``plugins`` are checked here, before any episode runs, against the
    env's actions (else the action table in use), and their names replaced by ids
    (:func:`~msviper_gym.fixes.contract.check_action_options`); then each plugin's own
    ``check_options`` runs, where it has one
    (:func:`check_plugin_options`)."""
    from msviper_gym.rollouts import probe_env

    info = probe_env(make_env, scenario, seed=int(seed)) if make_env is not None else None
    env_table = info.action_table if info is not None else None
    env_layout = info.layout if info is not None else None
    layout = FeatureLayout.from_list(tree.layout) if tree.layout is not None else None
    if layout is None and env_layout is not None and len(env_layout) == tree.n_features:
        layout = env_layout
    table = actions or (env_table if isinstance(env_table, ActionTable) else EXPANDED_ACTIONS)
    if info is not None and info.n_actions is not None:
        where = make_env if isinstance(make_env, str) else getattr(make_env, "env_id", None)
        where = where if isinstance(where, str) else "the env"
        n_actions = info.n_actions
        names = table.names if table.n == n_actions and (
            actions is not None or isinstance(env_table, ActionTable)
        ) else ()
    else:
        where, n_actions, names = f"the {table.name!r} action table", table.n, table.names
    options = check_action_options(
        options, *plugins, n_actions=n_actions, names=names, where=where
    )
    for plugin in plugins:
        check_plugin_options(plugin, options, table, n_actions)
    context = DetectionContext.for_tree(
        tree, layout=layout, actions=table, make_env=make_env, scenario=scenario,
        n_episodes=n_episodes, seed=seed, options=options,
    )
    return context, info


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
    context, _ = _context(tree, make_env, scenario, n_episodes, seed, opts, actions, (det,))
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
        Plugin options; each must be declared by the detector or the modifier. The others take
        their declared defaults; the report records every value used.
    actions:
        The action table of the tree's ids (default: the env's, else the expanded table).

    Raises
    ------
    SeedOverlapError, UnknownOptionError, InvalidModificationError, PluginError,
    MissingFeatureGroupError
        See the messages.
    """
    from msviper_gym.evaluation import measure_episodes
    from msviper_gym.metrics import DEFAULT_GAMMA, MetricError, efficiency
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
            f"evaluation seeds {seed_text(evaluation_seeds)} overlap the detection seeds "
            f"{seed_text(detection_seeds)}; choose an evaluation seed outside them"
        )
    context, info = _context(tree, make_env, scenario, n_episodes, seed, opts, actions,
                             (det, mod))  # fmt: skip
    opts = dict(context.options)  # action names given as ids now
    used = {**opts, **{k: v for k, v in plugin_options(det, mod).items() if k not in opts}}
    findings = run_detector(det, context)
    n_env_actions = info.n_actions if info is not None else None
    change = apply_modifier(mod, findings, context, n_env_actions=n_env_actions)
    target = getattr(det, "target_metric", None)
    before = after = before_run = after_run = None
    e_o = e_r = None
    note = None
    if make_env is not None:
        kwargs = {"layout": context.layout, "gamma": used.get("gamma", DEFAULT_GAMMA),
                  "env_info": info}
        before_run = measure_episodes(tree, make_env, scenario, n_eval, first_eval, **kwargs)
        after_run = measure_episodes(change.tree, make_env, scenario, n_eval, first_eval, **kwargs)
        before, after = before_run.summary, after_run.summary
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
        options_used=used,
        env=None if make_env is None else describe_factory(_factory(make_env)),
        scenario=scenario,
        detection_seeds=detection_seeds if getattr(det, "needs_env", False) else [],
        evaluation_seeds=evaluation_seeds if make_env is not None else [],
        target_metric=target,
        before=before,
        after=after,
        before_run=before_run,
        after_run=after_run,
        e_o=e_o,
        e_r=e_r,
        efficiency_note=note,
    )


def _factory(make_env: Any) -> Any:
    from msviper_gym.rollouts import as_env_factory

    return as_env_factory(make_env)
