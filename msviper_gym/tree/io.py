"""Saving and loading trees as versioned JSON (never pickle).

A tree file is one JSON object::

    {
      "format": "msviper-gym/tree",
      "version": 1,
      "n_features": 213,
      "node_count": 401,
      "feature_names": ["grid[0,0,0]", ...],
      "action_names": ["0", ...],
      "layout": [{"name": ..., "group": ...}, ...] or null,
      "metadata": {...},
      "nodes": {"feature": [...], "threshold": [...], "left": [...], "right": [...],
                "action": [...], "n_node_samples": [...]},
      "detached": [ids of detached rows],
      "edit_log": [{"kind": ..., "nodes": [...], "before": {...}, "after": {...},
                    "changes": [...]}, ...]
    }

Thresholds are written with Python's shortest round-trip float repr, so they load bit for bit.
Nodes that are unreachable from the root are allowed only when listed in ``detached`` (rows an
edit pruned, kept so node ids stay stable); anything else unreachable is an error.

Loading checks everything before building the tree, and any problem raises
:class:`~msviper_gym.tree.errors.TreeFormatError` naming it (and the node): a file over the size
cap, bytes that are not UTF-8, malformed or truncated JSON, JSON nested too deeply, a wrong format
name or unsupported version, missing, unknown or mistyped keys, declared sizes over the caps or
not matching the arrays, child ids out of range, cycles, nodes with two parents, unreachable
nodes, non-finite thresholds, features or actions out of range, feature names not matching
``n_features``, and an edit log that does not replay onto the tree. Every walk is iterative.
"""

from __future__ import annotations

import json
import os
import tempfile
from typing import Any

import numpy as np
from numpy.typing import NDArray

from msviper_gym.errors import short_repr
from msviper_gym.tree._checks import (
    MAX_FEATURES,
    MAX_NODES,
    check_action_names,
    check_feature_names,
    check_layout,
    check_metadata,
    jsonable,
)
from msviper_gym.tree.core import DecisionTree
from msviper_gym.tree.edits import parse_records
from msviper_gym.tree.errors import TreeEditError, TreeFormatError, TreeStructureError

__all__ = [
    "DEFAULT_MAX_BYTES",
    "FORMAT",
    "SUPPORTED_VERSIONS",
    "VERSION",
    "load_tree",
    "save_tree",
    "tree_from_dict",
    "tree_to_dict",
]

#: The ``format`` field of every tree file.
FORMAT = "msviper-gym/tree"
#: The version this code writes.
VERSION = 1
#: The versions this code reads.
SUPPORTED_VERSIONS = (1,)
#: Files larger than this are refused by :func:`load_tree` unless ``max_bytes`` says otherwise.
DEFAULT_MAX_BYTES = 1 << 30

_KEYS = (
    "format",
    "version",
    "n_features",
    "node_count",
    "feature_names",
    "action_names",
    "layout",
    "metadata",
    "nodes",
    "detached",
    "edit_log",
)
_INT_ARRAYS = ("feature", "left", "right", "action", "n_node_samples")
_NODE_KEYS = ("feature", "threshold", "left", "right", "action", "n_node_samples")


def tree_to_dict(tree: DecisionTree) -> dict[str, Any]:
    """Return ``tree`` as plain JSON data in the current format (validating it first).

    Raises
    ------
    TreeStructureError
        The tree is invalid, or its metadata or layout is not JSON data.
    """
    tree.validate()
    return {
        "format": FORMAT,
        "version": VERSION,
        "n_features": tree.n_features,
        "node_count": tree.node_count,
        "feature_names": list(tree.feature_names),
        "action_names": list(tree.action_names),
        "layout": jsonable(tree.layout, "layout", TreeStructureError),
        "metadata": check_metadata(tree.metadata, "metadata", TreeStructureError),
        "nodes": {
            "feature": tree.feature.tolist(),
            "threshold": tree.threshold.tolist(),
            "left": tree.left.tolist(),
            "right": tree.right.tolist(),
            "action": tree.action.tolist(),
            "n_node_samples": tree.n_node_samples.tolist(),
        },
        "detached": np.flatnonzero(tree.detached).tolist(),
        "edit_log": [rec.to_json() for rec in tree.edit_log],
    }


def _dump(value: Any) -> str:
    return json.dumps(value, allow_nan=False, separators=(", ", ": "))


def _dumps(data: dict[str, Any]) -> str:
    """Serialise tree data with one line per field, node array and log record (diff-friendly)."""
    parts = []
    for key, value in data.items():
        if key == "nodes":
            rows = [f"    {_dump(k)}: {_dump(v)}" for k, v in value.items()]
            parts.append(f"  {_dump(key)}: {{\n" + ",\n".join(rows) + "\n  }")
        elif key == "edit_log" and value:
            rows = [f"    {_dump(rec)}" for rec in value]
            parts.append(f"  {_dump(key)}: [\n" + ",\n".join(rows) + "\n  ]")
        else:
            parts.append(f"  {_dump(key)}: {_dump(value)}")
    return "{\n" + ",\n".join(parts) + "\n}\n"


def save_tree(tree: DecisionTree, path: str | os.PathLike[str]) -> None:
    """Write ``tree`` to ``path`` as versioned JSON.

    The file is written to a temporary name beside ``path`` and renamed into place, so a crash
    never leaves half a file. The tree is validated first (:class:`TreeStructureError`).
    """
    text = _dumps(tree_to_dict(tree))
    path = os.fspath(path)
    folder = os.path.dirname(os.path.abspath(path))
    mode = os.stat(path).st_mode & 0o777 if os.path.exists(path) else 0o644
    fd, tmp = tempfile.mkstemp(prefix=".tree-", suffix=".json.tmp", dir=folder)
    try:
        with os.fdopen(fd, "w", encoding="utf-8") as fh:
            fh.write(text)
        os.chmod(tmp, mode)  # mkstemp makes the file private; give it ordinary permissions
        os.replace(tmp, path)
    except BaseException:
        if os.path.exists(tmp):
            os.unlink(tmp)
        raise


def load_tree(
    path: str | os.PathLike[str],
    *,
    max_bytes: int | None = None,
    cls: type[DecisionTree] = DecisionTree,
) -> DecisionTree:
    """Read a tree written by :func:`save_tree`.

    Parameters
    ----------
    path:
        The file.
    max_bytes:
        Refuse files larger than this (default :data:`DEFAULT_MAX_BYTES`, 1 GiB).
    cls:
        The class to build (a subclass of :class:`DecisionTree`).

    Raises
    ------
    TreeFormatError
        Anything wrong with the content (see the module docstring).
    OSError
        The file cannot be read.
    """
    limit = DEFAULT_MAX_BYTES if max_bytes is None else int(max_bytes)
    source = os.fspath(path)
    with open(source, "rb") as fh:
        raw = fh.read(limit + 1)
    if len(raw) > limit:
        raise TreeFormatError(
            f"{source}: the file is larger than {limit} bytes; refusing to load it "
            "(pass max_bytes= to allow more)"
        )
    try:
        text = raw.decode("utf-8")
    except UnicodeDecodeError as exc:
        raise TreeFormatError(f"{source}: not a UTF-8 text file ({exc})") from exc
    return tree_from_dict(loads(text, source), cls=cls, source=source)


def _reject_constant(name: str) -> None:
    raise TreeFormatError(f"the file holds the JSON constant {name}; numbers must be finite")


def _no_duplicates(pairs: list[tuple[str, Any]]) -> dict[str, Any]:
    out = dict(pairs)
    if len(out) != len(pairs):
        seen: set[str] = set()
        for k, _ in pairs:
            if k in seen:
                raise TreeFormatError(f"the key {short_repr(k)} appears twice in one JSON object")
            seen.add(k)
    return out


def loads(text: str, source: str = "tree data") -> Any:
    """Parse JSON text, turning every parse failure into :class:`TreeFormatError`."""
    try:
        return json.loads(text, parse_constant=_reject_constant, object_pairs_hook=_no_duplicates)
    except TreeFormatError as exc:
        raise TreeFormatError(f"{source}: {exc}") from None
    except json.JSONDecodeError as exc:
        ends = exc.pos >= len(text.rstrip()) or exc.msg.startswith("Unterminated string")
        hint = " (the file looks truncated)" if ends else ""
        raise TreeFormatError(
            f"{source}: malformed JSON at line {exc.lineno} column {exc.colno}: {exc.msg}{hint}"
        ) from None
    except RecursionError:
        raise TreeFormatError(f"{source}: the JSON is nested too deeply") from None
    except (ValueError, OverflowError) as exc:  # e.g. an integer with too many digits
        raise TreeFormatError(f"{source}: unreadable JSON value: {exc}") from None


def _int(data: dict[str, Any], key: str, lo: int, hi: int, source: str) -> int:
    v = data[key]
    if type(v) is not int or not lo <= v <= hi:
        raise TreeFormatError(f"{source}: {key} must be an integer in [{lo}, {hi}], got {v!r:.60}")
    return v


def _int_list(values: Any, name: str, n: int, source: str) -> NDArray[np.int64]:
    if not isinstance(values, list):
        raise TreeFormatError(f"{source}: nodes.{name} must be a list, got {type(values).__name__}")
    if len(values) != n:
        raise TreeFormatError(
            f"{source}: nodes.{name} has {len(values)} entries; node_count says {n}"
        )
    if not set(map(type, values)) <= {int}:
        i = next(k for k, v in enumerate(values) if type(v) is not int)
        raise TreeFormatError(
            f"{source}: node {i}: {name} is {values[i]!r:.60}; expected an integer"
        )
    try:
        return np.array(values, dtype=np.int64)
    except OverflowError:
        i = next(k for k, v in enumerate(values) if not -(2**63) <= v < 2**63)
        raise TreeFormatError(f"{source}: node {i}: {name} {values[i]} is out of range") from None


def _float_list(values: Any, name: str, n: int, source: str) -> NDArray[np.float64]:
    if not isinstance(values, list):
        raise TreeFormatError(f"{source}: nodes.{name} must be a list, got {type(values).__name__}")
    if len(values) != n:
        raise TreeFormatError(
            f"{source}: nodes.{name} has {len(values)} entries; node_count says {n}"
        )
    if not set(map(type, values)) <= {int, float}:
        i = next(k for k, v in enumerate(values) if type(v) not in (int, float))
        raise TreeFormatError(f"{source}: node {i}: {name} is {values[i]!r:.60}; expected a number")
    try:
        a = np.array(values, dtype=np.float64)
    except OverflowError:
        a = np.array([float(v) if abs(v) < 1e308 else np.inf for v in values], dtype=np.float64)
    bad = ~np.isfinite(a)
    if bad.any():
        i = int(np.flatnonzero(bad)[0])
        raise TreeFormatError(
            f"{source}: node {i} has {name} {values[i]!r:.60}; thresholds must be finite"
        )
    return a


def tree_from_dict(
    data: Any, *, cls: type[DecisionTree] = DecisionTree, source: str = "tree data"
) -> DecisionTree:
    """Build a tree from :func:`tree_to_dict` data, checking everything first.

    Raises
    ------
    TreeFormatError
        The data is not a valid tree of a supported version (see the module docstring).
    """
    if not isinstance(data, dict):
        raise TreeFormatError(f"{source}: expected a JSON object, got {type(data).__name__}")
    if data.get("format") != FORMAT:
        raise TreeFormatError(
            f"{source}: not an msviper-gym tree: format is {data.get('format')!r:.60}; expected "
            f"{FORMAT!r}"
        )
    version = data.get("version")
    if type(version) is not int or version not in SUPPORTED_VERSIONS:
        raise TreeFormatError(
            f"{source}: tree format version {version!r:.60} is not supported; this msviper-gym "
            f"reads versions {list(SUPPORTED_VERSIONS)}"
        )
    missing = [k for k in _KEYS if k not in data]
    if missing:
        raise TreeFormatError(f"{source}: missing keys {missing}")
    unknown = sorted(set(data) - set(_KEYS))
    if unknown:
        raise TreeFormatError(
            f"{source}: unknown keys {[u[:40] for u in unknown[:5]]}"
            + (f" (and {len(unknown) - 5} more)" if len(unknown) > 5 else "")
            + f" for version {version}; "
            f"expected {list(_KEYS)}"
        )
    n_features = _int(data, "n_features", 0, MAX_FEATURES, source)
    n = _int(data, "node_count", 1, MAX_NODES, source)
    nodes = data["nodes"]
    if not isinstance(nodes, dict) or set(nodes) != set(_NODE_KEYS):
        got = sorted(nodes) if isinstance(nodes, dict) else type(nodes).__name__
        raise TreeFormatError(
            f"{source}: nodes must hold exactly {list(_NODE_KEYS)}, got {short_repr(got)}"
        )
    arrays: dict[str, Any] = {k: _int_list(nodes[k], k, n, source) for k in _INT_ARRAYS}
    arrays["threshold"] = _float_list(nodes["threshold"], "threshold", n, source)
    det = data["detached"]
    if not isinstance(det, list) or not all(type(i) is int and 0 <= i < n for i in det):
        raise TreeFormatError(f"{source}: detached must be a list of node ids in [0, {n})")
    mask = np.zeros(n, dtype=bool)
    mask[np.array(det, dtype=np.int64)] = True
    if int(mask.sum()) != len(det):
        raise TreeFormatError(f"{source}: detached lists a node id twice")
    feature_names = check_feature_names(data["feature_names"], n_features, TreeFormatError)
    action_names = check_action_names(data["action_names"], TreeFormatError)
    layout = check_layout(data["layout"], n_features, TreeFormatError)
    try:
        metadata = check_metadata(data["metadata"], "metadata", TreeFormatError)
    except TreeFormatError as exc:
        raise TreeFormatError(f"{source}: {exc}") from None
    records = parse_records(data["edit_log"], "edit_log")
    try:
        tree = cls(
            **arrays,
            n_features=n_features,
            feature_names=feature_names,
            action_names=action_names,
            layout=layout,
            metadata=metadata,
            detached=mask,
        )
    except TreeStructureError as exc:
        raise TreeFormatError(f"{source}: {exc}") from None
    tree._log = records
    _check_log(tree, source)
    return tree


def _check_log(tree: DecisionTree, source: str) -> None:
    """Replay the edit log back to its start (or last compaction) and check it fits the tree."""
    log = tree.edit_log
    start = 0
    for k, rec in enumerate(log):
        if rec.kind == "compact":
            start = k + 1
    try:
        tree.reference(start).validate()
    except (TreeEditError, TreeStructureError) as exc:
        raise TreeFormatError(f"{source}: the edit log does not fit the tree: {exc}") from None
