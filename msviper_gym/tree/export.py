"""Export a :class:`~msviper_gym.tree.core.DecisionTree` as text, Graphviz DOT, Python or C.

The functions follow scikit-learn's export functions: the tree first, then keyword-only options,
and a string back.

* :func:`export_text` — the indented ``|--- goal_dist <= 0.50`` listing of
  :func:`sklearn.tree.export_text`, with the tree's feature and action names;
* :func:`export_graphviz` — DOT source (no graphviz package is needed to produce it), leaves
  coloured by action, optional highlighting of chosen nodes (for instance the ones an edit
  touched);
* :func:`export_python` — a standalone ``def policy(obs) -> int`` with no imports at all;
* :func:`export_c` — a standalone C99 translation unit with ``int policy(const float *obs)``.

Every export walks the tree from the root, iteratively (a 10,000-deep chain is fine), so nodes
that an edit detached from the root are left out, and it first checks what it walks: child ids in
range, no node reached twice (a cycle or a shared child), split features in range, no NaN
threshold. A tree that fails raises :class:`~msviper_gym.tree.errors.TreeStructureError`; a bad
option raises :class:`TreeExportError`. (A ``DecisionTree`` is valid by construction; the checks
are for tree-like objects with the same attributes, which the exports also accept.)

Exactness of the generated code
-------------------------------
The tree goes left at node ``i`` when ``float32(x[feature[i]]) <= threshold[i]`` (a float32
observation against a float64 threshold, as in scikit-learn). The exports reproduce this bit for
bit:

* **C** receives ``const float *obs``, so the observation already is a float32; the code compares
  ``(double)obs[f] <= threshold`` (the widening is exact) with the threshold written by ``%.17g``,
  which reads back as the very same double.
* **Python** receives ordinary floats (float64) and, rather than rounding each one to float32
  (``struct.pack("f", x)`` raises ``OverflowError`` where numpy rounds to ``inf``), it compares
  ``float(obs[f]) <= cut`` against a *pre-adjusted* threshold: ``cut`` is the largest float64
  whose float32 rounding is ``<= threshold``. Rounding to nearest is monotone, so
  ``{x : float32(x) <= threshold}`` is exactly ``{x : x <= cut}``: the comparison agrees for every
  float64 input, NaN (always right) and infinities included. :func:`float32_cut` computes it; the
  generated comments show the original threshold.
"""

from __future__ import annotations

import builtins
import keyword
import re
import textwrap
from collections.abc import Iterable, Iterator, Sequence
from dataclasses import dataclass
from typing import Any, Literal

import numpy as np

from msviper_gym._version import __version__
from msviper_gym.errors import short_repr
from msviper_gym.tree.core import LEAF, DecisionTree, f32_cut
from msviper_gym.tree.errors import TreeError, TreeStructureError

__all__ = [
    "MAX_DECIMALS",
    "TreeExportError",
    "export_c",
    "export_graphviz",
    "export_python",
    "export_text",
    "float32_cut",
    "iter_text",
    "printable",
]

#: Deepest tree :func:`export_python` writes as nested ``if``/``else`` (CPython refuses more
#: than 99 levels of indentation; past a few dozen levels nobody reads the nesting anyway).
NESTED_MAX_DEPTH = 32

# Leaf fill colours by action id (a qualitative palette; ids past its end get generated hues).
_PALETTE = (
    "#8dd3c7", "#ffffb3", "#bebada", "#fb8072", "#80b1d3", "#fdb462", "#b3de69", "#fccde5",
    "#d9d9d9", "#bc80bd", "#ccebc5", "#ffed6f", "#a6cee3", "#b2df8a", "#fdbf6f",
)  # fmt: skip
_HIGHLIGHT_COLOR = "#d62728"

_C_KEYWORDS = frozenset((
    "auto", "break", "case", "char", "const", "continue", "default", "do", "double", "else",
    "enum", "extern", "float", "for", "goto", "if", "inline", "int", "long", "register",
    "restrict", "return", "short", "signed", "sizeof", "static", "struct", "switch", "typedef",
    "union", "unsigned", "void", "volatile", "while", "_Alignas", "_Alignof", "_Atomic", "_Bool",
    "_Complex", "_Generic", "_Imaginary", "_Noreturn", "_Static_assert", "_Thread_local",
    "alignas", "alignof", "bool", "constexpr", "false", "nullptr", "static_assert",
    "thread_local", "true", "typeof", "typeof_unqual",
))  # fmt: skip
_IDENTIFIER = re.compile(r"[A-Za-z_][A-Za-z0-9_]*\Z")


#: Most digits after the point an export shows (a float64 holds 17 significant digits).
MAX_DECIMALS = 40


class TreeExportError(TreeError, ValueError):
    """An export option is invalid (a bad function name, a negative ``max_depth``, ...)."""


# ---------------------------------------------------------------------------- walking the tree
@dataclass(frozen=True)
class _Walk:
    """The nodes reachable from the root, in pre-order (left subtree before right)."""

    order: list[int]
    depth: dict[int, int]  # node id -> depth (root 0)

    @property
    def max_depth(self) -> int:
        return max(self.depth.values())


def _walk(tree: DecisionTree) -> _Walk:
    """Visit the nodes reachable from the root without recursion, checking what is visited."""
    n = tree.node_count
    arrays = {
        "n_node_samples": tree.n_node_samples,
        "threshold": tree.threshold,
        "left": tree.left,
        "right": tree.right,
        "action": tree.action,
    }
    for name, arr in arrays.items():
        if arr.shape != (n,):
            raise TreeStructureError(
                f"tree arrays disagree: feature has {n} entries but {name} has shape {arr.shape}"
            )
    if n == 0:
        raise TreeStructureError("the tree has no nodes; there is nothing to export")
    left = tree.left.tolist()
    right = tree.right.tolist()
    feature = tree.feature.tolist()
    threshold = tree.threshold.tolist()
    action = tree.action.tolist()
    order: list[int] = []
    depth: dict[int, int] = {0: 0}
    stack = [0]
    while stack:
        i = stack.pop()
        order.append(i)
        lo, hi = left[i], right[i]
        if lo == LEAF and hi == LEAF:
            if action[i] < 0:
                raise TreeStructureError(f"leaf {i} has a negative action id {action[i]}")
            continue
        if lo == LEAF or hi == LEAF:
            raise TreeStructureError(
                f"node {i} has one child (left={lo}, right={hi}); a node has two children or none"
            )
        if not 0 <= feature[i] < tree.n_features:
            raise TreeStructureError(
                f"node {i} splits on feature {feature[i]}, outside 0..{tree.n_features - 1}"
            )
        if threshold[i] != threshold[i]:
            raise TreeStructureError(f"node {i} has a NaN threshold; the split is meaningless")
        for child in (hi, lo):  # right pushed first so the left subtree comes out first
            if not 0 <= child < n:
                raise TreeStructureError(f"node {i} points to child {child}, outside 0..{n - 1}")
            if child in depth:
                raise TreeStructureError(
                    f"node {child} is reached twice (from node {i}): the tree has a cycle or a "
                    "shared child"
                )
            depth[child] = depth[i] + 1
            stack.append(child)
    return _Walk(order=order, depth=depth)


def _names(
    given: Sequence[str] | None, default: Sequence[str], what: str, expected: int | None
) -> list[str]:
    if given is None:
        return [str(s) for s in default]
    names = [str(s) for s in given]
    if expected is not None and len(names) != expected:
        raise TreeExportError(f"{what} must have {expected} entries, got {len(names)}")
    return names


def _action_name(names: Sequence[str], a: int) -> str:
    return names[a] if 0 <= a < len(names) else str(a)


def _one_line(text: str) -> str:
    """Names end up in comments and labels: keep them on one printable line."""
    return "".join(c if c.isprintable() else " " for c in text)


def printable(text: Any, limit: int = 200) -> str:
    """``text`` made safe to print on a terminal: one line, no control characters or escape
    codes, no lone surrogates (each shown escaped, e.g. ``\\n``, ``\\x1b``, ``\\ud800``),
    cut to ``limit`` characters with the full length said."""
    text = str(text)
    cut = len(text) > limit
    head = text[:limit] if cut else text
    out = "".join(
        c if c.isprintable() else c.encode("unicode_escape", "backslashreplace").decode("ascii")
        for c in head
    )
    return f"{out}... ({len(text)} chars)" if cut else out


# ---------------------------------------------------------------------------- text
def export_text(
    tree: DecisionTree,
    *,
    max_depth: int | None = None,
    decimals: int = 2,
    show_samples: bool = False,
    feature_names: Sequence[str] | None = None,
    action_names: Sequence[str] | None = None,
) -> str:
    """Return the tree as indented text, in the manner of :func:`sklearn.tree.export_text`.

    ::

        |--- goal_dist <= 0.50
        |   |--- action: fwd
        |--- goal_dist >  0.50
        |   |--- truncated branch of depth 3

    Parameters
    ----------
    tree:
        The tree to show (only the nodes reachable from the root).
    max_depth:
        Expand only the first ``max_depth`` levels of splits; a subtree below that is one
        ``truncated branch of depth D`` line (``D`` counted in edges, as ``DecisionTree.depth``),
        or its ``action:`` line when it is a single leaf. ``None`` shows everything.
    decimals:
        Digits after the point for thresholds (0 to :data:`MAX_DECIMALS`).
    show_samples:
        Append the training-sample count to leaf (and truncation) lines.
    feature_names, action_names:
        Override the tree's own names (``feature_names`` must have ``n_features`` entries).

    :func:`iter_text` gives the same text line by line, for output too large to hold at once.
    """
    return "".join(
        line + "\n"
        for line in iter_text(
            tree,
            max_depth=max_depth,
            decimals=decimals,
            show_samples=show_samples,
            feature_names=feature_names,
            action_names=action_names,
        )
    )


def _check_decimals(decimals: Any) -> int:
    if isinstance(decimals, bool) or not isinstance(decimals, int) or not (
        0 <= decimals <= MAX_DECIMALS
    ):
        raise TreeExportError(
            f"decimals must be an integer from 0 to {MAX_DECIMALS}, got {short_repr(decimals)}"
        )
    return decimals


def iter_text(
    tree: DecisionTree,
    *,
    max_depth: int | None = None,
    decimals: int = 2,
    show_samples: bool = False,
    feature_names: Sequence[str] | None = None,
    action_names: Sequence[str] | None = None,
) -> Iterator[str]:
    """Yield :func:`export_text`'s lines one at a time (without their newlines).

    The options are checked and the tree walked before the first line is yielded; memory stays
    proportional to the tree, not to the text (a deep chain's lines grow with their depth).
    """
    if max_depth is not None and (not isinstance(max_depth, int) or max_depth < 0):
        raise TreeExportError(
            f"max_depth must be a non-negative integer or None, got {short_repr(max_depth)}"
        )
    _check_decimals(decimals)
    walk = _walk(tree)
    fnames = [
        _one_line(s)
        for s in _names(feature_names, tree.feature_names, "feature_names", tree.n_features)
    ]
    anames = [_one_line(s) for s in _names(action_names, tree.action_names, "action_names", None)]
    heights = _subtree_heights(tree, walk)
    return _text_lines(tree, max_depth, decimals, show_samples, fnames, anames, heights)


def _text_lines(
    tree: DecisionTree,
    max_depth: int | None,
    decimals: int,
    show_samples: bool,
    fnames: list[str],
    anames: list[str],
    heights: dict[int, int],
) -> Iterator[str]:
    def samples(i: int) -> str:
        return f" (samples: {int(tree.n_node_samples[i])})" if show_samples else ""

    # Work items: (node, level) to print a node whose lines sit at indentation ``level``, or a
    # finished line's node and level (negated level) to emit its "> threshold" line when popped.
    stack: list[tuple[int, int]] = [(0, 1)]
    while stack:
        i, level = stack.pop()
        if level < 0:
            indent = "|   " * (-level - 1) + "|---"
            name = fnames[int(tree.feature[i])]
            yield f"{indent} {name} >  {float(tree.threshold[i]):.{decimals}f}"
            continue
        indent = "|   " * (level - 1) + "|---"
        if tree.left[i] == LEAF:
            yield f"{indent} action: {_action_name(anames, int(tree.action[i]))}{samples(i)}"
        elif max_depth is not None and level > max_depth:
            yield f"{indent} truncated branch of depth {heights[i]}{samples(i)}"
        else:
            name = fnames[int(tree.feature[i])]
            yield f"{indent} {name} <= {float(tree.threshold[i]):.{decimals}f}"
            stack.append((int(tree.right[i]), level + 1))
            stack.append((i, -level))
            stack.append((int(tree.left[i]), level + 1))


def _subtree_heights(tree: DecisionTree, walk: _Walk) -> dict[int, int]:
    """Height (edges to the deepest leaf) of every reachable node, bottom-up without recursion."""
    heights: dict[int, int] = {}
    for i in reversed(walk.order):  # pre-order reversed: children before parents
        if tree.left[i] == LEAF:
            heights[i] = 0
        else:
            heights[i] = 1 + max(heights[int(tree.left[i])], heights[int(tree.right[i])])
    return heights


# ---------------------------------------------------------------------------- graphviz
def _dot_escape(text: str) -> str:
    return _one_line(text).replace("\\", "\\\\").replace('"', '\\"')


def _action_color(a: int) -> str:
    if a < len(_PALETTE):
        return _PALETTE[a]
    # Golden-ratio hue steps keep generated colours apart; light enough for black text.
    return f"{(a * 0.618033988749895) % 1.0:.3f} 0.35 0.95"


def export_graphviz(
    tree: DecisionTree,
    *,
    max_depth: int | None = None,
    decimals: int = 2,
    show_samples: bool = True,
    node_ids: bool = False,
    highlight: Iterable[int] | None = None,
    feature_names: Sequence[str] | None = None,
    action_names: Sequence[str] | None = None,
    rotate: bool = False,
    graph_name: str = "tree",
) -> str:
    """Return Graphviz DOT source drawing the tree (render with ``dot -Tsvg tree.dot``).

    Inner nodes show ``feature <= threshold``, leaves ``action = name``, both with the sample
    count; leaves are filled with one colour per action, and the root's edges carry
    ``True``/``False`` as in scikit-learn's drawing. DOT node names are the tree's node ids.

    Parameters
    ----------
    max_depth:
        Draw only the first ``max_depth`` levels of splits; a deeper inner node is drawn as a
        ``(...)`` box, as :func:`sklearn.tree.export_graphviz` does. ``None`` draws everything.
    decimals:
        Digits after the point for thresholds.
    show_samples:
        Put ``samples = N`` in each label.
    node_ids:
        Put ``#id`` in each label.
    highlight:
        Node ids to draw with a thick red border (say, the nodes a modifier changed). Ids that
        are not reachable from the root, or lie below ``max_depth``, are simply not drawn.
    feature_names, action_names:
        Override the tree's own names.
    rotate:
        Lay the tree out left to right instead of top down.
    graph_name:
        The DOT graph's name.
    """
    if max_depth is not None and (not isinstance(max_depth, int) or max_depth < 0):
        raise TreeExportError(
            f"max_depth must be a non-negative integer or None, got {max_depth!r}"
        )
    _check_decimals(decimals)
    marked: set[int] = set()
    for node in highlight or ():
        if isinstance(node, (bool, np.bool_)) or not isinstance(node, (int, np.integer)):
            raise TreeExportError(f"highlight must hold node ids (integers), got {node!r}")
        if not 0 <= int(node) < tree.node_count:
            raise TreeExportError(
                f"highlight names node {int(node)}, but the tree has nodes 0..{tree.node_count - 1}"
            )
        marked.add(int(node))
    walk = _walk(tree)
    fnames = _names(feature_names, tree.feature_names, "feature_names", tree.n_features)
    anames = _names(action_names, tree.action_names, "action_names", None)

    out = [
        f'digraph "{_dot_escape(graph_name)}" {{',
        '  node [shape=box, style="rounded,filled", fillcolor="#ffffff", color="#000000", '
        'fontname="Helvetica"];',
        '  edge [fontname="Helvetica"];',
    ]
    if rotate:
        out.append("  rankdir=LR;")
    for i in walk.order:
        d = walk.depth[i]
        if max_depth is not None and d > max_depth:
            continue  # below a "(...)" box
        parts = [f"#{i}"] if node_ids else []
        attrs: list[str] = []
        if tree.left[i] != LEAF and max_depth is not None and d == max_depth:
            parts = ["(...)"]
        elif tree.left[i] == LEAF:
            a = int(tree.action[i])
            parts.append(f"action = {_action_name(anames, a)}")
            attrs.append(f'fillcolor="{_action_color(a)}"')
        else:
            f = int(tree.feature[i])
            parts.append(f"{fnames[f]} <= {float(tree.threshold[i]):.{decimals}f}")
        if show_samples and parts != ["(...)"]:
            parts.append(f"samples = {int(tree.n_node_samples[i])}")
        if i in marked:
            attrs.append(f'color="{_HIGHLIGHT_COLOR}", penwidth=3')
        label = "\\n".join(_dot_escape(p) for p in parts)
        out.append(f'  {i} [label="{label}"' + "".join(f", {a}" for a in attrs) + "];")
    for i in walk.order:
        d = walk.depth[i]
        if tree.left[i] == LEAF or (max_depth is not None and d >= max_depth):
            continue
        for child, text, angle in ((tree.left[i], "True", 45), (tree.right[i], "False", -45)):
            extra = (
                f' [labeldistance=2.5, labelangle={angle}, headlabel="{text}"]' if i == 0 else ""
            )
            out.append(f"  {i} -> {int(child)}{extra};")
    out.append("}")
    return "\n".join(out) + "\n"


# ---------------------------------------------------------------------------- exact thresholds
def float32_cut(threshold: float) -> float:
    """Return the largest float64 ``c`` with ``float32(c) <= threshold``.

    For every float64 ``x``: ``float32(x) <= threshold`` exactly when ``x <= c`` (NaN is on
    neither side's "true" branch). This is what lets plain float64 Python code reproduce the
    tree's float32 comparison. ``+inf`` gives ``+inf``; every other threshold gives a finite cut.
    The arithmetic is :func:`msviper_gym.tree.core.f32_cut`, which ``predict_one`` uses too.
    """
    t = float(threshold)
    if t != t:
        raise TreeExportError("float32_cut needs a threshold that is not NaN")
    if t == np.inf:
        return np.inf
    return f32_cut(t)


# ---------------------------------------------------------------------------- code: names
def _check_name(name: object, *, python: bool) -> str:
    if not isinstance(name, str) or not _IDENTIFIER.match(name):
        raise TreeExportError(
            f"name must be an ASCII identifier (letters, digits, underscore, not starting with a "
            f"digit) usable in Python and C, got {name!r}"
        )
    if keyword.iskeyword(name) or name in _C_KEYWORDS:
        raise TreeExportError(f"name {name!r} is a Python or C keyword; choose another name")
    if name == "main":
        raise TreeExportError("name 'main' is C's program entry point; choose another name")
    if name.startswith("__") or (name[0] == "_" and name[1:2].isupper()):
        raise TreeExportError(
            f"name {name!r} is reserved in C (leading '__' or '_' + capital); choose another name"
        )
    if python and name in dir(builtins):
        raise TreeExportError(
            f"name {name!r} would shadow the Python builtin of that name; choose another name"
        )
    return name


def _describe(tree: DecisionTree, walk: _Walk, anames: Sequence[str]) -> list[str]:
    """Comment lines shared by the Python and C exports."""
    leaves = sum(1 for i in walk.order if tree.left[i] == LEAF)
    used = sorted({int(tree.feature[i]) for i in walk.order if tree.left[i] != LEAF})
    actions = sorted({int(tree.action[i]) for i in walk.order if tree.left[i] == LEAF})
    listing = ", ".join(f"{a} = {_one_line(_action_name(anames, a))}" for a in actions)
    return [
        "Return the action id for one observation (a decision-tree policy).",
        "",
        f"Exported by msviper-gym {__version__}: {len(walk.order)} nodes ({leaves} leaves), "
        f"depth {walk.max_depth},",
        f"{tree.n_features} features ({len(used)} used in splits).",
        *textwrap.wrap(f"Actions: {listing}.", width=88, break_long_words=False),
    ]


def _compact(tree: DecisionTree, walk: _Walk) -> dict[str, list]:
    """Reachable nodes renumbered 0..k-1 in pre-order, as lists ready to print."""
    new_id = {old: k for k, old in enumerate(walk.order)}
    table: dict[str, list] = {"feature": [], "threshold": [], "left": [], "right": [], "action": []}
    for i in walk.order:
        leaf = tree.left[i] == LEAF
        table["feature"].append(-1 if leaf else int(tree.feature[i]))
        table["threshold"].append(0.0 if leaf else float(tree.threshold[i]))
        table["left"].append(-1 if leaf else new_id[int(tree.left[i])])
        table["right"].append(-1 if leaf else new_id[int(tree.right[i])])
        table["action"].append(int(tree.action[i]))
    return table


def _wrap(items: list[str], indent: str, width: int = 99) -> list[str]:
    """Lay ``items`` out comma-separated over lines no wider than ``width``."""
    lines: list[str] = []
    cur = indent
    for item in items:
        piece = item + ","
        if len(cur) + len(piece) + 1 > width and cur.strip():
            lines.append(cur.rstrip())
            cur = indent
        cur += piece + " "
    if cur.strip():
        lines.append(cur.rstrip())
    return lines


# ---------------------------------------------------------------------------- python
def _py_float(x: float) -> str:
    return "1e999" if x == np.inf else repr(float(x))  # -inf never occurs as a cut


def export_python(
    tree: DecisionTree,
    *,
    name: str = "policy",
    style: Literal["auto", "nested", "table"] = "auto",
) -> str:
    """Return the source of a standalone Python function ``def <name>(obs) -> int``.

    The function needs no import at all (not numpy, not msviper-gym): paste it into any Python
    3 program, call it with a sequence of ``n_features`` numbers, get the action id. It returns
    exactly what ``tree.predict`` returns for the same observation (see the module docstring:
    thresholds are pre-adjusted by :func:`float32_cut` so that float64 comparisons give the
    float32 answer), and raises ``ValueError`` for an observation of the wrong length.

    Parameters
    ----------
    name:
        The function's name: an identifier that is no Python or C keyword nor Python builtin.
    style:
        ``"nested"`` writes readable nested ``if``/``else`` with the feature names and original
        thresholds in comments (trees up to :data:`NESTED_MAX_DEPTH` deep); ``"table"`` writes
        the nodes as tuples walked by a loop (any depth: a 100,000-deep chain compiles);
        ``"auto"`` (the default) picks nested when the tree is shallow enough, else table.
    """
    name = _check_name(name, python=True)
    if style not in ("auto", "nested", "table"):
        raise TreeExportError(f"style must be 'auto', 'nested' or 'table', got {style!r}")
    walk = _walk(tree)
    if style == "auto":
        style = "nested" if walk.max_depth <= NESTED_MAX_DEPTH else "table"
    elif style == "nested" and walk.max_depth > NESTED_MAX_DEPTH:
        raise TreeExportError(
            f"the tree is {walk.max_depth} deep; style='nested' goes to depth "
            f"{NESTED_MAX_DEPTH} (Python limits indentation). Use style='table' or 'auto'"
        )
    anames = tree.action_names
    fnames = tree.feature_names
    n = tree.n_features
    doc = [
        *_describe(tree, walk, anames),
        "",
        f"``obs`` is a sequence of {n} numbers; the result is the action id. A node goes left",
        "when float32(obs[i]) <= its threshold; each constant here is the largest float64 whose",
        "float32 rounding is <= that threshold, so the float64 comparison gives the same answer.",
    ]
    out = [f"def {name}(obs) -> int:"]
    doc = [line.replace("\\", "\\\\").replace('"', '\\"') for line in doc]
    out.append('    """' + doc[0])
    out.extend(("    " + line).rstrip() for line in doc[1:])
    out.append('    """')
    out.append(f"    if len(obs) != {n}:")
    out.append(f'        raise ValueError(f"expected {n} features, got {{len(obs)}}")')
    if style == "nested":
        stack: list[tuple[int, int] | tuple[str, int]] = [(0, 1)]
        while stack:
            item, level = stack.pop()
            pad = "    " * level
            if isinstance(item, str):
                out.append(pad + item)
                continue
            i = item
            if tree.left[i] == LEAF:
                a = int(tree.action[i])
                out.append(f"{pad}return {a}  # {_one_line(_action_name(anames, a))}")
                continue
            f = int(tree.feature[i])
            t = float(tree.threshold[i])
            fname = _one_line(fnames[f]) if f < len(fnames) else f"x[{f}]"
            out.append(
                f"{pad}if float(obs[{f}]) <= {_py_float(float32_cut(t))}:  # {fname} <= {t!r}"
            )
            stack.append((int(tree.right[i]), level + 1))
            stack.append(("else:", level))
            stack.append((int(tree.left[i]), level + 1))
    else:
        table = _compact(tree, walk)
        cuts = [
            _py_float(float32_cut(t)) if f >= 0 else "0.0"
            for f, t in zip(table["feature"], table["threshold"], strict=True)
        ]
        columns = {
            "feature": [str(v) for v in table["feature"]],
            "cut": cuts,
            "left": [str(v) for v in table["left"]],
            "right": [str(v) for v in table["right"]],
            "action": [str(v) for v in table["action"]],
        }
        out.append("    # One entry per node (node 0 is the root); feature -1 marks a leaf.")
        for col, items in columns.items():
            out.append(f"    {col} = (")
            out.extend(_wrap(items, " " * 8))
            out.append("    )")
        out.append("    node = 0")
        out.append("    f = feature[0]")
        out.append("    while f >= 0:")
        out.append("        node = left[node] if float(obs[f]) <= cut[node] else right[node]")
        out.append("        f = feature[node]")
        out.append("    return action[node]")
    return "\n".join(out) + "\n"


# ---------------------------------------------------------------------------- C
def _c_int_type(values: Iterable[int]) -> str:
    lo, hi = 0, 0
    for v in values:
        lo, hi = min(lo, v), max(hi, v)
    if lo >= -127 and hi <= 127:
        return "signed char"
    if lo >= -32767 and hi <= 32767:
        return "short"
    if lo >= -2147483647 and hi <= 2147483647:
        return "long"
    raise TreeStructureError(
        f"tree too large for C export: a value {max(-lo, hi)} exceeds 2**31 - 1"
    )


def _c_double(x: float) -> str:
    if x == np.inf:
        return "INFINITY"
    if x == -np.inf:
        return "-INFINITY"
    text = f"{x:.17g}"
    return text if any(c in text for c in ".en") else text + ".0"


def _c_comment(text: str) -> str:
    return _one_line(text).replace("*/", "* /")


def export_c(tree: DecisionTree, *, name: str = "policy") -> str:
    """Return a standalone C99 translation unit defining ``int <name>(const float *obs)``.

    ``obs`` points to ``n_features`` floats; the function returns the action id, exactly what
    ``tree.predict`` returns for the same float32 observation (it compares
    ``(double)obs[f] <= threshold`` with each threshold printed by ``%.17g``, which reads back as
    the same double). The nodes are static const arrays walked by a loop, so any depth works and
    nothing is allocated; the index arrays use the smallest integer type that holds them. No
    header is included unless a threshold is infinite (then ``<math.h>`` for ``INFINITY``, a
    macro only: nothing to link). Compile with any C99 compiler, e.g.
    ``cc -std=c99 -O2 -c policy.c`` (``-ffast-math`` may change what a NaN observation does;
    finite ones are unaffected).

    Parameters
    ----------
    name:
        The function's name (a C and Python identifier, not a keyword, not ``main``); the arrays
        are called ``<name>_feature`` etc. and are ``static``.
    """
    name = _check_name(name, python=False)
    walk = _walk(tree)
    table = _compact(tree, walk)
    k = len(walk.order)
    anames = tree.action_names
    lines = ["/*"]
    lines.extend((" * " + _c_comment(s)).rstrip() for s in _describe(tree, walk, anames))
    lines += [
        " *",
        f" * int {name}(const float *obs): obs points to {tree.n_features} floats; returns the"
        " action id.",
        " * Node i goes left when (double)obs[feature[i]] <= threshold[i] (exact, as the tree).",
        " * Standalone C99: compile with e.g. cc -std=c99 -O2 -c this_file.c",
        " */",
    ]
    if any(
        np.isinf(t) for f, t in zip(table["feature"], table["threshold"], strict=True) if f >= 0
    ):
        lines.append("#include <math.h> /* INFINITY only */")
    lines.append("")
    lines.append(f"int {name}(const float *obs);")
    lines.append("")
    node_t = _c_int_type(table["left"] + table["right"] + [k])
    columns = (
        ("feature", _c_int_type(table["feature"] + [-1]), [str(v) for v in table["feature"]]),
        ("threshold", "double", [_c_double(t) for t in table["threshold"]]),
        ("left", node_t, [str(v) for v in table["left"]]),
        ("right", node_t, [str(v) for v in table["right"]]),
        ("action", _c_int_type(table["action"]), [str(v) for v in table["action"]]),
    )
    lines.append("/* One entry per node (node 0 is the root); feature -1 marks a leaf. */")
    for col, ctype, items in columns:
        lines.append(f"static const {ctype} {name}_{col}[{k}] = {{")
        lines.extend(_wrap(items, "    "))
        lines.append("};")
    lines += [
        "",
        f"int {name}(const float *obs)",
        "{",
        "    long node = 0;",
        f"    while ({name}_feature[node] >= 0) {{",
        f"        if ((double)obs[{name}_feature[node]] <= {name}_threshold[node])",
        f"            node = {name}_left[node];",
        "        else",
        f"            node = {name}_right[node];",
        "    }",
        f"    return (int){name}_action[node];",
        "}",
    ]
    return "\n".join(lines) + "\n"
