"""The array-backed binary decision tree at the centre of msviper-gym.

scikit-learn's ``Tree`` is immutable, and the paper's tree modifications need to grow, prune and
re-label nodes, so we keep our own small structure (DESIGN.md §3): one row per node in parallel
numpy arrays.

Conventions (the same as scikit-learn's, so a converted tree predicts exactly what
``DecisionTreeClassifier.predict`` predicts):

* node 0 is the root; ``left[i]``/``right[i]`` are child ids, ``-1`` for a leaf;
* an observation goes left when ``float32(x[feature[i]]) <= threshold[i]`` (scikit-learn casts
  inputs to float32 before comparing with its float64 thresholds);
* ``action[i]`` is the action a leaf returns; inner nodes keep the majority action of the
  training samples that reached them, which is what a prune turns them into;
* ``feature[i]`` is ``-1`` and ``threshold[i]`` is ``0.0`` at leaves.
"""

from __future__ import annotations

from collections.abc import Sequence
from typing import Any

import numpy as np
from numpy.typing import ArrayLike, NDArray

__all__ = ["LEAF", "DecisionTree"]

LEAF = -1


class DecisionTree:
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
        (long enough to cover every action a leaf returns).
    layout:
        Optional machine-readable feature layout (a list of per-feature records, see
        :mod:`msviper_gym.layout`), saved with the tree so it can be analysed without its env.
    metadata:
        Free JSON-serialisable information (training run, env id, ...).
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
    ) -> None:
        self.feature = np.asarray(feature, dtype=np.int64).copy()
        self.threshold = np.asarray(threshold, dtype=np.float64).copy()
        self.left = np.asarray(left, dtype=np.int64).copy()
        self.right = np.asarray(right, dtype=np.int64).copy()
        self.action = np.asarray(action, dtype=np.int64).copy()
        n = self.feature.shape[0]
        if n_node_samples is None:
            n_node_samples = np.zeros(n, dtype=np.int64)
        self.n_node_samples = np.asarray(n_node_samples, dtype=np.int64).copy()
        self.n_features = int(n_features)
        self.feature_names = (
            list(feature_names)
            if feature_names is not None
            else [f"x[{i}]" for i in range(self.n_features)]
        )
        n_actions = int(self.action.max()) + 1 if n else 1
        self.action_names = (
            list(action_names) if action_names is not None else [str(a) for a in range(n_actions)]
        )
        self.layout = layout
        self.metadata = dict(metadata) if metadata else {}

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

        The classifier's ``classes_`` must be non-negative integers (action ids); each node's
        action is the class scikit-learn would predict there (the first class of largest
        weighted count, exactly as ``predict`` breaks ties).
        """
        from sklearn.tree import DecisionTreeClassifier

        if not isinstance(estimator, DecisionTreeClassifier):
            raise TypeError(
                f"expected a fitted sklearn.tree.DecisionTreeClassifier, got {type(estimator).__name__}"
            )
        if not hasattr(estimator, "tree_"):
            raise ValueError("the DecisionTreeClassifier is not fitted yet; call fit(X, y) first")
        if getattr(estimator, "n_outputs_", 1) != 1:
            raise ValueError(f"only single-output trees are policies; got n_outputs_={estimator.n_outputs_}")
        classes = np.asarray(estimator.classes_)
        if not np.issubdtype(classes.dtype, np.integer) or (classes < 0).any():
            raise ValueError(
                f"classes_ must be non-negative integer action ids, got {classes.tolist()!r}"
            )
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

    # ------------------------------------------------------------------ structure
    @property
    def node_count(self) -> int:
        """Number of nodes (inner nodes and leaves)."""
        return int(self.feature.shape[0])

    @property
    def is_leaf(self) -> NDArray[np.bool_]:
        """Boolean mask of leaf nodes."""
        return self.left == LEAF

    @property
    def n_leaves(self) -> int:
        """Number of leaves."""
        return int(self.is_leaf.sum())

    # ------------------------------------------------------------------ prediction
    def _check_X(self, X: ArrayLike) -> NDArray[np.float32]:
        X = np.asarray(X)
        if X.ndim == 1:
            X = X[None, :]
        if X.ndim != 2 or X.shape[1] != self.n_features:
            raise ValueError(
                f"expected observations of shape (n, {self.n_features}) or ({self.n_features},), "
                f"got {X.shape}"
            )
        return X.astype(np.float32, copy=False)

    def apply(self, X: ArrayLike) -> NDArray[np.int64]:
        """Return the id of the leaf each row of ``X`` ends in."""
        X = self._check_X(X)
        node = np.zeros(X.shape[0], dtype=np.int64)
        active = np.flatnonzero(self.left[node] != LEAF)
        while active.size:
            cur = node[active]
            go_left = X[active, self.feature[cur]] <= self.threshold[cur]
            node[active] = np.where(go_left, self.left[cur], self.right[cur])
            active = active[self.left[node[active]] != LEAF]
        return node

    def predict(self, X: ArrayLike) -> NDArray[np.int64]:
        """Return the action for each row of ``X`` (shape ``(n, n_features)``)."""
        return self.action[self.apply(X)]

    def __repr__(self) -> str:
        return (
            f"DecisionTree(nodes={self.node_count}, leaves={self.n_leaves}, "
            f"n_features={self.n_features}, n_actions={len(self.action_names)})"
        )
