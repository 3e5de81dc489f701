"""Detector and modifier plugins: the contracts, and their discovery from entry points.

A *detector* finds the nodes of a tree behind a bad behaviour (freezing, oscillation,
vibration ...); a *modifier* edits those nodes without retraining. Both are plain objects that
satisfy a :class:`typing.Protocol` (duck typing, as stable-baselines3 does with ``predict``):

.. code-block:: python

    class MyDetector:
        name = "mine"
        description = "leaves that do something bad"
        requires = ("grid",)          # optional: feature-layout groups it needs
        needs_env = False             # optional: True when it runs the tree in an env
        options = {"m_a": 0}          # optional: its options and their defaults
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

Discovery
---------
Plugins are registered as entry points in the groups ``msviper_gym.detectors`` and
``msviper_gym.modifiers``; the entry-point name is the plugin's name and the value a class
(instantiated without arguments) or an instance. The built-ins are registered the same way in
msviper-gym's own ``pyproject.toml``, so discovery is always exercised::

    [project.entry-points."msviper_gym.detectors"]
    speedguard = "msviper_speedguard:SpeedGuardDetector"

A plugin that fails to import, cannot be instantiated, or breaks the contract is reported (a
:class:`PluginLoadWarning` and status ``failed: <reason>`` in :func:`list_plugins` / ``msviper
plugins list``) with its name, distribution and the reason, and skipped. Like pytest:

* ``MSVIPER_GYM_DISABLE_PLUGIN_AUTOLOAD=1`` stops loading third-party plugins (status
  ``disabled``); the built-ins of the ``msviper-gym`` distribution still load, so the commands
  keep working. Register a plugin explicitly with :meth:`PluginRegistry.register`.
* ``MSVIPER_GYM_BLOCK_PLUGINS=a,b`` (or ``block=`` of :func:`discover`) skips the named plugins
  (status ``blocked``); ``detector:a`` or ``modifier:a`` blocks only one kind.
"""

from __future__ import annotations

import importlib.metadata as importlib_metadata
import inspect
import json
import math
import os
import warnings
from collections.abc import Iterable, Iterator, Mapping
from dataclasses import dataclass, field
from typing import TYPE_CHECKING, Any, Literal, Protocol, runtime_checkable

from msviper_gym.actions import EXPANDED_ACTIONS, ActionTable
from msviper_gym.errors import MsviperError, did_you_mean
from msviper_gym.layout import FeatureLayout, MissingFeatureGroupError

if TYPE_CHECKING:  # pragma: no cover
    from msviper_gym.tree import DecisionTree

__all__ = [
    "BUILTIN_DISTRIBUTION",
    "ENV_BLOCK",
    "ENV_DISABLE_AUTOLOAD",
    "GROUPS",
    "DetectionContext",
    "Detector",
    "Finding",
    "Findings",
    "MissingEnvError",
    "Modifier",
    "PluginContractError",
    "PluginError",
    "PluginInfo",
    "PluginLoadWarning",
    "PluginRegistry",
    "PluginRuntimeError",
    "PluginUnavailableError",
    "UnknownOptionError",
    "UnknownPluginError",
    "contract_problems",
    "discover",
    "get_detector",
    "get_modifier",
    "list_plugins",
    "plugin_registry",
    "reload_plugins",
]

PluginKind = Literal["detector", "modifier"]

#: Entry-point group of each plugin kind.
GROUPS: dict[str, str] = {
    "detector": "msviper_gym.detectors",
    "modifier": "msviper_gym.modifiers",
}
#: Set to ``1`` (or ``true``/``yes``) to stop loading third-party plugins.
ENV_DISABLE_AUTOLOAD = "MSVIPER_GYM_DISABLE_PLUGIN_AUTOLOAD"
#: Comma-separated plugin names to skip (``name``, ``detector:name`` or ``modifier:name``).
ENV_BLOCK = "MSVIPER_GYM_BLOCK_PLUGINS"
#: The distribution whose plugins are the built-ins (loaded even with autoload disabled).
BUILTIN_DISTRIBUTION = "msviper-gym"

_METHOD = {"detector": "detect", "modifier": "modify"}
_ARGS = {"detector": ("context",), "modifier": ("tree", "findings", "context")}


# --------------------------------------------------------------------------- errors
class PluginError(MsviperError, RuntimeError):
    """Base class of the errors about plugins."""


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


class UnknownOptionError(PluginError, KeyError):
    """An option that neither the detector nor the modifier declares."""

    def __str__(self) -> str:
        return str(self.args[0]) if self.args else ""


class PluginLoadWarning(UserWarning):
    """A discovered plugin could not be loaded and is skipped."""


# --------------------------------------------------------------------------- findings
def _jsonable(value: Any) -> Any:
    """``value`` with numpy scalars/arrays and tuples turned into plain JSON types."""
    if isinstance(value, Mapping):
        return {str(k): _jsonable(v) for k, v in value.items()}
    if isinstance(value, (list, tuple, set, frozenset)):
        items = sorted(value) if isinstance(value, (set, frozenset)) else value
        return [_jsonable(v) for v in items]
    if hasattr(value, "tolist") and callable(value.tolist):  # numpy arrays and scalars
        return _jsonable(value.tolist())
    if isinstance(value, float) and not math.isfinite(value):
        return None
    if value is None or isinstance(value, (bool, int, float, str)):
        return value
    return repr(value)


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
        Plugin options (see :meth:`option`).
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
    if kind not in GROUPS:
        raise ValueError(f"kind must be one of {list(GROUPS)}, got {kind!r}")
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
    return problems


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
                f"unknown option {key!r} for {names}; known options: {sorted(known)}."
                + did_you_mean(key, known)
            )
    return dict(options)


# --------------------------------------------------------------------------- registry
@dataclass(frozen=True)
class PluginInfo:
    """One discovered (or explicitly registered) plugin and what became of it.

    ``status`` is ``"loaded"``, ``"failed"`` (``reason`` says why), ``"blocked"`` or
    ``"disabled"``. ``plugin`` is the loaded object (``None`` unless loaded).
    """

    name: str
    kind: str
    distribution: str | None
    version: str | None
    value: str
    status: str
    reason: str | None = None
    plugin: Any = field(default=None, compare=False, repr=False)

    @property
    def loaded(self) -> bool:
        """Whether the plugin is usable."""
        return self.status == "loaded"

    @property
    def status_text(self) -> str:
        """``loaded``, ``failed: <reason>``, ``blocked`` or ``disabled``."""
        return f"{self.status}: {self.reason}" if self.status == "failed" else self.status

    @property
    def builtin(self) -> bool:
        """Whether it comes with msviper-gym itself."""
        return self.distribution == BUILTIN_DISTRIBUTION

    def to_dict(self) -> dict[str, Any]:
        """JSON-ready form (without the object)."""
        return {
            "name": self.name,
            "kind": self.kind,
            "distribution": self.distribution,
            "version": self.version,
            "value": self.value,
            "status": self.status,
            "reason": self.reason,
        }


def _truthy(text: str | None) -> bool:
    return (text or "").strip().lower() in {"1", "true", "yes", "on"}


def _block_list(block: Iterable[str] | str | None) -> set[str]:
    items: list[str] = []
    if block is not None:
        items.extend(block.split(",") if isinstance(block, str) else block)
    items.extend((os.environ.get(ENV_BLOCK) or "").split(","))
    return {b.strip() for b in items if b and b.strip()}


def _is_blocked(kind: str, name: str, blocked: set[str]) -> bool:
    return name in blocked or f"{kind}:{name}" in blocked


def _dist_of(ep: importlib_metadata.EntryPoint) -> tuple[str | None, str | None]:
    dist = getattr(ep, "dist", None)
    if dist is None:
        return None, None
    try:
        name = dist.metadata["Name"]
    except (KeyError, TypeError):
        name = getattr(dist, "name", None)
    return (str(name) if name else None), (str(dist.version) if dist.version else None)


def _instantiate(obj: Any) -> Any:
    return obj() if isinstance(obj, type) else obj


def _describe_exc(exc: BaseException) -> str:
    text = str(exc).strip().splitlines()[0] if str(exc).strip() else ""
    return f"{type(exc).__name__}: {text}" if text else type(exc).__name__


class PluginRegistry:
    """The detectors and modifiers available, by name, with a record of every plugin found.

    Build one with :func:`discover` (or :meth:`discover`); :func:`plugin_registry` keeps the
    process-wide one.
    """

    def __init__(self) -> None:
        self._infos: dict[tuple[str, str], PluginInfo] = {}
        self._skipped: list[PluginInfo] = []

    # ------------------------------------------------------------------ building
    @classmethod
    def discover(
        cls,
        *,
        block: Iterable[str] | str | None = None,
        autoload: bool | None = None,
        warn: bool = True,
    ) -> PluginRegistry:
        """Load the plugins of both entry-point groups (see the module docstring).

        Parameters
        ----------
        block:
            Plugin names to skip, added to ``MSVIPER_GYM_BLOCK_PLUGINS``.
        autoload:
            ``False`` loads only the built-ins; default: on unless
            ``MSVIPER_GYM_DISABLE_PLUGIN_AUTOLOAD`` is set.
        warn:
            Emit a :class:`PluginLoadWarning` for each plugin that fails to load.
        """
        reg = cls()
        if autoload is None:
            autoload = not _truthy(os.environ.get(ENV_DISABLE_AUTOLOAD))
        blocked = _block_list(block)
        for kind, group in GROUPS.items():
            eps = importlib_metadata.entry_points(group=group)
            seen: set[tuple[str | None, str, str]] = set()
            # built-ins first, so a third-party plugin cannot shadow one of them
            ordered = sorted(
                eps, key=lambda e: (_dist_of(e)[0] != BUILTIN_DISTRIBUTION, _dist_of(e)[0] or "")
            )
            for ep in ordered:
                dist, version = _dist_of(ep)
                key = (dist, ep.name, ep.value)
                if key in seen:  # the same distribution found twice on sys.path
                    continue
                seen.add(key)
                info = reg._load_entry_point(kind, ep, dist, version, blocked, autoload)
                if info.status == "failed" and warn:
                    warnings.warn(
                        f"msviper-gym {kind} plugin {info.name!r} from distribution "
                        f"{info.distribution or '?'} ({info.value}) was skipped: {info.reason}",
                        PluginLoadWarning,
                        stacklevel=3,
                    )
        return reg

    def _load_entry_point(
        self,
        kind: str,
        ep: importlib_metadata.EntryPoint,
        dist: str | None,
        version: str | None,
        blocked: set[str],
        autoload: bool,
    ) -> PluginInfo:
        def record(status: str, reason: str | None = None, plugin: Any = None) -> PluginInfo:
            info = PluginInfo(ep.name, kind, dist, version, ep.value, status, reason, plugin)
            if status == "loaded":
                self._infos[(kind, ep.name)] = info
            else:
                self._skipped.append(info)
            return info

        if _is_blocked(kind, ep.name, blocked):
            return record("blocked")
        if not autoload and dist != BUILTIN_DISTRIBUTION:
            return record("disabled")
        existing = self._infos.get((kind, ep.name))
        if existing is not None:
            return record(
                "failed",
                f"name {ep.name!r} is already provided by {existing.distribution or '?'} "
                f"({existing.value})",
            )
        try:
            obj = ep.load()
        except Exception as exc:
            return record("failed", f"import failed: {_describe_exc(exc)}")
        try:
            plugin = _instantiate(obj)
        except Exception as exc:
            return record("failed", f"instantiating {ep.value} failed: {_describe_exc(exc)}")
        problems = contract_problems(plugin, kind)
        if not problems and plugin.name != ep.name:
            problems.append(
                f"entry point name {ep.name!r} differs from the plugin's name {plugin.name!r}"
            )
        if problems:
            return record("failed", f"breaks the {kind} contract: " + "; ".join(problems))
        return record("loaded", plugin=plugin)

    def register(
        self,
        plugin: Any,
        *,
        kind: str | None = None,
        distribution: str | None = None,
        replace: bool = False,
    ) -> PluginInfo:
        """Register ``plugin`` (a class or an instance) explicitly, under its ``name``.

        ``kind`` defaults to what the object is (it has ``detect`` or ``modify``). An object with
        both may be registered once per kind.

        Raises
        ------
        PluginContractError
            The object breaks the contract (the message names the missing member).
        PluginError
            The name is taken and ``replace`` is false.
        """
        obj = _instantiate(plugin)
        if kind is None:
            has = [k for k, m in _METHOD.items() if callable(getattr(obj, m, None))]
            if len(has) != 1:
                raise PluginContractError(
                    f"cannot tell whether {obj!r} is a detector or a modifier (it has "
                    f"{'both' if has else 'neither'} of detect/modify); pass kind="
                )
            kind = has[0]
        problems = contract_problems(obj, kind)
        if problems:
            raise PluginContractError(
                f"{kind} plugin {getattr(obj, 'name', obj)!r} from distribution "
                f"{distribution or '?'} breaks the contract: " + "; ".join(problems)
            )
        if (kind, obj.name) in self._infos and not replace:
            raise PluginError(f"a {kind} named {obj.name!r} is already registered")
        value = f"{type(obj).__module__}:{type(obj).__qualname__}"
        info = PluginInfo(obj.name, kind, distribution, None, value, "loaded", None, obj)
        self._infos[(kind, obj.name)] = info
        return info

    # ------------------------------------------------------------------ queries
    def infos(self, kind: str | None = None) -> list[PluginInfo]:
        """Every plugin found (loaded first, then skipped ones), optionally of one kind."""
        out = [*self._infos.values(), *self._skipped]
        return [i for i in out if kind is None or i.kind == kind]

    def names(self, kind: str) -> list[str]:
        """The names of the loaded plugins of ``kind``, sorted."""
        return sorted(name for k, name in self._infos if k == kind)

    def get(self, kind: str, name: str) -> Any:
        """The loaded plugin of ``kind`` called ``name``.

        Raises
        ------
        PluginUnavailableError
            It was found but is blocked, disabled or failed (the message says which and why).
        UnknownPluginError
            No plugin of that name; the message lists the known ones.
        """
        if kind not in GROUPS:
            raise ValueError(f"kind must be one of {list(GROUPS)}, got {kind!r}")
        info = self._infos.get((kind, name))
        if info is not None:
            return info.plugin
        for skipped in self._skipped:
            if skipped.kind == kind and skipped.name == name:
                how = {
                    "blocked": f"blocked ({ENV_BLOCK} or block=)",
                    "disabled": f"disabled ({ENV_DISABLE_AUTOLOAD} is set)",
                }.get(skipped.status, skipped.status_text)
                raise PluginUnavailableError(
                    f"{kind} {name!r} from distribution {skipped.distribution or '?'} is {how}"
                )
        known = self.names(kind)
        raise UnknownPluginError(
            f"unknown {kind} {name!r}; known {kind}s: {known}." + did_you_mean(name, known)
        )

    def get_detector(self, name: str) -> Detector:
        """The loaded detector called ``name`` (see :meth:`get`)."""
        return self.get("detector", name)  # type: ignore[no-any-return]

    def get_modifier(self, name: str) -> Modifier:
        """The loaded modifier called ``name`` (see :meth:`get`)."""
        return self.get("modifier", name)  # type: ignore[no-any-return]

    def info(self, kind: str, name: str) -> PluginInfo | None:
        """The record of the plugin ``name`` of ``kind`` (loaded or not), ``None`` if absent."""
        if (kind, name) in self._infos:
            return self._infos[(kind, name)]
        return next((i for i in self._skipped if i.kind == kind and i.name == name), None)

    def to_json(self) -> str:
        """The plugin list as JSON text."""
        return json.dumps([i.to_dict() for i in self.infos()], indent=2)


def discover(
    *, block: Iterable[str] | str | None = None, autoload: bool | None = None, warn: bool = True
) -> PluginRegistry:
    """A fresh :class:`PluginRegistry` from the installed entry points (see there)."""
    return PluginRegistry.discover(block=block, autoload=autoload, warn=warn)


_DEFAULT: PluginRegistry | None = None


def plugin_registry(*, refresh: bool = False) -> PluginRegistry:
    """The process-wide registry, discovered on first use (``refresh=True`` rediscovers)."""
    global _DEFAULT
    if _DEFAULT is None or refresh:
        _DEFAULT = PluginRegistry.discover()
    return _DEFAULT


def reload_plugins() -> PluginRegistry:
    """Rediscover the plugins (after installing one, or changing the env variables)."""
    return plugin_registry(refresh=True)


def _registry_for(block: Iterable[str] | str | None) -> PluginRegistry:
    return plugin_registry() if block is None else discover(block=block)


def get_detector(name: str, *, block: Iterable[str] | str | None = None) -> Detector:
    """The detector called ``name``; ``block`` rediscovers with those names skipped."""
    return _registry_for(block).get_detector(name)


def get_modifier(name: str, *, block: Iterable[str] | str | None = None) -> Modifier:
    """The modifier called ``name``; ``block`` rediscovers with those names skipped."""
    return _registry_for(block).get_modifier(name)


def list_plugins(*, block: Iterable[str] | str | None = None) -> list[PluginInfo]:
    """Every plugin found, with its status (see :class:`PluginInfo`)."""
    return _registry_for(block).infos()

