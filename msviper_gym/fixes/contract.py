"""The plugin contract: what a detector or modifier is, what it receives and what it returns.

A *detector* finds the nodes of a tree behind a bad behaviour (freezing, oscillation,
vibration ...); a *modifier* edits those nodes without retraining. Both are plain objects that
satisfy a :class:`typing.Protocol` (duck typing, as stable-baselines3 does with ``predict``):

.. code-block:: python

    class MyDetector:
        name = "mine"
        description = "leaves that do something bad"
        requires = ("grid",)          # optional: feature-layout groups it needs
        needs_env = False             # optional: True when it runs the tree in an env
        options = {"m_a": 0, "stop_actions": None}  # optional: its options and defaults
        action_options = ("stop_actions",)  # optional: the options whose values are actions
        target_metric = "freezing_rate"   # optional: what a fix should lower (see metrics)

        def detect(self, context: DetectionContext) -> Findings: ...

    class MyModifier:
        name = "mine"
        description = "what it changes"
        options = {}                  # optional

        def modify(self, tree: DecisionTree, findings: Findings,
                   context: DetectionContext) -> Mapping[str, Any] | None: ...

``detect`` must not change ``context.tree``. ``modify`` edits the tree it is given (always a
copy) through the tree's edit methods, which log every edit, so N+ comes from the edit log; it
may return JSON-ready notes for the report.

Options
-------
``options`` declares every option a plugin reads and its default. The pipeline
(:mod:`msviper_gym.fixes.pipeline`) refuses an option no plugin of the pair declares
(:class:`~msviper_gym.errors.UnknownOptionError`, with the nearest declared name), and runs each
plugin with its declared defaults filled in under the options given
(:func:`with_declared_defaults`), so ``context.options`` holds every declared key and
``context.option(name)`` gives the default a plugin declared. The fix report's ``"options"``
records the values used.

``action_options`` names the declared options whose values are actions: an action id, an
action name of the env's table (``"stop"``), or a list of them. Before the detector runs, the
pipeline checks each such value against the env's actions (else the action table in use) and
hands the plugin the ids (:func:`check_action_options`): an id out of range or an unknown name
is refused with an :class:`OptionError` naming the option, the value, the valid ids and names
and the nearest name. Options not listed there are the plugin's to check: a plugin may define
``check_options(options, actions, n_actions)``, which the pipeline calls with the options
(declared defaults filled in), the action table in use and the env's action count before any
episode runs, and which raises :class:`OptionError` for a value it cannot use
(:func:`msviper_gym.fixes.pipeline.check_plugin_options`).

This module is the data model and the checks; :mod:`msviper_gym.fixes.discovery` finds the
installed plugins, :mod:`msviper_gym.fixes.pipeline` runs them.
"""

from __future__ import annotations

import dataclasses
import inspect
from collections.abc import Iterable, Iterator, Mapping, Sequence
from dataclasses import dataclass, field
from typing import TYPE_CHECKING, Any, Literal, Protocol, runtime_checkable

import numpy as np

from msviper_gym._jsonio import to_jsonable
from msviper_gym.actions import EXPANDED_ACTIONS, ActionTable
from msviper_gym.errors import MsviperError, UnknownOptionError, short_repr, unknown_name_message
from msviper_gym.layout import FeatureLayout, MissingFeatureGroupError

if TYPE_CHECKING:  # pragma: no cover
    from msviper_gym.tree import DecisionTree

__all__ = [
    "KINDS",
    "DetectionContext",
    "Detector",
    "Finding",
    "Findings",
    "InvalidModificationError",
    "MissingEnvError",
    "Modifier",
    "OptionError",
    "PluginContractError",
    "PluginError",
    "PluginKind",
    "PluginRuntimeError",
    "PluginUnavailableError",
    "UnknownOptionError",
    "UnknownPluginError",
    "action_option_names",
    "check_action_options",
    "check_options",
    "contract_problems",
    "plugin_options",
    "with_declared_defaults",
]

PluginKind = Literal["detector", "modifier"]

#: The plugin kinds, each with the method it must have.
KINDS: tuple[str, ...] = ("detector", "modifier")

_METHOD = {"detector": "detect", "modifier": "modify"}
_ARGS = {"detector": ("context",), "modifier": ("tree", "findings", "context")}


# --------------------------------------------------------------------------- errors
class PluginError(MsviperError, RuntimeError):
    """Base class of the errors about plugins."""


class OptionError(PluginError, ValueError):
    """A plugin option of the wrong type or out of range."""


class PluginContractError(PluginError, TypeError):
    """An object that does not satisfy the :class:`Detector` / :class:`Modifier` contract."""


class UnknownPluginError(PluginError, LookupError):
    """No loaded plugin of that kind has that name."""

    def __str__(self) -> str:  # LookupError subclasses of KeyError quote; keep it readable
        return str(self.args[0]) if self.args else ""


class PluginUnavailableError(UnknownPluginError):
    """The plugin exists but is blocked, disabled, or failed to load."""


class PluginRuntimeError(PluginError, RuntimeError):
    """A plugin raised an unexpected exception, or returned something the contract forbids."""


class MissingEnvError(PluginError, ValueError):
    """A detector that runs the tree in an env got no env factory."""


class InvalidModificationError(PluginError, ValueError):
    """A modifier produced a tree that is invalid, or invalid for the env; it is refused."""


def _check_kind(kind: str) -> None:
    if kind not in KINDS:
        raise ValueError(f"kind must be one of {list(KINDS)}, got {kind!r}")


# --------------------------------------------------------------------------- findings
_jsonable = to_jsonable  # the package's one JSON sanitiser (msviper_gym._jsonio)


@dataclass(frozen=True)
class Finding:
    """One node a detector flags.

    Attributes
    ----------
    node:
        The node id in the tree the detector ran on.
    reason:
        One line a person can read ("stop action, 0 moving cells").
    evidence:
        JSON-ready details (counts, bounds, actions) for the report.
    """

    node: int
    reason: str = ""
    evidence: Mapping[str, Any] = field(default_factory=dict)

    def to_dict(self) -> dict[str, Any]:
        """JSON-ready form."""
        return {"node": int(self.node), "reason": self.reason, "evidence": _jsonable(self.evidence)}


@dataclass
class Findings:
    """What a detector found: the flagged nodes, a summary, and data for the modifier.

    Attributes
    ----------
    detector:
        The detector's name.
    items:
        One :class:`Finding` per flagged node, in the detector's order.
    summary:
        JSON-ready facts about the run (parameters used, counts, seeds ...).
    data:
        In-memory artefacts a matching modifier needs (for example the oscillation detector's
        visited states); not serialised.
    """

    detector: str
    items: list[Finding] = field(default_factory=list)
    summary: dict[str, Any] = field(default_factory=dict)
    data: dict[str, Any] = field(default_factory=dict, repr=False)

    @property
    def nodes(self) -> tuple[int, ...]:
        """The flagged node ids, in order."""
        return tuple(int(f.node) for f in self.items)

    def __len__(self) -> int:
        return len(self.items)

    def __iter__(self) -> Iterator[Finding]:
        return iter(self.items)

    def to_dict(self) -> dict[str, Any]:
        """JSON-ready form (without :attr:`data`)."""
        return {
            "detector": self.detector,
            "nodes": list(self.nodes),
            "summary": _jsonable(self.summary),
            "findings": [f.to_dict() for f in self.items],
        }


# --------------------------------------------------------------------------- context
@dataclass
class DetectionContext:
    """Everything a detector or modifier may use.

    Attributes
    ----------
    tree:
        The tree under analysis (a modifier receives its own copy as an argument).
    layout:
        The feature layout of the tree's observations, or ``None`` when unknown.
    actions:
        The action table the tree's action ids refer to.
    make_env:
        Optional env factory ``make_env(scenario, seed) -> Env`` (or an env id), for detectors
        that run the tree.
    scenario, n_episodes, seed:
        What to run: episode ``k`` is reset with ``seed + k``.
    options:
        Plugin options (see :meth:`option`). A plugin run by the pipeline finds here every
        option it declares, its default where none was given.
    """

    tree: DecisionTree
    layout: FeatureLayout | None = None
    actions: ActionTable = EXPANDED_ACTIONS
    make_env: Any = None
    scenario: str | None = None
    n_episodes: int = 10
    seed: int = 0
    options: Mapping[str, Any] = field(default_factory=dict)

    @classmethod
    def for_tree(
        cls,
        tree: DecisionTree,
        *,
        layout: FeatureLayout | None = None,
        actions: ActionTable | None = None,
        make_env: Any = None,
        scenario: str | None = None,
        n_episodes: int = 10,
        seed: int = 0,
        options: Mapping[str, Any] | None = None,
    ) -> DetectionContext:
        """A context for ``tree``: its own layout (``tree.layout``) unless one is given, and the
        expanded action table unless one is given (ids 0–5 agree with the standard table)."""
        if layout is None and tree.layout is not None:
            layout = FeatureLayout.from_list(tree.layout)
        return cls(
            tree=tree,
            layout=layout,
            actions=actions if actions is not None else EXPANDED_ACTIONS,
            make_env=make_env,
            scenario=scenario,
            n_episodes=int(n_episodes),
            seed=int(seed),
            options=dict(options or {}),
        )

    def option(self, name: str, default: Any = None) -> Any:
        """The option ``name``, or ``default`` when it is not set."""
        return self.options.get(name, default)

    def require_layout(self, groups: str | Iterable[str] = (), *, by: str) -> FeatureLayout:
        """The layout, after checking it has every group in ``groups``.

        Raises
        ------
        MissingFeatureGroupError
            The tree has no layout, or the layout lacks a group (named in the message).
        """
        wanted = [groups] if isinstance(groups, str) else list(groups)
        if self.layout is None:
            raise MissingFeatureGroupError(
                f"{by} needs a feature layout with groups {wanted}, but the tree has none "
                "(save the tree with its layout, or give the env it was distilled on)"
            )
        self.layout.require(wanted, by=by)
        return self.layout

    def require_env(self, *, by: str) -> Any:
        """The env factory (an id becomes a :class:`~msviper_gym.rollouts.GymEnvFactory`).

        Raises
        ------
        MissingEnvError
            No env factory was given.
        """
        if self.make_env is None:
            raise MissingEnvError(
                f"{by} runs the tree in an env; pass make_env (the CLI's --env ID)"
            )
        from msviper_gym.rollouts import as_env_factory

        return as_env_factory(self.make_env)


# --------------------------------------------------------------------------- contracts
@runtime_checkable
class Detector(Protocol):
    """Finds the nodes behind a behaviour (see the module docstring for optional members)."""

    name: str
    description: str

    def detect(self, context: DetectionContext) -> Findings:
        """Return the flagged nodes of ``context.tree``; must not change the tree."""
        ...


@runtime_checkable
class Modifier(Protocol):
    """Edits flagged nodes (see the module docstring for optional members)."""

    name: str
    description: str

    def modify(
        self, tree: DecisionTree, findings: Findings, context: DetectionContext
    ) -> Mapping[str, Any] | None:
        """Edit ``tree`` (a copy) in place through its edit methods; optionally return notes."""
        ...


def contract_problems(obj: Any, kind: str) -> list[str]:
    """What ``obj`` lacks to be a plugin of ``kind`` (``"detector"``/``"modifier"``); ``[]`` if
    nothing. Each entry names the member: ``"missing member 'detect'"``."""
    _check_kind(kind)
    problems: list[str] = []
    name = getattr(obj, "name", None)
    if name is None:
        problems.append("missing member 'name' (a non-empty str)")
    elif not isinstance(name, str) or not name.strip():
        problems.append(f"member 'name' must be a non-empty str, got {name!r}")
    desc = getattr(obj, "description", None)
    if desc is None:
        problems.append("missing member 'description' (a str)")
    elif not isinstance(desc, str):
        problems.append(f"member 'description' must be a str, got {type(desc).__name__}")
    method = _METHOD[kind]
    fn = getattr(obj, method, None)
    if fn is None:
        problems.append(f"missing member {method!r} (a method {method}({', '.join(_ARGS[kind])}))")
    elif not callable(fn):
        problems.append(f"member {method!r} must be callable, got {type(fn).__name__}")
    else:
        try:
            sig = inspect.signature(fn)
        except (TypeError, ValueError):  # builtins without a signature: trust them
            sig = None
        if sig is not None:
            try:
                sig.bind(*_ARGS[kind])
            except TypeError:
                problems.append(
                    f"member {method!r} must accept ({', '.join(_ARGS[kind])}), its signature "
                    f"is {method}{sig}"
                )
    if kind == "detector":
        requires = getattr(obj, "requires", ())
        if isinstance(requires, str) or not (
            isinstance(requires, (tuple, list, frozenset, set))
            and all(isinstance(g, str) for g in requires)
        ):
            problems.append(f"member 'requires' must be a tuple of group names, got {requires!r}")
        needs_env = getattr(obj, "needs_env", False)
        if not isinstance(needs_env, bool):
            problems.append(f"member 'needs_env' must be a bool, got {needs_env!r}")
        metric = getattr(obj, "target_metric", None)
        if metric is not None and not isinstance(metric, str):
            problems.append(f"member 'target_metric' must be a str or None, got {metric!r}")
    options = getattr(obj, "options", {})
    if not isinstance(options, Mapping) or not all(isinstance(k, str) for k in options):
        problems.append(f"member 'options' must be a mapping of str to defaults, got {options!r}")
        options = {}
    acts = getattr(obj, "action_options", ())
    if isinstance(acts, str) or not (
        isinstance(acts, (tuple, list, frozenset, set)) and all(isinstance(a, str) for a in acts)
    ):
        problems.append(f"member 'action_options' must be a tuple of option names, got {acts!r}")
    else:
        undeclared = [a for a in acts if a not in options]
        if undeclared:
            problems.append(
                f"member 'action_options' names options that 'options' does not declare: "
                f"{undeclared}"
            )
    return problems


# --------------------------------------------------------------------------- options
def plugin_options(*plugins: Any) -> dict[str, Any]:
    """The declared options of ``plugins`` with their defaults (earlier plugins win)."""
    out: dict[str, Any] = {}
    for p in plugins:
        for k, v in dict(getattr(p, "options", {}) or {}).items():
            out.setdefault(k, v)
    return out


def check_options(options: Mapping[str, Any], *plugins: Any) -> dict[str, Any]:
    """Return ``options`` after checking that some plugin in ``plugins`` declares each key.

    Raises
    ------
    UnknownOptionError
        Naming the option, the plugins and the options they know.
    """
    known = plugin_options(*plugins)
    for key in options:
        if key not in known:
            names = " and ".join(repr(getattr(p, "name", "?")) for p in plugins)
            raise UnknownOptionError(
                unknown_name_message("option", key, sorted(known), context=f"for {names}")
            )
    return dict(options)


def action_option_names(*plugins: Any) -> set[str]:
    """The options of ``plugins`` whose values are actions (their ``action_options``)."""
    out: set[str] = set()
    for p in plugins:
        acts = getattr(p, "action_options", ()) or ()
        if not isinstance(acts, str):
            out.update(a for a in acts if isinstance(a, str))
    return out


def check_action_options(
    options: Mapping[str, Any],
    *plugins: Any,
    n_actions: int,
    names: Sequence[str] = (),
    where: str = "the env",
) -> dict[str, Any]:
    """Return ``options`` with the value of each action option (:func:`action_option_names`)
    checked and its names replaced by ids.

    A value may be an action id in ``0 .. n_actions - 1``, one of ``names`` (the action table's
    names, id ``k`` for ``names[k]``), or a list of those; ``None`` (the plugin's default) is
    kept. ``where`` names the actions' owner in messages (``"MSViper/Indoor-v0"``).

    Raises
    ------
    OptionError
        Naming the option, the value, the valid ids and names, and the nearest name.
    """
    names = list(names)[:n_actions]
    ids = f"{where} has {n_actions} action{'' if n_actions == 1 else 's'}: ids 0..{n_actions - 1}"
    known = ids + (f", names {_listing_short(names)}" if names else " (no names)")
    out = dict(options)
    for key in sorted(action_option_names(*plugins) & set(options)):
        value = options[key]
        if value is None:
            continue
        many = isinstance(value, (list, tuple))
        items = list(value) if many else [value]
        resolved = [_action_id(key, item, n_actions, names, known, ids) for item in items]
        out[key] = resolved if many else resolved[0]
    return out


def _listing_short(names: Sequence[str], limit: int = 20) -> str:
    shown = ", ".join(repr(n) for n in names[:limit])
    return shown + (f", ... ({len(names) - limit} more)" if len(names) > limit else "")


def _action_id(
    key: str, item: Any, n_actions: int, names: Sequence[str], known: str, ids: str
) -> int:
    if isinstance(item, str):
        if item in names:
            return names.index(item)
        if not names:
            raise OptionError(
                f"option {key!r}: action {short_repr(item)} is a name, but {known}; "
                "give an action id"
            )
        raise OptionError(
            unknown_name_message(
                "action", item, names, context=f"in option {key!r} ({ids} or these names)"
            )
        )
    if isinstance(item, bool) or not isinstance(item, (int, np.integer)):
        raise OptionError(
            f"option {key!r}: expected an action id or name, got {short_repr(item)} "
            f"({type(item).__name__}); {known}"
        )
    if not 0 <= int(item) < n_actions:
        raise OptionError(f"option {key!r}: action {int(item)} is out of range; {known}")
    return int(item)


def with_declared_defaults(context: DetectionContext, plugin: Any) -> DetectionContext:
    """``context`` with ``plugin``'s declared option defaults under the options already set.

    Returns ``context`` itself when nothing is missing, else a copy (same tree, layout, env)
    whose ``options`` hold every key ``plugin`` declares.
    """
    declared = plugin_options(plugin)
    missing = {k: v for k, v in declared.items() if k not in context.options}
    if not missing:
        return context
    return dataclasses.replace(context, options={**missing, **dict(context.options)})
