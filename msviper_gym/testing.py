"""Checks for plugin authors, under the import path they use: a re-export, nothing more.

.. code-block:: python

    from msviper_gym.testing import check_detector, check_modifier

    def test_my_plugin():
        findings = check_detector(MyDetector())
        check_modifier(MyModifier(), detector=MyDetector())

The checks and the synthetic tree, layout and env they run plugins on live in
:mod:`msviper_gym.fixes.testing` (read it for what each check verifies); every name this module
has always offered is re-exported from there, so existing plugin tests keep working unchanged.
"""

from __future__ import annotations

from msviper_gym.fixes.testing import (
    PluginCheckError,
    SyntheticNavEnv,
    TreeSpec,
    build_tree,
    check_detector,
    check_modifier,
    synthetic_context,
    synthetic_layout,
    synthetic_tree,
)

__all__ = [
    "PluginCheckError",
    "SyntheticNavEnv",
    "TreeSpec",
    "build_tree",
    "check_detector",
    "check_modifier",
    "synthetic_context",
    "synthetic_layout",
    "synthetic_tree",
]
