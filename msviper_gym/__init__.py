"""msviper-gym: distil RL navigation policies into decision trees you can read, verify and fix.

Importing the package registers the envs listed in ``registry.toml`` with Gymnasium. torch is
not imported here; it loads only when a torch-backed part (``TreePolicy``, experts) is used.
"""

from __future__ import annotations

from typing import TYPE_CHECKING, Any

from msviper_gym._version import __version__
from msviper_gym.registration import register_envs

__all__ = [
    "DecisionTree",
    "Distiller",
    "FeatureLayout",
    "NavigationFeatureObservation",
    "TreePolicy",
    "__version__",
    "as_expert",
    "evaluate",
    "load_expert",
    "make_distiller",
    "register_envs",
]

register_envs()

if TYPE_CHECKING:  # pragma: no cover
    from msviper_gym.distill import Distiller, make_distiller
    from msviper_gym.evaluation import evaluate
    from msviper_gym.experts import as_expert, load_expert
    from msviper_gym.layout import FeatureLayout
    from msviper_gym.policy import TreePolicy
    from msviper_gym.tree import DecisionTree
    from msviper_gym.wrappers import NavigationFeatureObservation

# Imported on first use, so that `import msviper_gym` stays light (no torch, no scikit-learn).
_LAZY = {
    "DecisionTree": ("msviper_gym.tree", "DecisionTree"),
    "Distiller": ("msviper_gym.distill", "Distiller"),
    "FeatureLayout": ("msviper_gym.layout", "FeatureLayout"),
    "NavigationFeatureObservation": ("msviper_gym.wrappers", "NavigationFeatureObservation"),
    "TreePolicy": ("msviper_gym.policy", "TreePolicy"),
    "as_expert": ("msviper_gym.experts", "as_expert"),
    "evaluate": ("msviper_gym.evaluation", "evaluate"),
    "load_expert": ("msviper_gym.experts", "load_expert"),
    "make_distiller": ("msviper_gym.distill", "make_distiller"),
}


def __getattr__(name: str) -> Any:
    if name in _LAZY:
        import importlib

        module, attr = _LAZY[name]
        return getattr(importlib.import_module(module), attr)
    raise AttributeError(f"module 'msviper_gym' has no attribute {name!r}")
