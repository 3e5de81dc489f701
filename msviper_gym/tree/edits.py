"""Editing a :class:`~msviper_gym.tree.DecisionTree` without retraining, and counting the edits.

The paper's tree modifications (change a leaf's action, move a threshold, change a split
feature, split a leaf, prune a subtree) are methods of the tree, provided by
:class:`TreeEditsMixin`. Each edit

* is validated first and leaves the tree unchanged when refused (:class:`TreeEditError`);
* keeps node ids stable: new nodes are appended, pruned nodes stay as *detached* rows until
  :meth:`~TreeEditsMixin.compact` renumbers the tree;
* appends one :class:`EditRecord` to the tree's edit log: its kind, the node ids it touched, the
  edited values before and after, and the full before/after state of every touched node.

The log gives the paper's N+ ("the number of nodes modified (changed or added)", used in
e_O = (|M2 − M1| / M1) / N+): :meth:`~TreeEditsMixin.n_plus` replays the log back to a mark and
counts the nodes added, removed or changed since then, exactly what :func:`diff_trees` finds when
comparing the tree with a copy taken at the mark. Counting the net difference means an edit that
is later reverted (or a node changed twice) is counted once or not at all.
"""

from __future__ import annotations

import math
import numbers
from collections.abc import Iterable, Sequence
from dataclasses import dataclass, field
from typing import TYPE_CHECKING, Any, NamedTuple

import numpy as np
from numpy.typing import NDArray

from msviper_gym.errors import unknown_name_message
from msviper_gym.tree.errors import InvalidNodeError, TreeEditError, TreeFormatError

if TYPE_CHECKING:  # pragma: no cover
    from msviper_gym.tree._checks import Structure
    from msviper_gym.tree.core import DecisionTree

__all__ = [
    "EDIT_KINDS",
    "EditRecord",
    "NodeChange",
    "NodeState",
    "TreeDiff",
    "TreeEditsMixin",
    "diff_trees",
]

#: The kinds of record an edit log holds.
EDIT_KINDS = (
    "set_leaf_action",
    "set_threshold",
    "set_feature",
    "split_leaf",
    "prune",
    "merge_leaves",
    "add_action",
    "compact",
)


_BIG = 2**62  # node-state integers are in (-_BIG, _BIG)


class NodeState(NamedTuple):
    """Everything stored about one node row."""

    feature: int
    threshold: float
    left: int
    right: int
    action: int
    n_node_samples: int
    detached: bool

    def to_json(self) -> list[Any]:
        """Return the state as a JSON list ``[feature, threshold, left, right, action, n, detached]``."""
        return [
            self.feature,
            self.threshold,
            self.left,
            self.right,
            self.action,
            self.n_node_samples,
            self.detached,
        ]

    @classmethod
    def from_json(cls, value: Any, where: str) -> NodeState | None:
        """Parse :meth:`to_json`'s list (or ``None`` for "no such node"); raise :class:`TreeFormatError`."""
        if value is None:
            return None
        if type(value) is list and len(value) == 7:  # the fast path for well-formed states
            f, t, lc, rc, a, s, d = value
            if (
                type(f) is int and type(lc) is int and type(rc) is int and type(a) is int
                and type(s) is int and type(d) is bool
                and ((type(t) is float and math.isfinite(t)) or type(t) is int)
                and -_BIG < f < _BIG and -_BIG < lc < _BIG and -_BIG < rc < _BIG
                and -_BIG < a < _BIG and -_BIG < s < _BIG
            ):
                return cls(f, float(t), lc, rc, a, s, d)
        if not isinstance(value, list) or len(value) != 7:
            raise TreeFormatError(
                f"{where} must be null or a list of 7 values [feature, threshold, left, right, "
                f"action, n_node_samples, detached], got {_short(value)}"
            )
        f, t, lc, rc, a, s, d = value
        for name, v in (
            ("feature", f),
            ("left", lc),
            ("right", rc),
            ("action", a),
            ("n_node_samples", s),
        ):
            if type(v) is not int or not -_BIG < v < _BIG:
                raise TreeFormatError(f"{where}: {name} must be an integer, got {_short(v)}")
        if type(t) not in (int, float) or not math.isfinite(t):
            raise TreeFormatError(f"{where}: threshold must be a finite number, got {_short(t)}")
        if type(d) is not bool:
            raise TreeFormatError(f"{where}: detached must be true or false, got {_short(d)}")
        return cls(f, float(t), lc, rc, a, s, d)


class NodeChange(NamedTuple):
    """One node's state before and after an edit (``None``: the node did not / does not exist)."""

    node: int
    before: NodeState | None
    after: NodeState | None


@dataclass(frozen=True)
class EditRecord:
    """One entry of a tree's edit log.

    Attributes
    ----------
    kind:
        One of :data:`EDIT_KINDS`.
    nodes:
        The node ids the edit touched (the edited node first).
    before, after:
        The edited values, as a person would read them (e.g. ``{"action": 3}`` → ``{"action": 6}``).
    changes:
        The full state of every touched node before and after; what undo and N+ are computed from.
    """

    kind: str
    nodes: tuple[int, ...]
    before: dict[str, Any] = field(default_factory=dict)
    after: dict[str, Any] = field(default_factory=dict)
    changes: tuple[NodeChange, ...] = ()

    def to_json(self) -> dict[str, Any]:
        """Return the record as plain JSON data."""
        return {
            "kind": self.kind,
            "nodes": list(self.nodes),
            "before": self.before,
            "after": self.after,
            "changes": [
                [
                    c.node,
                    None if c.before is None else c.before.to_json(),
                    None if c.after is None else c.after.to_json(),
                ]
                for c in self.changes
            ],
        }

    @classmethod
    def from_json(cls, value: Any, where: str) -> EditRecord:
        """Parse :meth:`to_json`'s output, raising :class:`TreeFormatError` on anything else."""
        from msviper_gym.tree._checks import MAX_NODES, jsonable

        if not isinstance(value, dict):
            raise TreeFormatError(f"{where} must be an object, got {_short(value)}")
        expected = {"kind", "nodes", "before", "after", "changes"}
        if set(value) != expected:
            raise TreeFormatError(
                f"{where} has keys {sorted(value)}; expected exactly {sorted(expected)}"
            )
        kind = value["kind"]
        if kind not in EDIT_KINDS:
            raise TreeFormatError(unknown_name_message("edit kind", kind, EDIT_KINDS, where=where))
        nodes = value["nodes"]
        if not isinstance(nodes, list) or not all(
            type(i) is int and 0 <= i < MAX_NODES for i in nodes
        ):
            raise TreeFormatError(f"{where}: nodes must be a list of node ids, got {_short(nodes)}")
        for key in ("before", "after"):
            if not isinstance(value[key], dict):
                raise TreeFormatError(f"{where}: {key} must be an object, got {_short(value[key])}")
        before = jsonable(value["before"], f"{where}.before", TreeFormatError)
        after = jsonable(value["after"], f"{where}.after", TreeFormatError)
        if kind == "add_action" and not (
            type(before.get("n_actions")) is int
            and type(after.get("n_actions")) is int
            and isinstance(after.get("name"), str)
        ):
            raise TreeFormatError(
                f"{where}: an add_action record needs before.n_actions, after.n_actions and "
                "after.name"
            )
        raw = value["changes"]
        if not isinstance(raw, list):
            raise TreeFormatError(f"{where}: changes must be a list, got {_short(raw)}")
        changes = []
        seen: set[int] = set()
        for k, ch in enumerate(raw):
            w = f"{where}.changes[{k}]"
            if not isinstance(ch, list) or len(ch) != 3:
                raise TreeFormatError(f"{w} must be [node, before, after], got {_short(ch)}")
            node = ch[0]
            if type(node) is not int or not 0 <= node < MAX_NODES:
                raise TreeFormatError(f"{w}: node must be a node id, got {_short(node)}")
            if node in seen:
                raise TreeFormatError(f"{w}: node {node} appears twice in one record")
            seen.add(node)
            changes.append(
                NodeChange(
                    node,
                    NodeState.from_json(ch[1], f"{w}[1]"),
                    NodeState.from_json(ch[2], f"{w}[2]"),
                )
            )
        _check_kind(kind, tuple(nodes), before, after, changes, where)
        return cls(kind, tuple(nodes), before, after, tuple(changes))


# What each kind of edit may change in a node's state (the other fields stay as they were).
_MAY_CHANGE = {
    "set_leaf_action": {"action"},
    "set_threshold": {"threshold"},
    "set_feature": {"feature", "threshold"},
    "split_leaf": {"feature", "threshold", "left", "right"},
    "prune": {"feature", "threshold", "left", "right", "action"},
    "merge_leaves": {"feature", "threshold", "left", "right", "action"},
}


def _check_kind(
    kind: str,
    nodes: tuple[int, ...],
    before: dict[str, Any],
    after: dict[str, Any],
    changes: Sequence[NodeChange],
    where: str,
) -> None:
    """Refuse a record whose changes are not what an edit of its ``kind`` makes.

    ``set_leaf_action`` changes one leaf's action; ``set_threshold``/``set_feature`` one inner
    node's split; ``split_leaf`` turns a leaf into a split over two new leaves; ``prune`` and
    ``merge_leaves`` turn an inner node into a leaf and detach the nodes below it;
    ``add_action`` and ``compact`` touch no node state.
    """

    def fail(why: str) -> TreeFormatError:
        return TreeFormatError(f"{where}: a {kind} record {why}")

    if kind in ("add_action", "compact"):
        if changes or nodes:
            raise fail("changes no node, but this one lists node changes")
        return
    if not changes:
        raise fail("must change at least one node; this one lists no changes")
    if tuple(c.node for c in changes) != nodes:
        raise fail(
            f"lists nodes {_short(list(nodes))} but changes nodes "
            f"{_short([c.node for c in changes])}"
        )
    head, rest = changes[0], changes[1:]
    if head.before is None or head.after is None:
        raise fail(f"must edit an existing node first (node {head.node})")
    b, a = head.before, head.after
    diff = {f for f in NodeState._fields if getattr(b, f) != getattr(a, f)}
    if not diff <= _MAY_CHANGE[kind]:
        raise fail(f"may change only {sorted(_MAY_CHANGE[kind])}, but node {head.node} "
                   f"changes {sorted(diff)}")
    if b.detached or a.detached:
        raise fail(f"cannot edit detached node {head.node}")
    was_leaf, is_leaf = b.left == -1, a.left == -1
    one = kind in ("set_leaf_action", "set_threshold", "set_feature")
    if one and rest:
        raise fail(f"changes one node, but this one changes {len(changes)}")
    if kind == "set_leaf_action" and not was_leaf:
        raise fail(f"changes a leaf, but node {head.node} is an inner node")
    if kind in ("set_threshold", "set_feature") and was_leaf:
        raise fail(f"changes an inner node, but node {head.node} is a leaf")
    if kind == "split_leaf":
        if not was_leaf or is_leaf:
            raise fail(f"turns a leaf into a split, but node {head.node} is not so changed")
        if [c.node for c in rest] != [a.left, a.right] or any(
            c.before is not None or c.after is None or c.after.left != -1 or c.after.detached
            for c in rest
        ):
            raise fail(f"adds the two new leaves {a.left} and {a.right} and nothing else")
    if kind in ("prune", "merge_leaves"):
        if was_leaf or not is_leaf:
            raise fail(f"turns an inner node into a leaf, but node {head.node} is not so changed")
        if kind == "merge_leaves" and len(rest) != 2:
            raise fail(f"detaches the node's two leaves, but this one changes {len(rest)} nodes")
        for c in rest:
            if (
                c.before is None
                or c.after is None
                or c.before.detached
                or not c.after.detached
                or c.after.left != -1
            ):
                raise fail(f"only detaches the nodes below node {head.node}; node {c.node} is not")
    for key in ("action", "threshold", "feature"):  # the readable summary matches the states
        if kind.startswith("set_") and key in after and after[key] != getattr(a, key):
            raise fail(f"says {key} {_short(after[key])} but node {head.node} has {getattr(a, key)}")


@dataclass(frozen=True)
class TreeDiff:
    """Nodes that differ between two trees whose node ids correspond.

    A node is *added* when it is live (present and not detached) only in the new tree, *removed*
    when live only in the reference, and *changed* when live in both but different: leaf in one and
    inner in the other, a different action (leaves), or a different feature, threshold or child
    (inner nodes). Sample counts and the stored action of inner nodes are not compared.
    """

    added: tuple[int, ...]
    removed: tuple[int, ...]
    changed: tuple[int, ...]

    @property
    def n_plus(self) -> int:
        """N+: the number of nodes added, removed or changed."""
        return len(self.added) + len(self.removed) + len(self.changed)

    @property
    def nodes(self) -> tuple[int, ...]:
        """All node ids that differ, sorted."""
        return tuple(sorted(self.added + self.removed + self.changed))


def diff_trees(reference: DecisionTree, tree: DecisionTree) -> TreeDiff:
    """Compare ``tree`` with ``reference`` node by node (ids must correspond, see :class:`TreeDiff`).

    Use it on a tree and an edited copy of it (not compacted in between). Its N+ equals
    ``tree.n_plus(since=m)`` when ``reference`` is a copy taken at ``m = tree.mark()``.
    """
    n_ref, n_new = reference.node_count, tree.node_count
    m = min(n_ref, n_new)
    live_ref = np.zeros(max(n_ref, n_new), dtype=bool)
    live_new = np.zeros_like(live_ref)
    live_ref[:n_ref] = ~reference.detached
    live_new[:n_new] = ~tree.detached
    both = live_ref[:m] & live_new[:m]
    leaf_r, leaf_n = reference.left[:m] == -1, tree.left[:m] == -1
    differs = leaf_r != leaf_n
    leaves = leaf_r & leaf_n
    differs |= leaves & (reference.action[:m] != tree.action[:m])
    inner = ~leaf_r & ~leaf_n
    differs |= inner & (
        (reference.feature[:m] != tree.feature[:m])
        | (reference.threshold[:m] != tree.threshold[:m])
        | (reference.left[:m] != tree.left[:m])
        | (reference.right[:m] != tree.right[:m])
    )
    changed = np.flatnonzero(both & differs)
    added = np.flatnonzero(live_new & ~live_ref)
    removed = np.flatnonzero(live_ref & ~live_new)
    return TreeDiff(
        added=tuple(int(i) for i in added),
        removed=tuple(int(i) for i in removed),
        changed=tuple(int(i) for i in changed),
    )


def _short(value: Any, limit: int = 60) -> str:
    text = repr(value)
    return text if len(text) <= limit else text[: limit - 3] + "..."


def _is_int(value: Any) -> bool:
    return isinstance(value, numbers.Integral) and not isinstance(value, bool | np.bool_)


class TreeEditsMixin:
    """The editing methods of :class:`~msviper_gym.tree.DecisionTree` (see the module docstring)."""

    # provided by DecisionTree
    _feature: NDArray[np.int64]
    _threshold: NDArray[np.float64]
    _left: NDArray[np.int64]
    _right: NDArray[np.int64]
    _action: NDArray[np.int64]
    _n_node_samples: NDArray[np.int64]
    _detached: NDArray[np.bool_]
    _n_features: int
    _action_names: tuple[str, ...]
    _feature_names: tuple[str, ...]
    _log: list[EditRecord]

    def _changed(self) -> None:  # pragma: no cover - overridden by DecisionTree
        raise NotImplementedError

    def _structure(self) -> Structure:  # pragma: no cover - overridden by DecisionTree
        raise NotImplementedError

    def copy(self) -> DecisionTree:  # pragma: no cover - overridden by DecisionTree
        raise NotImplementedError

    # ------------------------------------------------------------------ argument checks
    def _check_node(self, node: Any, *, allow_detached: bool = False) -> int:
        n = int(self._feature.shape[0])
        if not _is_int(node):
            raise InvalidNodeError(
                f"node id must be an integer, got {type(node).__name__} {_short(node)}"
            )
        i = int(node)
        if not 0 <= i < n:
            raise InvalidNodeError(f"node {i} does not exist; node ids are in [0, {n})")
        if not allow_detached and self._detached[i]:
            raise InvalidNodeError(
                f"node {i} is detached (pruned from the tree); edit a node that is still in the tree"
            )
        return i

    def _check_leaf(self, node: Any, verb: str) -> int:
        i = self._check_node(node)
        if self._left[i] != -1:
            raise TreeEditError(
                f"cannot {verb} node {i}: it is an inner node (feature {int(self._feature[i])}); "
                "expected a leaf"
            )
        return i

    def _check_inner(self, node: Any, verb: str) -> int:
        i = self._check_node(node)
        if self._left[i] == -1:
            raise TreeEditError(f"cannot {verb} node {i}: it is a leaf; expected an inner node")
        return i

    def _check_action(self, action: Any, node: int) -> int:
        n = len(self._action_names)
        if not _is_int(action) or not 0 <= int(action) < n:
            raise TreeEditError(
                f"node {node}: action {_short(action)} is not an action id in [0, {n}) "
                f"({n} action names); call add_action(name) first to add a new action"
            )
        return int(action)

    def _check_feature(self, feature: Any, node: int) -> int:
        n = self._n_features
        if not _is_int(feature) or not 0 <= int(feature) < n:
            raise TreeEditError(
                f"node {node}: feature {_short(feature)} is not a feature index in [0, {n})"
            )
        return int(feature)

    def _check_threshold(self, threshold: Any, node: int) -> float:
        if not isinstance(threshold, numbers.Real) or isinstance(threshold, bool | np.bool_):
            raise TreeEditError(
                f"node {node}: threshold must be a real number, got {type(threshold).__name__} "
                f"{_short(threshold)}"
            )
        t = float(threshold)
        if not math.isfinite(t):
            raise TreeEditError(f"node {node}: threshold must be finite, got {t}")
        return t

    # ------------------------------------------------------------------ node state plumbing
    def node_state(self, node: int) -> NodeState:
        """Return everything stored about ``node`` (live or detached)."""
        i = self._check_node(node, allow_detached=True)
        return NodeState(
            int(self._feature[i]),
            float(self._threshold[i]),
            int(self._left[i]),
            int(self._right[i]),
            int(self._action[i]),
            int(self._n_node_samples[i]),
            bool(self._detached[i]),
        )

    def _write_states(self, states: Sequence[tuple[int, NodeState | None]]) -> None:
        """Write node states; ids past the end grow the arrays, ``None`` truncates trailing rows."""
        n = int(self._feature.shape[0])
        grow = [i for i, s in states if i >= n]
        drop = sorted(i for i, s in states if s is None)
        if grow:
            new_n = max(grow) + 1
            if sorted(grow) != list(range(n, new_n)):
                raise TreeEditError(f"new node ids {sorted(grow)} must continue the ids from {n}")
            extra = new_n - n
            self._feature = np.concatenate([self._feature, np.full(extra, -1, np.int64)])
            self._threshold = np.concatenate([self._threshold, np.zeros(extra, np.float64)])
            self._left = np.concatenate([self._left, np.full(extra, -1, np.int64)])
            self._right = np.concatenate([self._right, np.full(extra, -1, np.int64)])
            self._action = np.concatenate([self._action, np.zeros(extra, np.int64)])
            self._n_node_samples = np.concatenate([self._n_node_samples, np.zeros(extra, np.int64)])
            self._detached = np.concatenate([self._detached, np.zeros(extra, bool)])
            n = new_n
        if drop and drop != list(range(n - len(drop), n)):
            raise TreeEditError(f"only the last nodes can be removed, not {drop} of {n}")
        for i, s in states:
            if s is None:
                continue
            self._feature[i] = s.feature
            self._threshold[i] = s.threshold
            self._left[i] = s.left
            self._right[i] = s.right
            self._action[i] = s.action
            self._n_node_samples[i] = s.n_node_samples
            self._detached[i] = s.detached
        if drop:
            keep = n - len(drop)
            if keep < 1:
                raise TreeEditError("an edit cannot remove the root")
            self._feature = self._feature[:keep].copy()
            self._threshold = self._threshold[:keep].copy()
            self._left = self._left[:keep].copy()
            self._right = self._right[:keep].copy()
            self._action = self._action[:keep].copy()
            self._n_node_samples = self._n_node_samples[:keep].copy()
            self._detached = self._detached[:keep].copy()

    def _commit(
        self,
        kind: str,
        nodes: Iterable[int],
        before: dict[str, Any],
        after: dict[str, Any],
        new_states: Sequence[tuple[int, NodeState]],
    ) -> EditRecord:
        n = int(self._feature.shape[0])
        changes = tuple(
            NodeChange(i, self.node_state(i) if i < n else None, s) for i, s in new_states
        )
        self._write_states(new_states)
        record = EditRecord(kind, tuple(nodes), before, after, changes)
        self._log.append(record)
        self._changed()
        return record

    # ------------------------------------------------------------------ the edits
    def set_leaf_action(self, node: int, action: int) -> None:
        """Make leaf ``node`` return ``action``.

        Raises
        ------
        InvalidNodeError
            ``node`` is not a live node id.
        TreeEditError
            ``node`` is an inner node, or ``action`` is not an action id.
        """
        i = self._check_leaf(node, "set the action of")
        a = self._check_action(action, i)
        old = self.node_state(i)
        self._commit(
            "set_leaf_action",
            [i],
            {"action": old.action},
            {"action": a},
            [(i, old._replace(action=a))],
        )

    def set_threshold(self, node: int, threshold: float) -> None:
        """Move the split threshold of inner ``node`` (rows with ``x <= threshold`` go left).

        A threshold outside the node's box (see ``node_box``) leaves one child unreachable; that
        is allowed.
        """
        i = self._check_inner(node, "set the threshold of")
        t = self._check_threshold(threshold, i)
        old = self.node_state(i)
        self._commit(
            "set_threshold",
            [i],
            {"threshold": old.threshold},
            {"threshold": t},
            [(i, old._replace(threshold=t))],
        )

    def set_feature(self, node: int, feature: int, threshold: float | None = None) -> None:
        """Make inner ``node`` split on ``feature`` (and, when given, at ``threshold``)."""
        i = self._check_inner(node, "set the split feature of")
        f = self._check_feature(feature, i)
        old = self.node_state(i)
        t = old.threshold if threshold is None else self._check_threshold(threshold, i)
        self._commit(
            "set_feature",
            [i],
            {"feature": old.feature, "threshold": old.threshold},
            {"feature": f, "threshold": t},
            [(i, old._replace(feature=f, threshold=t))],
        )

    def split_leaf(
        self, node: int, *, feature: int, threshold: float, left_action: int, right_action: int
    ) -> tuple[int, int]:
        """Turn leaf ``node`` into a split on ``feature`` at ``threshold`` with two new leaves.

        Rows with ``x[feature] <= threshold`` reach the new left leaf (``left_action``), the others
        the new right leaf (``right_action``). The node keeps its old action as its stored
        majority (what a later prune restores). The new leaves get the next free ids.

        Returns
        -------
        (left, right):
            The ids of the two new leaves.
        """
        i = self._check_leaf(node, "split")
        f = self._check_feature(feature, i)
        t = self._check_threshold(threshold, i)
        la = self._check_action(left_action, i)
        ra = self._check_action(right_action, i)
        n = int(self._feature.shape[0])
        from msviper_gym.tree._checks import MAX_NODES

        if n + 2 > MAX_NODES:
            raise TreeEditError(f"cannot split node {i}: the tree would exceed {MAX_NODES} nodes")
        old = self.node_state(i)
        a, b = n, n + 1
        self._commit(
            "split_leaf",
            [i, a, b],
            {"action": old.action},
            {
                "feature": f,
                "threshold": t,
                "left": a,
                "right": b,
                "left_action": la,
                "right_action": ra,
            },
            [
                (i, old._replace(feature=f, threshold=t, left=a, right=b)),
                (a, NodeState(-1, 0.0, -1, -1, la, 0, False)),
                (b, NodeState(-1, 0.0, -1, -1, ra, 0, False)),
            ],
        )
        return a, b

    def _subtree(self, node: int) -> list[int]:
        """Ids of ``node`` and all its descendants, in preorder (iterative)."""
        out: list[int] = []
        stack = [node]
        left, right = self._left, self._right
        while stack:
            j = stack.pop()
            out.append(j)
            if left[j] != -1:
                stack.append(int(right[j]))
                stack.append(int(left[j]))
        return out

    def prune(self, node: int, action: int | None = None) -> tuple[int, ...]:
        """Replace the subtree under inner ``node`` by a leaf.

        The leaf returns ``action``, or by default the node's stored majority action (the class
        scikit-learn would predict there). The descendants are detached: their ids stay
        reserved (so other ids stay valid) until :meth:`compact`.

        Returns
        -------
        tuple of int
            The detached node ids.
        """
        i = self._check_inner(node, "prune")
        old = self.node_state(i)
        a = old.action if action is None else self._check_action(action, i)
        below = self._subtree(i)[1:]
        states: list[tuple[int, NodeState]] = [
            (i, old._replace(feature=-1, threshold=0.0, left=-1, right=-1, action=a))
        ]
        for j in below:
            s = self.node_state(j)
            states.append(
                (j, s._replace(feature=-1, threshold=0.0, left=-1, right=-1, detached=True))
            )
        self._commit(
            "prune",
            [i, *below],
            {"feature": old.feature, "threshold": old.threshold, "subtree_size": len(below) + 1},
            {"action": a, "detached": below},
            states,
        )
        return tuple(below)

    def merge_leaves(self, node: int) -> tuple[int, int]:
        """Merge the two leaf children of ``node`` when they return the same action.

        ``node`` becomes a leaf with that action; the children are detached.

        Returns
        -------
        (left, right):
            The detached children.
        """
        i = self._check_inner(node, "merge the children of")
        a, b = int(self._left[i]), int(self._right[i])
        if self._left[a] != -1 or self._left[b] != -1:
            raise TreeEditError(
                f"cannot merge the children of node {i}: children {a} and {b} must both be leaves"
            )
        if self._action[a] != self._action[b]:
            raise TreeEditError(
                f"cannot merge the children of node {i}: leaf {a} returns action "
                f"{int(self._action[a])} and leaf {b} action {int(self._action[b])}; merging "
                "needs equal actions (use prune to force one)"
            )
        act = int(self._action[a])
        old = self.node_state(i)
        sa, sb = self.node_state(a), self.node_state(b)
        self._commit(
            "merge_leaves",
            [i, a, b],
            {"left": a, "right": b, "action": act},
            {"action": act},
            [
                (i, old._replace(feature=-1, threshold=0.0, left=-1, right=-1, action=act)),
                (a, sa._replace(detached=True)),
                (b, sb._replace(detached=True)),
            ],
        )
        return a, b

    def simplify(self) -> int:
        """Merge sibling leaves with equal actions until no such pair is left.

        The tree's predictions do not change. Returns the number of merges (one log record each).
        """
        merges = 0
        while True:
            order = self._structure().order
            done = 0
            for node in order[::-1]:  # children before their parents
                a = self._left[node]
                if a == -1:
                    continue
                b = self._right[node]
                if (
                    self._left[a] == -1
                    and self._left[b] == -1
                    and self._action[a] == self._action[b]
                ):
                    self.merge_leaves(int(node))
                    done += 1
            merges += done
            if not done:
                return merges

    def add_action(self, name: str) -> int:
        """Append an action called ``name`` to ``action_names`` and return its id."""
        from msviper_gym.tree._checks import MAX_ACTIONS

        if not isinstance(name, str):
            raise TreeEditError(f"action name must be a string, got {type(name).__name__}")
        n = len(self._action_names)
        if n >= MAX_ACTIONS:
            raise TreeEditError(f"cannot add action {name!r}: already {n} actions")
        self._action_names = (*self._action_names, name)
        self._log.append(
            EditRecord("add_action", (), {"n_actions": n}, {"n_actions": n + 1, "name": name})
        )
        self._changed()
        return n

    def compact(self) -> NDArray[np.int64]:
        """Drop the detached rows and renumber the remaining nodes (keeping their order).

        Returns
        -------
        remap : ndarray of int64, shape (old node_count,)
            ``remap[old_id]`` is the new id, ``-1`` for dropped nodes. Ids held from before are
            invalid afterwards; measure N+ first, because the log cannot be replayed across a
            compaction. Nothing is logged when there is nothing to drop.
        """
        n = int(self._feature.shape[0])
        live = ~self._detached
        remap = np.full(n, -1, dtype=np.int64)
        remap[live] = np.arange(int(live.sum()), dtype=np.int64)
        if live.all():
            return remap

        def child(c: NDArray[np.int64]) -> NDArray[np.int64]:
            c = c[live]
            return np.where(c >= 0, remap[np.maximum(c, 0)], -1)

        self._left, self._right = child(self._left), child(self._right)
        self._feature = self._feature[live].copy()
        self._threshold = self._threshold[live].copy()
        self._action = self._action[live].copy()
        self._n_node_samples = self._n_node_samples[live].copy()
        self._detached = np.zeros(int(live.sum()), dtype=bool)
        self._log.append(
            EditRecord(
                "compact",
                (),
                {"node_count": n},
                {"node_count": int(live.sum()), "remap": remap.tolist()},
            )
        )
        self._changed()
        return remap

    # ------------------------------------------------------------------ the log
    @property
    def edit_log(self) -> tuple[EditRecord, ...]:
        """The edits made since the tree was built (or as loaded from its file), oldest first."""
        return tuple(self._log)

    def mark(self) -> int:
        """Return a reference point for :meth:`n_plus` and :meth:`reference` (the log length)."""
        return len(self._log)

    def _check_mark(self, since: Any) -> int:
        n = len(self._log)
        if not _is_int(since) or not 0 <= int(since) <= n:
            raise TreeEditError(f"mark {_short(since)} is not a position in the edit log [0, {n}]")
        since = int(since)
        for k in range(since, n):
            if self._log[k].kind == "compact":
                raise TreeEditError(
                    f"edit-log record {k} is a compact(): node ids changed there, so the tree "
                    f"cannot be compared with its state at mark {since}; measure N+ before "
                    "compacting (or mark after it)"
                )
        return since

    def undo(self) -> EditRecord:
        """Revert the last edit, remove it from the log and return it.

        Raises
        ------
        TreeEditError
            The log is empty, the last record is a ``compact`` (not reversible), or the record
            does not match the tree (a corrupted log).
        """
        if not self._log:
            raise TreeEditError("nothing to undo: the edit log is empty")
        k = len(self._log) - 1
        rec = self._log[k]
        if rec.kind == "compact":
            raise TreeEditError(f"edit-log record {k} is a compact(), which cannot be undone")
        if rec.kind == "add_action":
            n = len(self._action_names)
            if rec.after.get("n_actions") != n or rec.before.get("n_actions") != n - 1:
                raise TreeEditError(
                    f"edit-log record {k} (add_action) expects {rec.after.get('n_actions')} "
                    f"actions, the tree has {n}"
                )
            if (self._action == n - 1).any():
                node = int(np.flatnonzero(self._action == n - 1)[0])
                raise TreeEditError(
                    f"cannot undo add_action: node {node} uses action {n - 1} ({rec.after.get('name')!r})"
                )
            self._action_names = self._action_names[:-1]
        else:
            n = int(self._feature.shape[0])
            for c in rec.changes:
                now = self.node_state(c.node) if c.node < n else None
                if now != c.after:
                    raise TreeEditError(
                        f"edit-log record {k} ({rec.kind}) does not match the tree: it left node "
                        f"{c.node} as {c.after}, but the node is {now}"
                    )
            self._write_states([(c.node, c.before) for c in rec.changes])
        self._log.pop()
        self._changed()
        return rec

    def reference(self, since: int = 0) -> DecisionTree:
        """Return a copy of the tree as it was at mark ``since`` (by undoing later edits on a copy).

        ``since=0`` gives the tree as first built (or as the log in its file starts).
        """
        since = self._check_mark(since)
        ref = self.copy()
        ref._undo_to(since)
        return ref

    def _undo_to(self, since: int) -> None:
        """Undo every record after mark ``since``, in time linear in the records' size.

        What :meth:`undo` does record by record (with the same checks and messages), but rows are
        written in place and rows a record added are dropped by one slice at the end, instead of
        copying every node array once per record.
        """
        log = self._log
        if len(log) <= since:
            return
        names = ("_feature", "_threshold", "_left", "_right", "_action", "_n_node_samples",
                 "_detached")
        feature, threshold, left, right, action, samples, detached = (
            getattr(self, name) for name in names
        )
        n = int(feature.shape[0])
        n_actions = len(self._action_names)
        # How many rows use each action id: what undoing an add_action must find at zero.
        uses = np.bincount(np.clip(action, 0, None), minlength=n_actions)

        def state(i: int) -> NodeState:
            return NodeState(int(feature[i]), float(threshold[i]), int(left[i]), int(right[i]),
                             int(action[i]), int(samples[i]), bool(detached[i]))

        for k in range(len(log) - 1, since - 1, -1):
            rec = log[k]
            if rec.kind == "compact":
                raise TreeEditError(f"edit-log record {k} is a compact(), which cannot be undone")
            if rec.kind == "add_action":
                if rec.after.get("n_actions") != n_actions or rec.before.get("n_actions") != (
                    n_actions - 1
                ):
                    raise TreeEditError(
                        f"edit-log record {k} (add_action) expects {rec.after.get('n_actions')} "
                        f"actions, the tree has {n_actions}"
                    )
                if n_actions - 1 < uses.shape[0] and uses[n_actions - 1]:
                    node = int(np.flatnonzero(action[:n] == n_actions - 1)[0])
                    raise TreeEditError(
                        f"cannot undo add_action: node {node} uses action {n_actions - 1} "
                        f"({rec.after.get('name')!r})"
                    )
                n_actions -= 1
                continue
            for c in rec.changes:
                now = state(c.node) if c.node < n else None
                if now != c.after:
                    raise TreeEditError(
                        f"edit-log record {k} ({rec.kind}) does not match the tree: it left node "
                        f"{c.node} as {c.after}, but the node is {now}"
                    )
            drop = sorted(c.node for c in rec.changes if c.before is None)
            if drop and drop != list(range(n - len(drop), n)):
                raise TreeEditError(f"only the last nodes can be removed, not {drop} of {n}")
            for c in rec.changes:
                b = c.before
                if b is None:
                    continue
                if c.node >= n:
                    raise TreeEditError(
                        f"edit-log record {k} ({rec.kind}) does not match the tree: node {c.node} "
                        f"did not exist after it but existed before"
                    )
                if not 0 <= b.action < uses.shape[0]:
                    raise TreeEditError(
                        f"edit-log record {k} ({rec.kind}): node {c.node} had action {b.action}, "
                        f"not an action id in [0, {uses.shape[0]})"
                    )
                uses[action[c.node]] -= 1
                uses[b.action] += 1
                feature[c.node], threshold[c.node] = b.feature, b.threshold
                left[c.node], right[c.node], action[c.node] = b.left, b.right, b.action
                samples[c.node], detached[c.node] = b.n_node_samples, b.detached
            if drop:
                if n - len(drop) < 1:
                    raise TreeEditError("an edit cannot remove the root")
                for i in drop:
                    uses[action[i]] -= 1
                n -= len(drop)
        for name, arr in zip(names, (feature, threshold, left, right, action, samples, detached),
                             strict=True):
            setattr(self, name, arr[:n].copy() if arr.shape[0] != n else arr)
        self._action_names = self._action_names[:n_actions]
        del log[since:]
        self._changed()

    def n_plus(self, since: int = 0) -> int:
        """N+: nodes added, removed or changed since mark ``since`` (net of reverted edits).

        Equal to ``diff_trees(tree_at_mark, tree).n_plus``; see :class:`TreeDiff` for what counts.
        """
        return diff_trees(self.reference(since), self).n_plus  # type: ignore[arg-type]

    def diff(self, reference: DecisionTree) -> TreeDiff:
        """Compare this tree with ``reference`` (node ids must correspond); see :func:`diff_trees`."""
        return diff_trees(reference, self)  # type: ignore[arg-type]

    def edited_nodes(self, since: int = 0) -> tuple[int, ...]:
        """Every node id some edit since mark ``since`` touched (gross, including reverted ones)."""
        since = self._check_mark(since)
        return tuple(sorted({i for rec in self._log[since:] for i in rec.nodes}))


def parse_records(values: Any, where: str) -> list[EditRecord]:
    """Parse a JSON edit log."""
    if not isinstance(values, list):
        raise TreeFormatError(f"{where} must be a list of edit records, got {_short(values)}")
    return [EditRecord.from_json(v, f"{where}[{k}]") for k, v in enumerate(values)]
