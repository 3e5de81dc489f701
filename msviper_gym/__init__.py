"""msviper-gym: distil RL navigation policies into decision trees you can read, verify and fix.

Importing the package registers the envs listed in ``registry.toml`` with Gymnasium. The names
in ``__all__`` are the public surface a user needs (the README imports only these); each is
imported on first use, so ``import msviper_gym`` loads neither torch nor scikit-learn.

* envs and features: ``get_feature_layout``, ``FeatureLayout``, ``NavigationFeatureObservation``;
* trees: ``DecisionTree``, ``export_text``, ``export_c``; as an SB3 policy: ``TreePolicy``,
  ``attach_tree``;
* experts: ``load_expert``, ``as_expert``, ``expert_path`` (a shipped expert's file);
* distillation: ``make_distiller`` (a preset), ``Distiller``; measuring: ``evaluate``.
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
    "attach_tree",
    "evaluate",
    "expert_path",
    "export_c",
    "export_text",
    "get_feature_layout",
    "load_expert",
    "make_distiller",
    "register_envs",
]

register_envs()

if TYPE_CHECKING:  # pragma: no cover
    from msviper_gym.distill import Distiller, make_distiller
    from msviper_gym.evaluation import evaluate
    from msviper_gym.experts import as_expert, load_expert
    from msviper_gym.layout import FeatureLayout, get_feature_layout
    from msviper_gym.policy import TreePolicy, attach_tree
    from msviper_gym.resources import expert_path
    from msviper_gym.tree import DecisionTree, export_c, export_text
    from msviper_gym.wrappers import NavigationFeatureObservation

# Imported on first use, so that `import msviper_gym` stays light (no torch, no scikit-learn).
_LAZY = {
    "DecisionTree": ("msviper_gym.tree", "DecisionTree"),
    "Distiller": ("msviper_gym.distill", "Distiller"),
    "FeatureLayout": ("msviper_gym.layout", "FeatureLayout"),
    "NavigationFeatureObservation": ("msviper_gym.wrappers", "NavigationFeatureObservation"),
    "TreePolicy": ("msviper_gym.policy", "TreePolicy"),
    "as_expert": ("msviper_gym.experts", "as_expert"),
    "attach_tree": ("msviper_gym.policy", "attach_tree"),
    "evaluate": ("msviper_gym.evaluation", "evaluate"),
    "expert_path": ("msviper_gym.resources", "expert_path"),
    "export_c": ("msviper_gym.tree", "export_c"),
    "export_text": ("msviper_gym.tree", "export_text"),
    "get_feature_layout": ("msviper_gym.layout", "get_feature_layout"),
    "load_expert": ("msviper_gym.experts", "load_expert"),
    "make_distiller": ("msviper_gym.distill", "make_distiller"),
}


def __getattr__(name: str) -> Any:
    if name in _LAZY:
        import importlib

        module, attr = _LAZY[name]
        return getattr(importlib.import_module(module), attr)
    raise AttributeError(f"module 'msviper_gym' has no attribute {name!r}")


def __dir__() -> list[str]:
    return sorted(set(globals()) | set(__all__))
