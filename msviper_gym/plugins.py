"""The plugin API under the import path plugin authors use: a re-export, nothing more.

Plugins written against ``msviper_gym.plugins`` keep working unchanged: every name this module
has always offered is re-exported from where the plugin system now lives, in
:mod:`msviper_gym.fixes`:

* :mod:`msviper_gym.fixes.contract` -- :class:`Finding`, :class:`Findings`,
  :class:`DetectionContext`, the :class:`Detector` / :class:`Modifier` protocols,
  :func:`contract_problems`, :func:`plugin_options`, :func:`check_options` and the errors;
* :mod:`msviper_gym.fixes.discovery` -- the entry-point groups (:data:`GROUPS`), the env
  variables (:data:`ENV_DISABLE_AUTOLOAD` and the values that count, :data:`ENV_BLOCK`),
  :class:`PluginRegistry`, :func:`discover`, :func:`plugin_registry`, :func:`get_detector`,
  :func:`get_modifier`, :func:`list_plugins`, :class:`PluginLoadWarning`.

Read those modules for the contract and for how discovery works (which values of
``MSVIPER_GYM_DISABLE_PLUGIN_AUTOLOAD`` count, how a name clash is settled). The process-wide
registry lives in :mod:`msviper_gym.fixes.discovery`; rediscover with :func:`reload_plugins`.
"""

from __future__ import annotations

from msviper_gym.fixes.contract import (
    KINDS,
    DetectionContext,
    Detector,
    Finding,
    Findings,
    InvalidModificationError,
    MissingEnvError,
    Modifier,
    PluginContractError,
    PluginError,
    PluginKind,
    PluginRuntimeError,
    PluginUnavailableError,
    UnknownOptionError,
    UnknownPluginError,
    check_options,
    contract_problems,
    plugin_options,
    with_declared_defaults,
)
from msviper_gym.fixes.discovery import (
    AUTOLOAD_OFF_VALUES,
    AUTOLOAD_ON_VALUES,
    BUILTIN_DISTRIBUTION,
    ENV_BLOCK,
    ENV_DISABLE_AUTOLOAD,
    GROUPS,
    PluginInfo,
    PluginLoadWarning,
    PluginRegistry,
    autoload_disabled,
    discover,
    get_detector,
    get_modifier,
    list_plugins,
    plugin_registry,
    reload_plugins,
)

__all__ = [
    "AUTOLOAD_OFF_VALUES",
    "AUTOLOAD_ON_VALUES",
    "BUILTIN_DISTRIBUTION",
    "ENV_BLOCK",
    "ENV_DISABLE_AUTOLOAD",
    "GROUPS",
    "KINDS",
    "DetectionContext",
    "Detector",
    "Finding",
    "Findings",
    "InvalidModificationError",
    "MissingEnvError",
    "Modifier",
    "PluginContractError",
    "PluginError",
    "PluginInfo",
    "PluginKind",
    "PluginLoadWarning",
    "PluginRegistry",
    "PluginRuntimeError",
    "PluginUnavailableError",
    "UnknownOptionError",
    "UnknownPluginError",
    "autoload_disabled",
    "check_options",
    "contract_problems",
    "discover",
    "get_detector",
    "get_modifier",
    "list_plugins",
    "plugin_options",
    "plugin_registry",
    "reload_plugins",
    "with_declared_defaults",
]
