"""Structural checks shared by :meth:`DecisionTree.validate` and the JSON loader.

Every check is iterative (no recursion, so no ``RecursionError`` on deep trees or deep JSON) and
raises the error class it is given, naming the node at fault.
"""

from __future__ import annotations

import json
import math
from collections.abc import Sequence
from typing import Any, NamedTuple

import numpy as np
from numpy.typing import NDArray

from msviper_gym.errors import short_repr
from msviper_gym.tree import _kernels
from msviper_gym.tree.errors import TreeError

__all__ = [
    "MAX_ACTIONS",
    "MAX_FEATURES",
    "MAX_JSON_DEPTH",
    "MAX_METADATA_CHARS",
    "MAX_NAME_CHARS",
    "MAX_NODES",
    "Structure",
    "check_action_names",
    "check_feature_names",
    "check_layout",
    "check_metadata",
    "check_structure",
    "jsonable",
]

#: Largest number of node rows a tree may have (also the cap the loader enforces).
MAX_NODES = 10_000_000
#: Largest observation length a tree may have.
MAX_FEATURES = 10_000_000
#: Largest number of actions.
MAX_ACTIONS = 1_000_000
#: Deepest nesting of lists/dicts accepted inside ``metadata`` and ``layout``.
MAX_JSON_DEPTH = 64
#: Longest feature or action name, in characters.
MAX_NAME_CHARS = 1000
#: Largest ``metadata``, in characters of its JSON (a tree's notes, not a data store).
MAX_METADATA_CHARS = 1 << 20


class Structure(NamedTuple):
    """What a successful structural check learns about a tree, cached by the tree."""

    order: NDArray[np.int64]  # live node ids in depth-first preorder, left child first
    parent: NDArray[np.int64]  # parent id, -1 for the root and for detached nodes
    depth: NDArray[np.int64]  # depth from the root (root 0), -1 for detached nodes


def _first(mask: NDArray[np.bool_]) -> int:
    return int(np.flatnonzero(mask)[0])


def check_structure(
    *,
    feature: NDArray[np.int64],
    threshold: NDArray[np.float64],
    left: NDArray[np.int64],
    right: NDArray[np.int64],
    action: NDArray[np.int64],
    n_node_samples: NDArray[np.int64],
    detached: NDArray[np.bool_],
    n_features: int,
    n_actions: int,
    error: type[TreeError],
) -> Structure:
    """Check the node arrays of a tree and return its traversal order, parents and depths.

    Rules: all arrays have one row per node (1 to :data:`MAX_NODES` rows); node 0 is the root;
    a node has two children or none (``-1``/``-1``); inner nodes split on a feature in
    ``[0, n_features)`` at a finite threshold; leaves carry feature ``-1``; every action is in
    ``[0, n_actions)``; sample counts are non-negative; every node except the root has exactly one
    parent (no cycles, no node shared by two branches); every node is reachable from the root,
    except nodes marked detached, which must be unreachable and childless.

    Raises
    ------
    error
        The first rule broken, naming the node.
    """
    arrays = {
        "feature": feature,
        "threshold": threshold,
        "left": left,
        "right": right,
        "action": action,
        "n_node_samples": n_node_samples,
        "detached": detached,
    }
    lengths = {name: int(a.shape[0]) for name, a in arrays.items()}
    n = lengths["feature"]
    if len(set(lengths.values())) != 1:
        raise error(f"node arrays differ in length: {lengths}; expected one entry per node in each")
    if n < 1:
        raise error("the tree has no nodes; expected at least the root (node 0)")
    if n > MAX_NODES:
        raise error(f"the tree has {n} nodes; at most {MAX_NODES} are supported")
    if not 0 <= n_features <= MAX_FEATURES:
        raise error(f"n_features is {n_features}; expected an integer in [0, {MAX_FEATURES}]")
    for name, child in (("left", left), ("right", right)):
        bad = (child < -1) | (child >= n)
        if bad.any():
            i = _first(bad)
            raise error(
                f"node {i}: {name} child {int(child[i])} is out of range; expected -1 (leaf) "
                f"or a node id in [0, {n})"
            )
    leaf = left == -1
    one_child = leaf != (right == -1)
    if one_child.any():
        i = _first(one_child)
        raise error(
            f"node {i} has one child (left={int(left[i])}, right={int(right[i])}); a node has "
            "two children or none (-1, -1)"
        )
    inner = ~leaf
    bad = inner & detached
    if bad.any():
        i = _first(bad)
        raise error(
            f"node {i} is marked detached but still has children; detached nodes are leaves"
        )
    bad = inner & (feature == -1)
    if bad.any():
        i = _first(bad)
        raise error(
            f"inner node {i} has the leaf feature -1; an inner node splits on a feature in "
            f"[0, {n_features})"
        )
    bad = inner & ((feature < 0) | (feature >= n_features))
    if bad.any():
        i = _first(bad)
        raise error(
            f"inner node {i} splits on feature {int(feature[i])}, out of range; expected a "
            f"feature index in [0, {n_features})"
        )
    bad = leaf & (feature != -1)
    if bad.any():
        i = _first(bad)
        raise error(f"leaf node {i} has feature {int(feature[i])}; leaves carry feature -1")
    bad = ~np.isfinite(threshold)
    if bad.any():
        i = _first(bad)
        raise error(f"node {i} has threshold {float(threshold[i])}; thresholds must be finite")
    bad = (action < 0) | (action >= n_actions)
    if bad.any():
        i = _first(bad)
        raise error(
            f"node {i} has action {int(action[i])}, out of range; expected an action id in "
            f"[0, {n_actions}) (there are {n_actions} action names)"
        )
    bad = n_node_samples < 0
    if bad.any():
        i = _first(bad)
        raise error(f"node {i} has n_node_samples {int(n_node_samples[i])}; expected >= 0")

    children = np.concatenate([left[inner], right[inner]])
    parents = np.concatenate([np.flatnonzero(inner), np.flatnonzero(inner)])
    indegree = np.bincount(children, minlength=n)
    if indegree[0]:
        p = int(parents[np.flatnonzero(children == 0)[0]])
        raise error(f"node 0 (the root) is a child of node {p}: the tree has a cycle")
    if (indegree > 1).any():
        c = _first(indegree > 1)
        ps = sorted(int(p) for p in parents[children == c])
        raise error(
            f"node {c} is a child of several nodes {ps}; a tree node has exactly one parent "
            "(the file describes a graph with shared or cyclic branches)"
        )

    order = np.empty(n, dtype=np.int64)
    parent = np.full(n, -1, dtype=np.int64)
    depth = np.full(n, -1, dtype=np.int64)
    count, bad_child, bad_parent = _kernels.preorder(left, right, order, parent, depth)
    if bad_child != -1:  # pragma: no cover - the in-degree checks above already catch this
        raise error(f"node {int(bad_child)} is reached twice (again from node {int(bad_parent)})")
    reached = depth != -1
    bad = ~reached & ~detached
    if bad.any():
        i = _first(bad)
        raise error(
            f"node {i} is unreachable from the root and not marked detached; unreachable nodes "
            "must be listed as detached (compact() removes them)"
        )
    bad = reached & detached
    if bad.any():
        i = _first(bad)
        raise error(
            f"node {i} is marked detached but is reachable from the root (child of node "
            f"{int(parent[i])})"
        )
    return Structure(order=order[: int(count)].copy(), parent=parent, depth=depth)


def check_feature_names(names: Any, n_features: int, error: type[TreeError]) -> tuple[str, ...]:
    """Return ``names`` as a tuple of ``n_features`` strings, or raise ``error``."""
    if isinstance(names, (str, bytes)) or not isinstance(names, Sequence | np.ndarray):
        raise error(f"feature_names must be a list of strings, got {type(names).__name__}")
    names = tuple(names)
    if len(names) != n_features:
        raise error(
            f"got {len(names)} feature names for n_features={n_features}; expected one name per "
            "feature"
        )
    _check_names(names, "feature_names", error)
    return tuple(str(name) for name in names)


def _check_names(names: tuple[Any, ...], what: str, error: type[TreeError]) -> None:
    for i, name in enumerate(names):
        if not isinstance(name, str):
            raise error(
                f"{what}[{i}] is {type(name).__name__} {short_repr(name, 60)}; expected a string"
            )
        if len(name) > MAX_NAME_CHARS:
            raise error(
                f"{what}[{i}] is {len(name)} characters long; names are at most "
                f"{MAX_NAME_CHARS}"
            )


def check_action_names(names: Any, error: type[TreeError]) -> tuple[str, ...]:
    """Return ``names`` as a tuple of 1 to :data:`MAX_ACTIONS` strings, or raise ``error``."""
    if isinstance(names, (str, bytes)) or not isinstance(names, Sequence | np.ndarray):
        raise error(f"action_names must be a list of strings, got {type(names).__name__}")
    names = tuple(names)
    if not 1 <= len(names) <= MAX_ACTIONS:
        raise error(f"got {len(names)} action names; expected 1 to {MAX_ACTIONS}")
    _check_names(names, "action_names", error)
    return tuple(str(name) for name in names)


def check_layout(
    layout: Any, n_features: int, error: type[TreeError]
) -> list[dict[str, Any]] | None:
    """Return a JSON-safe copy of a feature layout (``None`` or one dict per feature)."""
    if layout is None:
        return None
    if not isinstance(layout, list | tuple):
        raise error(
            f"layout must be a list of per-feature dicts or None, got {type(layout).__name__}"
        )
    if len(layout) != n_features:
        raise error(
            f"layout has {len(layout)} records for n_features={n_features}; expected one record "
            "per feature"
        )
    for i, rec in enumerate(layout):
        if not isinstance(rec, dict):
            raise error(f"layout[{i}] is {type(rec).__name__}; expected a dict")
    out = jsonable(list(layout), "layout", error)
    assert isinstance(out, list)
    from msviper_gym.layout import FeatureLayout, FeatureLayoutError

    try:  # each record as FeatureLayout reads it: names unique, groups, fields typed
        FeatureLayout.from_list(out)
    except FeatureLayoutError as exc:
        raise error(f"layout: {short_repr(str(exc), 300)[1:-1]}") from None
    return out


def check_metadata(metadata: Any, where: str, error: type[TreeError]) -> dict[str, Any]:
    """Return a JSON-safe copy of ``metadata`` (a dict of at most :data:`MAX_METADATA_CHARS`
    characters of JSON), or raise ``error``."""
    if not isinstance(metadata, dict):
        raise error(f"{where} must be an object, got {type(metadata).__name__}")
    out = jsonable(metadata, where, error)
    size = len(json.dumps(out, separators=(",", ":")))
    if size > MAX_METADATA_CHARS:
        raise error(
            f"{where} is {size} characters of JSON; at most {MAX_METADATA_CHARS} are accepted "
            "(keep data sets and logs in files of their own)"
        )
    return out


_PLAIN = (int, str, bool, type(None))


def jsonable(value: Any, where: str, error: type[TreeError]) -> Any:
    """Return a copy of ``value`` made of plain JSON types, or raise ``error`` naming the path.

    Accepts dicts with string keys, lists and tuples (copied as lists), strings, booleans,
    ``None``, integers and finite floats; numpy scalars become their Python values. Nesting
    deeper than :data:`MAX_JSON_DEPTH` is refused. The walk uses an explicit stack.
    """

    def leaf(v: Any, path: str) -> Any:
        if isinstance(v, np.generic) and not isinstance(v, np.void):
            v = v.item()
        if v is None or isinstance(v, bool | str):
            return v
        if isinstance(v, int):
            return int(v)
        if isinstance(v, float):
            if not math.isfinite(v):
                raise error(f"{path} is {v}; JSON values must be finite numbers")
            return float(v)
        raise error(
            f"{path} is a {type(v).__name__}; expected a JSON value (dict with string keys, list, "
            "str, int, finite float, bool or None)"
        )

    def container(v: Any) -> Any:
        if isinstance(v, dict):
            return {}
        if isinstance(v, list | tuple):
            return []
        return None

    if type(value) is dict and all(
        type(k) is str and (type(v) in _PLAIN or (type(v) is float and math.isfinite(v)))
        for k, v in value.items()
    ):  # the common flat case (edit records, small metadata), without the walk
        return dict(value)
    root = container(value)
    if root is None:
        return leaf(value, where)
    stack: list[tuple[Any, Any, str, int]] = [(value, root, where, 1)]
    while stack:
        src, dst, path, depth = stack.pop()
        if depth > MAX_JSON_DEPTH:
            raise error(f"{path} is nested more than {MAX_JSON_DEPTH} levels deep")
        if isinstance(src, dict):
            items: Any = src.items()
            for k, v in items:
                if not isinstance(k, str):
                    raise error(
                        f"{path} has a key {short_repr(k, 60)} of type {type(k).__name__}; keys "
                        "must be str"
                    )
                sub = container(v)
                p = f"{path}[{short_repr(k, 60)}]"
                if sub is None:
                    dst[k] = leaf(v, p)
                else:
                    dst[k] = sub
                    stack.append((v, sub, p, depth + 1))
        else:
            for i, v in enumerate(src):
                sub = container(v)
                p = f"{path}[{i}]"
                if sub is None:
                    dst.append(leaf(v, p))
                else:
                    dst.append(sub)
                    stack.append((v, sub, p, depth + 1))
    return root
