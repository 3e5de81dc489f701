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
from msviper_gym.tree.export import (
    TreeExportError,
    export_c,
    export_graphviz,
    export_python,
    export_text,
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
    "TreeExportError",
    "TreeFormatError",
    "TreeInputError",
    "TreeStructureError",
    "diff_trees",
    "export_c",
    "export_graphviz",
    "export_python",
    "export_text",
    "load_tree",
    "save_tree",
]
