"""Behaviour fixes: detect the nodes behind a bad behaviour, edit them, measure what it bought.

This package owns the plugin system, one module per job:

======================= =====================================================================
module                  what it holds
======================= =====================================================================
:mod:`.contract`        the data model (:class:`Finding`, :class:`Findings`,
                        :class:`DetectionContext`), the :class:`Detector` / :class:`Modifier`
                        protocols, the contract and option checks, the errors
:mod:`.discovery`       entry points, ``MSVIPER_GYM_DISABLE_PLUGIN_AUTOLOAD`` /
                        ``MSVIPER_GYM_BLOCK_PLUGINS``, the registry, load warnings
:mod:`.pipeline`        :func:`run_detector`, :func:`apply_modifier`, :func:`detect_tree`,
                        :func:`fix_tree`
:mod:`.report`          :class:`FixReport`, the JSON / Markdown report of a fix
:mod:`.testing`         ``check_detector`` / ``check_modifier`` and the synthetic tree, layout
                        and env they run plugins on
======================= =====================================================================

Plugin authors may keep importing from :mod:`msviper_gym.plugins` and
:mod:`msviper_gym.testing`, which re-export these names.

The built-in behaviours, one module each with a detector and a modifier (registered as plugins
through msviper-gym's own entry points):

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

and :func:`fix_tree` does all of it plus the before/after evaluation on held-out seeds.
"""

from __future__ import annotations

from msviper_gym.fixes.contract import (
    DetectionContext,
    Detector,
    Finding,
    Findings,
    InvalidModificationError,
    MissingEnvError,
    Modifier,
    OptionError,
    PluginContractError,
    PluginError,
    PluginRuntimeError,
    PluginUnavailableError,
    UnknownOptionError,
    UnknownPluginError,
    check_action_options,
    check_options,
    contract_problems,
)
from msviper_gym.fixes.discovery import (
    PluginInfo,
    PluginLoadWarning,
    PluginRegistry,
    discover,
    get_detector,
    get_modifier,
    list_plugins,
    plugin_registry,
    reload_plugins,
)
from msviper_gym.fixes.freezing import FreezingDetector, FreezingModifier
from msviper_gym.fixes.oscillation import OscillationDetector, OscillationModifier
from msviper_gym.fixes.pipeline import (
    Modification,
    SeedOverlapError,
    apply_modifier,
    detect_tree,
    fix_tree,
    run_detector,
)
from msviper_gym.fixes.report import REPORTED_METRICS, FixReport
from msviper_gym.fixes.vibration import (
    VibrationSpaceDetector,
    VibrationSpaceModifier,
    VibrationThresholdDetector,
    VibrationThresholdModifier,
)

__all__ = [
    "REPORTED_METRICS",
    "DetectionContext",
    "Detector",
    "Finding",
    "Findings",
    "FixReport",
    "FreezingDetector",
    "FreezingModifier",
    "InvalidModificationError",
    "MissingEnvError",
    "Modification",
    "Modifier",
    "OptionError",
    "OscillationDetector",
    "OscillationModifier",
    "PluginContractError",
    "PluginError",
    "PluginInfo",
    "PluginLoadWarning",
    "PluginRegistry",
    "PluginRuntimeError",
    "PluginUnavailableError",
    "SeedOverlapError",
    "UnknownOptionError",
    "UnknownPluginError",
    "VibrationSpaceDetector",
    "VibrationSpaceModifier",
    "VibrationThresholdDetector",
    "VibrationThresholdModifier",
    "apply_modifier",
    "check_action_options",
    "check_options",
    "contract_problems",
    "detect_tree",
    "discover",
    "fix_tree",
    "get_detector",
    "get_modifier",
    "list_plugins",
    "plugin_registry",
    "reload_plugins",
    "run_detector",
]
