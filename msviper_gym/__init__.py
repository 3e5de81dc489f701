"""msviper-gym: distil RL navigation policies into decision trees you can read, verify and fix.

Importing the package registers the envs listed in ``registry.toml`` with Gymnasium. torch is
not imported here; it loads only when a torch-backed part (``TreePolicy``, experts) is used.
"""

from __future__ import annotations

from typing import TYPE_CHECKING, Any

from msviper_gym._version import __version__
from msviper_gym.registration import register_envs

__all__ = ["DecisionTree", "TreePolicy", "__version__", "register_envs"]

register_envs()

if TYPE_CHECKING:  # pragma: no cover
    from msviper_gym.policy import TreePolicy
    from msviper_gym.tree import DecisionTree

_LAZY = {
    "DecisionTree": ("msviper_gym.tree", "DecisionTree"),
    "TreePolicy": ("msviper_gym.policy", "TreePolicy"),
}


def __getattr__(name: str) -> Any:
    if name in _LAZY:
        import importlib

        module, attr = _LAZY[name]
        return getattr(importlib.import_module(module), attr)
    raise AttributeError(f"module 'msviper_gym' has no attribute {name!r}")
