"""Finding the installed detector and modifier plugins: entry points, env variables, block list.

Plugins are registered as entry points in the groups ``msviper_gym.detectors`` and
``msviper_gym.modifiers``; the entry-point name is the plugin's name and the value a class
(instantiated without arguments) or an instance. The built-ins are registered the same way in
msviper-gym's own ``pyproject.toml``, so discovery is always exercised::

    [project.entry-points."msviper_gym.detectors"]
    speedguard = "msviper_speedguard:SpeedGuardDetector"

A plugin that fails to import, cannot be instantiated, or breaks the contract
(:mod:`msviper_gym.fixes.contract`) is reported and skipped: a :class:`PluginLoadWarning`
(printed as one line, ``PluginLoadWarning: msviper-gym detector plugin 'x' from distribution d
(module:Class) was skipped: <reason>``) and status ``failed: <reason>`` in :func:`list_plugins` /
``msviper plugins list``. A third-party plugin cannot take the name of a built-in of the same
kind: the built-in is kept and the other is reported as failed.

Like pytest:

* ``MSVIPER_GYM_DISABLE_PLUGIN_AUTOLOAD`` stops loading third-party plugins (status
  ``disabled``) when set to ``1``, ``true``, ``yes`` or ``on`` (any case, surrounding spaces
  ignored). ``0``, ``false``, ``no``, ``off`` or an empty value leave loading on; any other value
  leaves it on too, with a :class:`PluginLoadWarning` naming the values that count. The
  built-ins of the ``msviper-gym`` distribution always load, so the commands keep working.
  Register a plugin explicitly with :meth:`PluginRegistry.register`.
* ``MSVIPER_GYM_BLOCK_PLUGINS=a,b`` (or ``block=`` of :func:`discover`) skips the named plugins
  (status ``blocked``); ``detector:a`` or ``modifier:a`` blocks only one kind.
"""

from __future__ import annotations

import functools
import importlib.metadata as importlib_metadata
import json
import os
import re
import warnings
from collections.abc import Iterable
from dataclasses import dataclass, field
from typing import Any

from msviper_gym.errors import unknown_name_message
from msviper_gym.fixes.contract import (
    Detector,
    Modifier,
    PluginContractError,
    PluginError,
    PluginUnavailableError,
    UnknownPluginError,
    _check_kind,
    contract_problems,
)

__all__ = [
    "AUTOLOAD_OFF_VALUES",
    "AUTOLOAD_ON_VALUES",
    "BUILTIN_DISTRIBUTION",
    "ENV_BLOCK",
    "ENV_DISABLE_AUTOLOAD",
    "GROUPS",
    "PluginInfo",
    "PluginLoadWarning",
    "PluginRegistry",
    "autoload_disabled",
    "builtin_entry_points",
    "discover",
    "get_detector",
    "get_modifier",
    "list_plugins",
    "plugin_distribution",
    "plugin_label",
    "plugin_registry",
    "reload_plugins",
]

#: Entry-point group of each plugin kind.
GROUPS: dict[str, str] = {
    "detector": "msviper_gym.detectors",
    "modifier": "msviper_gym.modifiers",
}
#: Set to ``1``, ``true``, ``yes`` or ``on`` (any case) to stop loading third-party plugins.
ENV_DISABLE_AUTOLOAD = "MSVIPER_GYM_DISABLE_PLUGIN_AUTOLOAD"
#: Comma-separated plugin names to skip (``name``, ``detector:name`` or ``modifier:name``).
ENV_BLOCK = "MSVIPER_GYM_BLOCK_PLUGINS"
#: The distribution whose plugins are the built-ins (loaded even with autoload disabled).
BUILTIN_DISTRIBUTION = "msviper-gym"
#: Values of :data:`ENV_DISABLE_AUTOLOAD` that turn third-party autoloading off (any case).
AUTOLOAD_OFF_VALUES = ("1", "true", "yes", "on")
#: Values that leave autoloading on, as an unset variable does (any case).
AUTOLOAD_ON_VALUES = ("", "0", "false", "no", "off")

_METHOD = {"detector": "detect", "modifier": "modify"}


# --------------------------------------------------------------------------- warnings
class PluginLoadWarning(UserWarning):
    """A discovered plugin could not be loaded and is skipped (or the env variables that steer
    loading hold a value that does not count). Shown as one line: the category and the
    message, without the file, line number and source line Python shows for other warnings."""


def _one_line(text: str) -> str:
    return re.sub(r"\s*[\r\n]+\s*", " ", text).strip()


def _formatwarning_one_line(base: Any) -> Any:
    """``warnings.formatwarning`` that prints a :class:`PluginLoadWarning` as one line and
    every other warning as ``base`` does."""

    def formatwarning(
        message: Warning | str, category: type[Warning], filename: str, lineno: int,
        line: str | None = None,
    ) -> str:
        if isinstance(category, type) and issubclass(category, PluginLoadWarning):
            return f"{category.__name__}: {_one_line(str(message))}\n"
        return str(base(message, category, filename, lineno, line))

    formatwarning._msviper_one_line = True  # type: ignore[attr-defined]
    formatwarning.__wrapped__ = base  # type: ignore[attr-defined]
    return formatwarning


# Installed once, when discovery is first imported; it changes the display of this package's own
# warning category only, so other warnings (and warning filters, and pytest's capture) are as
# they were. The file and line of a plugin-load warning would point into this module, which says
# nothing to the user; the message names the plugin, its distribution and entry point instead.
if not getattr(warnings.formatwarning, "_msviper_one_line", False):
    warnings.formatwarning = _formatwarning_one_line(warnings.formatwarning)


def _warn(message: str, stacklevel: int) -> None:
    """A one-line :class:`PluginLoadWarning`; ``stacklevel`` counts from the caller of this."""
    warnings.warn(_one_line(message), PluginLoadWarning, stacklevel=stacklevel + 1)


# --------------------------------------------------------------------------- env variables
def autoload_disabled(value: str | None) -> bool | None:
    """What a value of :data:`ENV_DISABLE_AUTOLOAD` means: ``True`` (third-party loading off)
    for ``1``/``true``/``yes``/``on``, ``False`` for ``0``/``false``/``no``/``off``/empty or
    ``None`` (unset), ``None`` for anything else (which leaves loading on). Case and
    surrounding spaces do not matter.

    >>> [autoload_disabled(v) for v in ("1", " TRUE ", "On", "0", "no", "", None, "maybe")]
    [True, True, True, False, False, False, False, None]
    """
    text = (value or "").strip().lower()
    if text in AUTOLOAD_OFF_VALUES:
        return True
    if text in AUTOLOAD_ON_VALUES:
        return False
    return None


def _autoload_from_env(warn: bool) -> bool:
    raw = os.environ.get(ENV_DISABLE_AUTOLOAD)
    disabled = autoload_disabled(raw)
    if disabled is None:
        if warn:
            _warn(
                f"{ENV_DISABLE_AUTOLOAD}={raw!r} is not a value that counts; third-party plugins "
                f"stay loaded (disable with one of {list(AUTOLOAD_OFF_VALUES)}, keep on with one "
                f"of {[v for v in AUTOLOAD_ON_VALUES if v]} or an empty value)",
                stacklevel=4,  # _autoload_from_env <- PluginRegistry.discover <- discover
            )
        return True
    return not disabled


def _block_list(block: Iterable[str] | str | None) -> set[str]:
    items: list[str] = []
    if block is not None:
        items.extend(block.split(",") if isinstance(block, str) else block)
    items.extend((os.environ.get(ENV_BLOCK) or "").split(","))
    return {b.strip() for b in items if b and b.strip()}


def _is_blocked(kind: str, name: str, blocked: set[str]) -> bool:
    return name in blocked or f"{kind}:{name}" in blocked


# --------------------------------------------------------------------------- distributions
def _dist_of(ep: importlib_metadata.EntryPoint) -> tuple[str | None, str | None]:
    dist = getattr(ep, "dist", None)
    if dist is None:
        return None, None
    try:
        name = dist.metadata["Name"]
    except (KeyError, TypeError):
        name = getattr(dist, "name", None)
    return (str(name) if name else None), (str(dist.version) if dist.version else None)


def builtin_entry_points(kind: str) -> dict[str, str]:
    """``{name: "module:Class"}`` of the built-in plugins of ``kind`` (from msviper-gym's own
    entry points; nothing is imported)."""
    _check_kind(kind)
    return {
        ep.name: ep.value
        for ep in importlib_metadata.entry_points(group=GROUPS[kind])
        if _dist_of(ep)[0] == BUILTIN_DISTRIBUTION
    }


@functools.lru_cache(maxsize=1)
def _packages() -> dict[str, list[str]]:
    try:
        return dict(importlib_metadata.packages_distributions())
    except Exception:  # pragma: no cover - broken metadata on the path
        return {}


def _value_of(plugin: Any) -> str:
    cls = plugin if isinstance(plugin, type) else type(plugin)
    return f"{cls.__module__}:{cls.__qualname__}"


def plugin_distribution(plugin: Any) -> str | None:
    """The distribution ``plugin`` (an object or a class) comes from, ``None`` when it is not
    part of an installed one (defined in a script or a test, say).

    Looked up in the process-wide registry (what discovery recorded, or ``distribution=`` of
    :meth:`PluginRegistry.register`), then in the entry points naming its class, then by the
    distribution that installs its top-level package.
    """
    cls = plugin if isinstance(plugin, type) else type(plugin)
    if _DEFAULT is not None:
        for info in _DEFAULT.infos():
            if info.distribution and (info.plugin is plugin or type(info.plugin) is cls):
                return info.distribution
    value = _value_of(plugin)
    for group in GROUPS.values():
        for ep in importlib_metadata.entry_points(group=group):
            if ep.value.strip() == value:
                dist = _dist_of(ep)[0]
                if dist:
                    return dist
    dists = _packages().get(cls.__module__.split(".")[0])
    return dists[0] if dists else None


def plugin_label(plugin: Any, kind: str) -> str:
    """How messages name a plugin: ``detector 'speedguard' from distribution
    msviper-gym-speedguard``, the same way load failures do; a plugin outside any installed
    distribution is named by its module."""
    name = getattr(plugin, "name", None)
    shown = repr(name) if isinstance(name, str) else type(plugin).__name__
    dist = plugin_distribution(plugin)
    if dist:
        return f"{kind} {shown} from distribution {dist}"
    cls = plugin if isinstance(plugin, type) else type(plugin)
    return f"{kind} {shown} (module {cls.__module__}, not from an installed distribution)"


def _instantiate(obj: Any) -> Any:
    return obj() if isinstance(obj, type) else obj


def _describe_exc(exc: BaseException) -> str:
    text = str(exc).strip().splitlines()[0] if str(exc).strip() else ""
    return f"{type(exc).__name__}: {text}" if text else type(exc).__name__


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
            ``MSVIPER_GYM_DISABLE_PLUGIN_AUTOLOAD`` is ``1``/``true``/``yes``/``on``.
        warn:
            Emit a :class:`PluginLoadWarning` for each plugin that fails to load.
        """
        reg = cls()
        if autoload is None:
            autoload = _autoload_from_env(warn)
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
                    _warn(
                        f"msviper-gym {kind} plugin {info.name!r} from distribution "
                        f"{info.distribution or '?'} ({info.value}) was skipped: {info.reason}",
                        stacklevel=3,  # PluginRegistry.discover <- discover <- its caller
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
        info = PluginInfo(obj.name, kind, distribution, None, _value_of(obj), "loaded", None, obj)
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
        _check_kind(kind)
        info = self._infos.get((kind, name))
        if info is not None:
            return info.plugin
        for skipped in self._skipped:
            if skipped.kind == kind and skipped.name == name:
                how = {
                    "blocked": f"is blocked ({ENV_BLOCK} or block=)",
                    "disabled": f"is disabled (third-party autoloading is off: "
                                f"{ENV_DISABLE_AUTOLOAD} or autoload=False)",
                    "failed": f"failed to load: {skipped.reason}",
                }.get(skipped.status, f"is {skipped.status_text}")
                raise PluginUnavailableError(
                    f"{kind} {name!r} from distribution {skipped.distribution or '?'} {how}"
                )
        known = self.names(kind)
        raise UnknownPluginError(unknown_name_message(kind, name, known))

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
