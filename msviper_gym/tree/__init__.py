"""The editable decision tree: structure, prediction, edits, JSON files and exports."""

from msviper_gym.tree.core import LEAF, DecisionTree

__all__ = ["LEAF", "DecisionTree"]
