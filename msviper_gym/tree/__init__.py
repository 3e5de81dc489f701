"""The editable decision tree: structure, prediction, edits, JSON files and exports."""

from msviper_gym.tree.core import LEAF, DecisionTree
from msviper_gym.tree.edits import EditRecord, NodeChange, NodeState, TreeDiff, diff_trees
from msviper_gym.tree.errors import (
    InvalidNodeError,
    TreeEditError,
    TreeError,
    TreeFormatError,
    TreeInputError,
    TreeStructureError,
)
from msviper_gym.tree.io import load_tree, save_tree

__all__ = [
    "LEAF",
    "DecisionTree",
    "EditRecord",
    "InvalidNodeError",
    "NodeChange",
    "NodeState",
    "TreeDiff",
    "TreeEditError",
    "TreeError",
    "TreeFormatError",
    "TreeInputError",
    "TreeStructureError",
    "diff_trees",
    "load_tree",
    "save_tree",
]
