"""The array-backed binary decision tree at the centre of msviper-gym.

scikit-learn's ``Tree`` is immutable, and the paper's tree modifications need to grow, prune and
re-label nodes, so we keep our own small structure (docs/tree.md): one row per node in parallel
numpy arrays.

Conventions (the same as scikit-learn's, so a converted tree predicts exactly what
``DecisionTreeClassifier.predict`` predicts):

* node 0 is the root; ``left[i]``/``right[i]`` are child ids, ``-1`` for a leaf;
* an observation goes left when ``float32(x[feature[i]]) <= threshold[i]`` (scikit-learn casts
  inputs to float32 before comparing with its float64 thresholds);
* ``action[i]`` is the action a leaf returns; inner nodes keep the majority action of the
  training samples that reached them, which is what a prune turns them into;
* ``feature[i]`` is ``-1`` at leaves (and ``threshold[i]`` is ``0.0`` for leaves we create);
* rows pruned away by an edit stay in the arrays, *detached* (``detached[i]`` is true): they are
  unreachable leaves kept so that every other node id stays valid; :meth:`DecisionTree.compact`
  drops them. ``node_count`` counts rows (detached included, like an id range), ``n_nodes`` counts
  the nodes of the tree itself.

The node arrays are read-only views: change a tree through its edit methods
(:mod:`msviper_gym.tree.edits`), which validate the edit, log it, and keep the prediction caches
right. An edit that adds nodes replaces the arrays, so read them again after editing.

Observations with NaN in a feature the tree tests are refused (:class:`TreeInputError`): a
policy needs numbers there, and the routing scikit-learn learns for missing values is not kept.
"""

from __future__ import annotations

import copy as _copy
import itertools
import math
import os
import threading
from collections.abc import Sequence
from concurrent.futures import ThreadPoolExecutor
from typing import Any

import numpy as np
from numpy.typing import ArrayLike, NDArray

from msviper_gym.tree import _kernels
from msviper_gym.tree._checks import (
    Structure,
    check_action_names,
    check_feature_names,
    check_layout,
    check_structure,
    jsonable,
)
from msviper_gym.tree.edits import EditRecord, TreeEditsMixin
from msviper_gym.tree.errors import TreeInputError, TreeStructureError

__all__ = ["LEAF", "PARALLEL_MIN_ROWS", "DecisionTree"]

LEAF = -1

#: A batch is split across threads (the kernels release the GIL) only into chunks of at least
#: this many rows; smaller batches run on the calling thread.
PARALLEL_MIN_ROWS = 16_384

_POOL: ThreadPoolExecutor | None = None
_POOL_LOCK = threading.Lock()


def _n_threads() -> int:
    """The CPU cores this process may use (capped at 16)."""
    try:
        n = len(os.sched_getaffinity(0))
    except (AttributeError, OSError):  # pragma: no cover - not Linux
        n = os.cpu_count() or 1
    return max(1, min(16, n))


def _pool() -> ThreadPoolExecutor:
    global _POOL
    with _POOL_LOCK:
        if _POOL is None:
            _POOL = ThreadPoolExecutor(_n_threads(), thread_name_prefix="msviper-tree")
        return _POOL


def _forget_pool_after_fork() -> None:
    """A forked child (the process rollout backend) has none of the parent's pool threads."""
    global _POOL, _POOL_LOCK
    _POOL, _POOL_LOCK = None, threading.Lock()


if hasattr(os, "register_at_fork"):
    os.register_at_fork(after_in_child=_forget_pool_after_fork)


def _parallel_route(args: tuple[Any, ...], X: NDArray[Any], out: NDArray[np.int64],
                    check: bool) -> int:
    """:func:`_kernels.route` over row chunks on the thread pool; the same return code as one
    call over all rows (the first bad row, rows numbered from 0)."""
    n = X.shape[0]
    chunks = min(_n_threads(), n // PARALLEL_MIN_ROWS)
    if chunks <= 1:
        return _kernels.route(X, *args, out, check)
    block = _kernels.LOCKSTEP_BLOCK
    step = -(-n // chunks // block) * block
    bounds = [(s, min(s + step, n)) for s in range(0, n, step)]
    futures = [
        _pool().submit(_kernels.route, X[a:b], *args, out[a:b], check) for a, b in bounds
    ]
    results = [f.result() for f in futures]
    path_nan, nonfinite = n, n  # the first row of each kind of failure, n for none
    for (a, b), r in zip(bounds, results, strict=True):
        if r < 0:
            continue
        if r >= b - a:
            nonfinite = min(nonfinite, a + r - (b - a))
        else:
            path_nan = min(path_nan, a + r)
    if nonfinite < n:
        return n + nonfinite
    return path_nan if path_nan < n else -1


_F32 = np.dtype(np.float32)
_F64 = np.dtype(np.float64)
_F32_MAX = float(np.finfo(np.float32).max)


def f32_cut(threshold: float) -> float:
    """Return ``c`` such that ``float32(v) <= threshold`` exactly when ``v <= c``, for every float64 ``v``.

    float32 rounding is monotonic, so the rows going left are those whose value rounds to at most
    ``T``, the largest float32 not above ``threshold``: everything below the midpoint between ``T``
    and the next float32 up, and the midpoint itself when ties round to ``T`` (even mantissa).
    The midpoint is exact in float64. This lets :meth:`DecisionTree.predict_one` compare plain
    Python floats without converting each to float32.
    """
    t = float(threshold)
    with np.errstate(over="ignore"):
        T = np.float32(t)
    if float(T) > t:
        T = np.nextafter(T, np.float32(-np.inf))
    lo = float(T)
    if lo == -math.inf:  # everything at or below the rounding edge of -inf goes left
        lo, hi, even = -(2.0**128), -_F32_MAX, True
    else:
        even = (int(np.array(T, dtype=np.float32).view(np.uint32)) & 1) == 0
        hi = 2.0**128 if lo == _F32_MAX else float(np.nextafter(T, np.float32(np.inf)))
    mid = (lo + hi) / 2.0
    return mid if even else math.nextafter(mid, -math.inf)


def _int_array(name: str, values: ArrayLike) -> NDArray[np.int64]:
    try:
        a = np.asarray(values)
    except (TypeError, ValueError) as exc:
        raise TreeStructureError(f"{name} could not be read as an array: {exc}") from exc
    if a.ndim != 1:
        raise TreeStructureError(
            f"{name} must be one-dimensional (one entry per node), got shape {a.shape}"
        )
    if a.size == 0:
        return np.zeros(0, dtype=np.int64)
    if a.dtype.kind in "iu":
        if a.dtype.kind == "u" and a.size and int(a.max()) > np.iinfo(np.int64).max:
            raise TreeStructureError(f"{name} holds {int(a.max())}, too large for a node array")
        return a.astype(np.int64)
    if a.dtype.kind == "f":
        ok = np.isfinite(a) & (a == np.round(a)) & (np.abs(a) < 2.0**62)
        if not ok.all():
            i = int(np.flatnonzero(~ok)[0])
            raise TreeStructureError(f"node {i}: {name} is {float(a[i])!r}; expected an integer")
        return a.astype(np.int64)
    raise TreeStructureError(f"{name} must hold integers, got dtype {a.dtype}")


def _float_array(name: str, values: ArrayLike) -> NDArray[np.float64]:
    try:
        a = np.asarray(values)
    except (TypeError, ValueError) as exc:
        raise TreeStructureError(f"{name} could not be read as an array: {exc}") from exc
    if a.ndim != 1:
        raise TreeStructureError(
            f"{name} must be one-dimensional (one entry per node), got shape {a.shape}"
        )
    if a.size and a.dtype.kind not in "iuf":
        raise TreeStructureError(f"{name} must hold real numbers, got dtype {a.dtype}")
    return a.astype(np.float64)


def _read_only(a: NDArray[Any]) -> NDArray[Any]:
    v = a.view()
    v.flags.writeable = False
    return v


class DecisionTree(TreeEditsMixin):
    """A binary decision tree policy over a fixed number of features.

    Parameters
    ----------
    feature, threshold, left, right, action:
        Per-node arrays (see the module docstring for their meaning).
    n_node_samples:
        Training samples that reached each node (0 where unknown).
    n_features:
        Length of an observation.
    feature_names:
        One name per feature; defaults to ``x[0]``, ``x[1]``, ...
    action_names:
        Names of the actions, indexed by action id; defaults to ``"0"``, ``"1"``, ...
        (long enough to cover every action a node holds).
    layout:
        Optional machine-readable feature layout (one dict per feature, see
        :mod:`msviper_gym.layout`), saved with the tree so it can be analysed without its env.
    metadata:
        Free JSON-serialisable information (training run, env id, ...).
    detached:
        Optional boolean mask of detached rows (pruned nodes kept for stable ids).

    Raises
    ------
    TreeStructureError
        The arrays do not describe a valid tree (see :meth:`validate`).

    Notes
    -----
    Build one with :meth:`from_sklearn` or :meth:`from_dict`/:meth:`load`; the constructor is for
    code that already holds node arrays.

    What a tree offers, by task:

    * predict: :meth:`predict`, :meth:`predict_one`, :meth:`apply`, :meth:`decision_path`;
    * structure: ``node_count``, ``n_nodes``, ``n_leaves``, ``is_leaf``, ``detached``, ``depth``,
      ``node_depth``, ``parent``, ``preorder``, :meth:`parent_of`, :meth:`path_to`,
      :meth:`subtree`, :meth:`node_box`, :meth:`boxes`, :meth:`validate`;
    * edit (:mod:`msviper_gym.tree.edits`): :meth:`set_leaf_action`, :meth:`set_threshold`,
      :meth:`set_feature`, :meth:`split_leaf`, :meth:`prune`, :meth:`merge_leaves`,
      :meth:`simplify`, :meth:`add_action`, :meth:`undo`, :meth:`compact`, :meth:`copy`;
    * count edits: ``edit_log``, :meth:`mark`, :meth:`n_plus`, :meth:`reference`, :meth:`diff`,
      :meth:`edited_nodes`;
    * files (:mod:`msviper_gym.tree.io`): :meth:`to_dict`, :meth:`from_dict`, :meth:`save`,
      :meth:`load`.
    """

    def __init__(
        self,
        *,
        feature: ArrayLike,
        threshold: ArrayLike,
        left: ArrayLike,
        right: ArrayLike,
        action: ArrayLike,
        n_node_samples: ArrayLike | None = None,
        n_features: int,
        feature_names: Sequence[str] | None = None,
        action_names: Sequence[str] | None = None,
        layout: list[dict[str, Any]] | None = None,
        metadata: dict[str, Any] | None = None,
        detached: ArrayLike | None = None,
    ) -> None:
        self._feature = _int_array("feature", feature)
        self._threshold = _float_array("threshold", threshold)
        self._left = _int_array("left", left)
        self._right = _int_array("right", right)
        self._action = _int_array("action", action)
        n = self._feature.shape[0]
        self._n_node_samples = (
            np.zeros(n, dtype=np.int64)
            if n_node_samples is None
            else _int_array("n_node_samples", n_node_samples)
        )
        if detached is None:
            self._detached = np.zeros(n, dtype=bool)
        else:
            d = np.asarray(detached)
            if d.ndim != 1 or (d.size and d.dtype.kind != "b"):
                raise TreeStructureError(
                    f"detached must be a one-dimensional boolean mask, got {d.dtype} of shape {d.shape}"
                )
            self._detached = d.astype(bool)
        if isinstance(n_features, bool) or not isinstance(n_features, int | np.integer):
            raise TreeStructureError(f"n_features must be an integer, got {n_features!r}")
        self._n_features = int(n_features)
        self._feature_names = (
            check_feature_names(feature_names, self._n_features, TreeStructureError)
            if feature_names is not None
            else tuple(f"x[{i}]" for i in range(self._n_features))
        )
        if action_names is None:
            n_actions = int(self._action.max()) + 1 if self._action.size else 1
            action_names = [str(a) for a in range(max(n_actions, 1))]
        self._action_names = check_action_names(action_names, TreeStructureError)
        self._layout = check_layout(layout, self._n_features, TreeStructureError)
        self.metadata: dict[str, Any] = dict(metadata) if metadata else {}
        self._log: list[EditRecord] = []
        self._cache: dict[str, Any] = {}
        self._structure()

    # ------------------------------------------------------------------ construction
    @classmethod
    def from_sklearn(
        cls,
        estimator: Any,
        *,
        feature_names: Sequence[str] | None = None,
        action_names: Sequence[str] | None = None,
        layout: list[dict[str, Any]] | None = None,
        metadata: dict[str, Any] | None = None,
    ) -> DecisionTree:
        """Convert a fitted :class:`sklearn.tree.DecisionTreeClassifier`.

        The classifier's ``classes_`` must be non-negative integers (action ids; integral floats
        are accepted), not necessarily contiguous (``[0, 3, 7]`` gives action names ``"0"`` to
        ``"7"`` by default). Each node's action is the class scikit-learn would predict there
        (the first class of largest weighted count, exactly as ``predict`` breaks ties).

        Raises
        ------
        TreeInputError
            Not a fitted single-output ``DecisionTreeClassifier`` with integer classes.
        """
        from sklearn.tree import DecisionTreeClassifier

        if not isinstance(estimator, DecisionTreeClassifier):
            raise TreeInputError(
                "expected a fitted sklearn.tree.DecisionTreeClassifier, got "
                f"{type(estimator).__name__}"
            )
        if not hasattr(estimator, "tree_"):
            raise TreeInputError(
                "the DecisionTreeClassifier is not fitted yet; call fit(X, y) first"
            )
        if getattr(estimator, "n_outputs_", 1) != 1:
            raise TreeInputError(
                f"only single-output trees are policies; got n_outputs_={estimator.n_outputs_}"
            )
        classes = np.asarray(estimator.classes_)
        integral = classes.dtype.kind in "iu" or (
            classes.dtype.kind == "f"
            and bool(np.all(np.isfinite(classes) & (classes == np.round(classes))))
        )
        if not integral or (classes < 0).any():
            raise TreeInputError(
                f"classes_ must be non-negative integer action ids, got {classes.tolist()!r}"
            )
        classes = classes.astype(np.int64)
        t = estimator.tree_
        leaf = t.children_left == -1
        action = classes[np.argmax(t.value[:, 0, :], axis=1)]
        if feature_names is None and hasattr(estimator, "feature_names_in_"):
            feature_names = [str(f) for f in estimator.feature_names_in_]
        return cls(
            feature=np.where(leaf, LEAF, t.feature),
            threshold=np.where(leaf, 0.0, t.threshold),
            left=t.children_left,
            right=t.children_right,
            action=action,
            n_node_samples=t.n_node_samples,
            n_features=int(estimator.n_features_in_),
            feature_names=feature_names,
            action_names=action_names,
            layout=layout,
            metadata=metadata,
        )

    def copy(self) -> DecisionTree:
        """Return an independent copy (arrays, names, layout, metadata and edit log)."""
        new = type(self).__new__(type(self))
        new.__dict__.update(self.__getstate__())
        for name in (
            "_feature",
            "_threshold",
            "_left",
            "_right",
            "_action",
            "_n_node_samples",
            "_detached",
        ):
            setattr(new, name, getattr(self, name).copy())
        new._layout = _copy.deepcopy(self._layout)
        new.metadata = _copy.deepcopy(self.metadata)
        new._log = list(self._log)
        new._cache = {}
        return new

    def __getstate__(self) -> dict[str, Any]:
        state = dict(self.__dict__)
        state["_cache"] = {}
        return state

    def __setstate__(self, state: dict[str, Any]) -> None:
        self.__dict__.update(state)
        self._cache = {}

    # ------------------------------------------------------------------ validation and caches
    def _changed(self) -> None:
        """Forget everything derived from the arrays (called by every edit)."""
        self._cache.clear()

    def _structure(self) -> Structure:
        st = self._cache.get("structure")
        if st is None:
            st = check_structure(
                feature=self._feature,
                threshold=self._threshold,
                left=self._left,
                right=self._right,
                action=self._action,
                n_node_samples=self._n_node_samples,
                detached=self._detached,
                n_features=self._n_features,
                n_actions=len(self._action_names),
                error=TreeStructureError,
            )
            self._cache["structure"] = st
        return st

    def validate(self) -> None:
        """Check the whole tree and raise :class:`TreeStructureError` naming the first problem.

        Checked: node arrays of equal length (1 to 10 million rows); child ids in range; two
        children or none; no cycles and no node with two parents; every node reachable from the
        root unless marked detached (detached nodes are unreachable leaves); inner nodes split on
        a feature in range at a finite threshold; leaves carry feature -1; actions within
        ``action_names``; non-negative sample counts; one name per feature; a layout of one dict
        per feature; JSON-serialisable metadata. Edits keep all of this true; ``save`` and
        ``load`` run the same checks.
        """
        self._cache.pop("structure", None)
        self._structure()
        check_feature_names(self._feature_names, self._n_features, TreeStructureError)
        check_action_names(self._action_names, TreeStructureError)
        check_layout(self._layout, self._n_features, TreeStructureError)
        if not isinstance(self.metadata, dict):
            raise TreeStructureError(f"metadata must be a dict, got {type(self.metadata).__name__}")
        jsonable(self.metadata, "metadata", TreeStructureError)

    # ------------------------------------------------------------------ arrays and names
    def _view(self, name: str) -> NDArray[Any]:
        key = "view" + name
        v = self._cache.get(key)
        if v is None:
            v = self._cache[key] = _read_only(getattr(self, name))
        return v

    @property
    def feature(self) -> NDArray[np.int64]:
        """Split feature of each node (``-1`` at leaves); read-only."""
        return self._view("_feature")

    @property
    def threshold(self) -> NDArray[np.float64]:
        """Split threshold of each node (rows with ``float32(x) <= threshold`` go left); read-only."""
        return self._view("_threshold")

    @property
    def left(self) -> NDArray[np.int64]:
        """Left child of each node (``-1`` at leaves); read-only."""
        return self._view("_left")

    @property
    def right(self) -> NDArray[np.int64]:
        """Right child of each node (``-1`` at leaves); read-only."""
        return self._view("_right")

    @property
    def action(self) -> NDArray[np.int64]:
        """Action of each leaf; the stored majority action of each inner node; read-only."""
        return self._view("_action")

    @property
    def n_node_samples(self) -> NDArray[np.int64]:
        """Training samples that reached each node (0 for nodes added by edits); read-only."""
        return self._view("_n_node_samples")

    @property
    def detached(self) -> NDArray[np.bool_]:
        """Mask of detached rows (pruned nodes awaiting :meth:`compact`); read-only."""
        return self._view("_detached")

    @property
    def n_features(self) -> int:
        """Length of an observation."""
        return self._n_features

    @property
    def feature_names(self) -> tuple[str, ...]:
        """One name per feature (settable, same length)."""
        return self._feature_names

    @feature_names.setter
    def feature_names(self, names: Sequence[str]) -> None:
        self._feature_names = check_feature_names(names, self._n_features, TreeStructureError)

    @property
    def action_names(self) -> tuple[str, ...]:
        """Names of the actions, by id; extend with :meth:`add_action`."""
        return self._action_names

    @property
    def n_actions(self) -> int:
        """Number of actions (``len(action_names)``)."""
        return len(self._action_names)

    @property
    def layout(self) -> list[dict[str, Any]] | None:
        """The feature layout (one dict per feature) or ``None``; settable."""
        return self._layout

    @layout.setter
    def layout(self, layout: list[dict[str, Any]] | None) -> None:
        self._layout = check_layout(layout, self._n_features, TreeStructureError)

    # ------------------------------------------------------------------ structure
    @property
    def node_count(self) -> int:
        """Number of node rows, detached rows included (node ids are ``range(node_count)``)."""
        return int(self._feature.shape[0])

    @property
    def n_nodes(self) -> int:
        """Number of nodes in the tree (inner nodes and leaves, detached rows excluded)."""
        return int(self._structure().order.shape[0])

    @property
    def is_leaf(self) -> NDArray[np.bool_]:
        """Boolean mask of the tree's leaves (detached rows are not leaves of the tree)."""
        v = self._cache.get("is_leaf")
        if v is None:
            v = self._cache["is_leaf"] = _read_only((self._left == LEAF) & ~self._detached)
        return v

    @property
    def n_leaves(self) -> int:
        """Number of leaves."""
        return int(self.is_leaf.sum())

    @property
    def parent(self) -> NDArray[np.int64]:
        """Parent of each node: ``-1`` for the root and for detached rows; read-only."""
        v = self._cache.get("parent")
        if v is None:
            v = self._cache["parent"] = _read_only(self._structure().parent)
        return v

    @property
    def node_depth(self) -> NDArray[np.int64]:
        """Depth of each node (root 0), ``-1`` for detached rows; read-only."""
        v = self._cache.get("node_depth")
        if v is None:
            v = self._cache["node_depth"] = _read_only(self._structure().depth)
        return v

    @property
    def depth(self) -> int:
        """Depth of the tree: the largest node depth (0 for a single leaf, as scikit-learn)."""
        return int(self.node_depth.max())

    @property
    def preorder(self) -> NDArray[np.int64]:
        """The tree's node ids in depth-first order, left child first; read-only."""
        v = self._cache.get("preorder")
        if v is None:
            v = self._cache["preorder"] = _read_only(self._structure().order)
        return v

    def parent_of(self, node: int) -> int:
        """Parent id of ``node`` (``-1`` for the root)."""
        return int(self.parent[self._check_node(node)])

    def path_to(self, node: int) -> list[int]:
        """Node ids from the root down to ``node`` (both included)."""
        i = self._check_node(node)
        parent = self.parent
        path = [i]
        while parent[i] != -1:
            i = int(parent[i])
            path.append(i)
        return path[::-1]

    def subtree(self, node: int) -> list[int]:
        """Ids of ``node`` and its descendants, in depth-first order."""
        return self._subtree(self._check_node(node))

    def node_box(self, node: int) -> tuple[NDArray[np.float64], NDArray[np.float64]]:
        """The region of observation space that reaches ``node``.

        Returns
        -------
        (lower, upper):
            Arrays of ``n_features`` bounds; a row reaches the node exactly when
            ``lower[f] < float32(x[f]) <= upper[f]`` for every feature ``f``: ``lower`` is
            exclusive, ``upper`` inclusive, ``-inf``/``+inf`` where the path sets no bound. Going
            left at a split means ``x <= thr`` (``upper = min(upper, thr)``), going right
            ``x > thr`` (``lower = max(lower, thr)``). An empty box (``lower >= upper`` somewhere)
            marks a node no observation reaches.
        """
        path = self.path_to(node)
        lower = np.full(self._n_features, -np.inf)
        upper = np.full(self._n_features, np.inf)
        for a, b in itertools.pairwise(path):
            f, t = self._feature[a], self._threshold[a]
            if b == self._left[a]:
                upper[f] = min(upper[f], t)
            else:
                lower[f] = max(lower[f], t)
        return lower, upper

    def boxes(self) -> tuple[NDArray[np.float64], NDArray[np.float64]]:
        """Every node's box at once (see :meth:`node_box`), in one pass over the tree.

        Returns
        -------
        (lower, upper):
            Arrays of shape ``(node_count, n_features)``; rows of detached nodes are NaN.
        """
        st = self._structure()
        shape = (self.node_count, self._n_features)
        lower = np.full(shape, -np.inf)
        upper = np.full(shape, np.inf)
        _kernels.boxes(
            st.order,
            st.order.shape[0],
            self._feature,
            self._threshold,
            self._left,
            self._right,
            lower,
            upper,
        )
        lower[self._detached] = np.nan
        upper[self._detached] = np.nan
        return lower, upper

    # ------------------------------------------------------------------ prediction
    def _observations(self, X: ArrayLike) -> NDArray[np.floating[Any]]:
        """Return ``X`` as a 2-D native float32/float64 array, converting only when needed."""
        if type(X).__module__.startswith("scipy.sparse"):
            raise TreeInputError(
                f"got a sparse {type(X).__name__}; pass a dense array (X.toarray())"
            )
        try:
            X = np.asarray(X)
        except (TypeError, ValueError) as exc:
            raise TreeInputError(f"observations could not be read as an array: {exc}") from exc
        if X.ndim == 1:
            X = X.reshape(1, -1)
        if X.ndim != 2 or X.shape[1] != self._n_features:
            raise TreeInputError(
                f"expected observations of shape (n, {self._n_features}) or ({self._n_features},), "
                f"got {X.shape}"
            )
        dt = X.dtype
        if dt in (_F64, _F32):
            return X
        if dt.kind in "biufO":
            try:
                return X.astype(np.float32)
            except (TypeError, ValueError, OverflowError) as exc:
                raise TreeInputError(
                    f"observations could not be converted to numbers: {exc}"
                ) from exc
        raise TreeInputError(f"observations must be real numbers, got dtype {dt}")

    def _nan_error(self, X: NDArray[Any], row: int) -> TreeInputError:
        node = 0
        while self._left[node] != LEAF:
            f = int(self._feature[node])
            v = np.float32(X[row, f])
            if np.isnan(v):
                return TreeInputError(
                    f"observation {row} has NaN in feature {f} ({self._feature_names[f]!r}), "
                    f"which node {node} tests; expected a number"
                )
            node = int(self._left[node] if v <= self._threshold[node] else self._right[node])
        return TreeInputError(f"observation {row} has NaN")  # pragma: no cover - unreachable

    def _lockstep(self) -> tuple[NDArray[np.uint64], NDArray[np.uint64], NDArray[np.uint64]]:
        """Arrays for :func:`_kernels.route_rows` (``uint64``, which it indexes with): features
        (0 at leaves), children (a leaf's are itself), and 1 at inner nodes, 0 at leaves."""
        k = self._cache.get("lockstep")
        if k is None:
            self._structure()
            leaf = self._left == LEAF
            child = np.empty(2 * self.node_count, dtype=np.uint64)
            ids = np.flatnonzero(leaf)
            left, right = self._left.copy(), self._right.copy()
            left[ids], right[ids] = ids, ids
            child[0::2], child[1::2] = left, right
            feat = np.where(leaf, 0, self._feature).astype(np.uint64)
            k = self._cache["lockstep"] = (feat, child, (~leaf).astype(np.uint64))
        return k  # type: ignore[no-any-return]

    def _route(self, X: ArrayLike, want_action: bool) -> NDArray[np.int64]:
        return self._route_checked(self._observations(X), want_action, False)[0]

    def _route_checked(
        self, X: NDArray[np.floating[Any]], want_action: bool, check: bool
    ) -> tuple[NDArray[np.int64], int]:
        """Route a 2-D float32/float64 batch; with ``check``, also find the first row holding
        NaN or infinity anywhere, in the same pass (returned, ``-1`` for none; the actions are
        then incomplete). A NaN on a row's path raises :class:`TreeInputError`. Large batches
        are split across threads."""
        self._structure()  # the kernels trust only a validated tree
        n = X.shape[0]
        if self._left[0] == LEAF:  # one leaf (possibly with no features to read)
            out = np.full(n, self._action[0] if want_action else 0, dtype=np.int64)
            if check and n:
                return out, int(_kernels.first_nonfinite(X, 0, n))
            return out, -1
        out = np.empty(n, dtype=np.int64)
        if n:
            feat, child, inner = self._lockstep()
            args = (feat, self._threshold, child, inner, self._feature, self._left,
                    self._right, self._action, want_action)  # fmt: skip
            bad = _parallel_route(args, X, out, check)
            if bad >= n:
                return out, bad - n
            if bad >= 0:
                raise self._nan_error(X, int(bad))
        return out, -1

    def apply(self, X: ArrayLike) -> NDArray[np.int64]:
        """Return the id of the leaf each row of ``X`` (shape ``(n, n_features)``) ends in."""
        return self._route(X, False)

    def predict(self, X: ArrayLike) -> NDArray[np.int64]:
        """Return the action for each row of ``X`` (shape ``(n, n_features)`` or ``(n_features,)``).

        float32 and float64 arrays are read in place, in any memory layout; other numeric
        dtypes are converted to float32 first (as scikit-learn does). A batch of at least
        ``2 * PARALLEL_MIN_ROWS`` rows is split into row chunks routed on a thread pool, one per
        core (the compiled kernels release the GIL); the result is the same.

        Raises
        ------
        TreeInputError
            Wrong shape, non-numeric data, or NaN in a feature the tree tests.
        """
        return self._route(X, True)

    def _fast(self) -> tuple[list[int], list[float], list[int], list[int], list[int]]:
        fast = self._cache.get("fast")
        if fast is None:
            self._structure()
            feature = self._feature.tolist()
            cut = [
                f32_cut(t) if f >= 0 else 0.0
                for f, t in zip(feature, self._threshold.tolist(), strict=True)
            ]
            fast = self._cache["fast"] = (
                feature,
                cut,
                self._left.tolist(),
                self._right.tolist(),
                self._action.tolist(),
            )
        return fast

    def predict_one(self, x: ArrayLike) -> int:
        """Return the action for a single observation ``x`` (shape ``(n_features,)``).

        A pure-Python walk over lists cached from the node arrays (about a microsecond for a
        depth-16 tree; rebuilt after an edit) that returns exactly what :meth:`predict` returns.
        1-D float32/float64 arrays take the fast path; other input (lists, other dtypes, shape
        ``(1, n_features)``) is converted first, and a NaN on the path is reported by
        :meth:`predict`.
        """
        fast = self._cache.get("fast") or self._fast()
        if type(x) is not np.ndarray:
            x = self._observations(x)
            if x.shape[0] != 1:
                raise TreeInputError(f"expected one observation, got {x.shape[0]}")
            x = x[0]
        dt = x.dtype
        if x.shape != (self._n_features,) or dt not in (_F64, _F32):
            if x.shape not in ((self._n_features,), (1, self._n_features)):
                raise TreeInputError(
                    f"expected one observation of shape ({self._n_features},), got {x.shape}"
                )
            return int(self.predict(x)[0])
        feat, cut, lft, rgt, act = fast
        v = memoryview(x)
        node = 0
        f = feat[0]
        while f >= 0:
            xv = v[f]
            if xv <= cut[node]:
                node = lft[node]
            elif xv > cut[node]:
                node = rgt[node]
            else:  # NaN: predict names the feature and node
                return int(self.predict(x)[0])
            f = feat[node]
        return act[node]  # type: ignore[no-any-return]

    def decision_path(self, X: ArrayLike) -> Any:
        """Return the nodes each row passes through, like scikit-learn's ``decision_path``.

        Returns
        -------
        scipy.sparse.csr_matrix of shape (n_samples, node_count)
            Row ``r`` has a 1 at every node from the root to the leaf of observation ``r``,
            indices in root-to-leaf order, int64 data.
        """
        from scipy.sparse import csr_matrix

        leaves = self.apply(X)
        st = self._structure()
        indptr = np.zeros(leaves.shape[0] + 1, dtype=np.int64)
        np.cumsum(st.depth[leaves] + 1, out=indptr[1:])
        indices = np.empty(int(indptr[-1]), dtype=np.int64)
        _kernels.fill_paths(leaves, st.parent, st.depth, indptr, indices)
        data = np.ones(indices.shape[0], dtype=np.int64)
        return csr_matrix((data, indices, indptr), shape=(leaves.shape[0], self.node_count))

    # ------------------------------------------------------------------ files
    def to_dict(self) -> dict[str, Any]:
        """Return the tree as versioned JSON data (see :mod:`msviper_gym.tree.io`)."""
        from msviper_gym.tree.io import tree_to_dict

        return tree_to_dict(self)

    @classmethod
    def from_dict(cls, data: Any) -> DecisionTree:
        """Build a tree from :meth:`to_dict` data, raising :class:`TreeFormatError` on bad data."""
        from msviper_gym.tree.io import tree_from_dict

        return tree_from_dict(data, cls=cls)

    def save(self, path: Any) -> None:
        """Write the tree to ``path`` as versioned JSON (see :func:`msviper_gym.tree.save_tree`)."""
        from msviper_gym.tree.io import save_tree

        save_tree(self, path)

    @classmethod
    def load(cls, path: Any, *, max_bytes: int | None = None) -> DecisionTree:
        """Read a tree written by :meth:`save` (see :func:`msviper_gym.tree.load_tree`)."""
        from msviper_gym.tree.io import load_tree

        return load_tree(path, max_bytes=max_bytes, cls=cls)

    def __repr__(self) -> str:
        extra = f", detached={int(self._detached.sum())}" if self._detached.any() else ""
        return (
            f"DecisionTree(nodes={self.n_nodes}, leaves={self.n_leaves}, depth={self.depth}, "
            f"n_features={self._n_features}, n_actions={self.n_actions}{extra})"
        )
