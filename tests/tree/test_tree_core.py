"""DecisionTree: conversion from scikit-learn, prediction, structure queries and boxes."""

from __future__ import annotations

import math
import pickle
import types

import numpy as np
import pytest
from hypothesis import given, settings
from hypothesis import strategies as st
from sklearn.tree import DecisionTreeClassifier, DecisionTreeRegressor

from msviper_gym.errors import MsviperError
from msviper_gym.tree import LEAF, DecisionTree, TreeInputError, TreeStructureError, _kernels
from msviper_gym.tree.core import f32_cut

SETTINGS = settings(derandomize=True, deadline=None, database=None, max_examples=60)
F32_MAX = float(np.finfo(np.float32).max)


# ---------------------------------------------------------------------------- helpers
def fitted(seed: int = 0, *, n: int = 400, n_features: int = 5, classes=(0, 1, 2, 3), depth=None):
    rng = np.random.default_rng(seed)
    X = rng.normal(size=(n, n_features))
    y = np.asarray(classes)[rng.integers(0, len(classes), n)]
    clf = DecisionTreeClassifier(max_depth=depth, random_state=seed).fit(X, y)
    return clf, DecisionTree.from_sklearn(clf), X


def walk(tree: DecisionTree, X: np.ndarray) -> np.ndarray:
    """The convention written out plainly: left when float32(x[f]) <= threshold."""
    with np.errstate(over="ignore"):
        X32 = np.asarray(X, dtype=np.float64).astype(np.float32)
    out = np.empty(len(X32), dtype=np.int64)
    for r, x in enumerate(X32):
        i = 0
        while tree.left[i] != LEAF:
            i = tree.left[i] if x[tree.feature[i]] <= tree.threshold[i] else tree.right[i]
        out[r] = i
    return out


def near_thresholds(tree: DecisionTree, X: np.ndarray, seed: int) -> np.ndarray:
    """Replace half the values of ``X`` by thresholds and their float32/float64 neighbours."""
    thr = tree.threshold[tree.left != LEAF]
    if not thr.size:
        return X
    vals = []
    for t in thr.tolist():
        f = np.float32(t)
        vals += [
            t,
            float(f),
            float(np.nextafter(f, np.float32(np.inf))),
            float(np.nextafter(f, np.float32(-np.inf))),
            math.nextafter(t, math.inf),
            math.nextafter(t, -math.inf),
            f32_cut(t),
            math.nextafter(f32_cut(t), math.inf),
        ]
    rng = np.random.default_rng(seed)
    X = X.copy()
    mask = rng.random(X.shape) < 0.5
    X[mask] = rng.choice(np.array(vals), size=int(mask.sum()))
    return X


# ---------------------------------------------------------------------------- sklearn agreement
@st.composite
def datasets(draw):
    n = draw(st.integers(1, 120))
    n_features = draw(st.integers(1, 6))
    classes = draw(st.lists(st.integers(0, 12), min_size=1, max_size=5, unique=True))
    seed = draw(st.integers(0, 2**32 - 1))
    rng = np.random.default_rng(seed)
    kind = draw(st.sampled_from(["normal", "grid", "binary", "wide"]))
    if kind == "normal":
        X = rng.normal(size=(n, n_features))
    elif kind == "grid":  # many ties between samples
        X = rng.integers(-3, 4, size=(n, n_features)) * 0.1
    elif kind == "binary":
        X = (rng.random((n, n_features)) < 0.3).astype(np.float64)
    else:
        X = rng.normal(size=(n, n_features)) * 10.0 ** rng.integers(-30, 30, size=n_features)
    if draw(st.booleans()):
        X[:, 0] = 0.7  # a constant feature
    y = np.asarray(classes)[rng.integers(0, len(classes), n)]
    if draw(st.booleans()) and n > 1:  # conflicting labels on duplicated rows: ties in leaves
        X[n // 2 :] = X[: n - n // 2]
    depth = draw(st.sampled_from([None, 1, 2, 3, 5, 8]))
    weights = rng.integers(1, 4, n).astype(float) if draw(st.booleans()) else None
    return X, y, depth, weights, seed


@SETTINGS
@given(datasets())
def test_predictions_match_sklearn(data) -> None:
    X, y, depth, weights, seed = data
    clf = DecisionTreeClassifier(max_depth=depth, random_state=seed % 1000).fit(
        X, y, sample_weight=weights
    )
    tree = DecisionTree.from_sklearn(clf)
    rng = np.random.default_rng(seed)
    Xt = near_thresholds(tree, np.vstack([X, rng.normal(size=X.shape) * X.std()]), seed)
    expected = clf.predict(Xt)
    np.testing.assert_array_equal(tree.predict(Xt), expected)
    np.testing.assert_array_equal(tree.apply(Xt), clf.apply(Xt))
    np.testing.assert_array_equal(
        tree.predict(Xt.astype(np.float32)), clf.predict(Xt.astype(np.float32))
    )
    np.testing.assert_array_equal(tree.predict(np.asfortranarray(Xt)), expected)
    assert [tree.predict_one(x) for x in Xt] == expected.tolist()
    assert [tree.predict_one(x) for x in Xt.astype(np.float32)] == expected.tolist()
    assert tree.depth == clf.get_depth()
    assert tree.n_leaves == clf.get_n_leaves()
    assert tree.node_count == tree.n_nodes == clf.tree_.node_count
    ours, theirs = tree.decision_path(Xt), clf.decision_path(Xt)
    assert type(ours) is type(theirs) and ours.shape == theirs.shape and ours.dtype == theirs.dtype
    np.testing.assert_array_equal(ours.indptr, theirs.indptr)
    np.testing.assert_array_equal(ours.indices, theirs.indices)
    np.testing.assert_array_equal(ours.data, theirs.data)


def test_non_contiguous_classes_and_names() -> None:
    clf, tree, X = fitted(classes=(0, 3, 7), depth=4)
    assert tree.action_names == tuple(str(a) for a in range(8))
    np.testing.assert_array_equal(tree.predict(X), clf.predict(X))
    assert set(tree.action[tree.is_leaf].tolist()) <= {0, 3, 7}


def test_single_leaf_tree() -> None:
    X = np.random.default_rng(0).normal(size=(30, 3))
    clf = DecisionTreeClassifier().fit(X, np.full(30, 5))
    tree = DecisionTree.from_sklearn(clf)
    assert (tree.node_count, tree.n_leaves, tree.depth) == (1, 1, 0)
    np.testing.assert_array_equal(tree.predict(X), clf.predict(X))
    assert tree.predict_one(X[0]) == 5
    lower, upper = tree.node_box(0)
    assert np.all(lower == -np.inf) and np.all(upper == np.inf)
    assert tree.decision_path(X).toarray().tolist() == [[1]] * 30


def test_ties_pick_first_class_like_sklearn() -> None:
    X = np.array([[0.0], [0.0], [1.0], [1.0]])
    clf = DecisionTreeClassifier().fit(X, [4, 2, 2, 4])  # every node is a 50/50 tie
    tree = DecisionTree.from_sklearn(clf)
    assert tree.predict(X).tolist() == clf.predict(X).tolist() == [2, 2, 2, 2]


def test_integral_float_classes_and_feature_names() -> None:
    import pandas as pd

    rng = np.random.default_rng(1)
    df = pd.DataFrame(rng.normal(size=(50, 2)), columns=["goal_dist", "goal_angle"])
    clf = DecisionTreeClassifier(max_depth=3).fit(df, rng.integers(0, 3, 50).astype(float))
    tree = DecisionTree.from_sklearn(clf, metadata={"env": "toy"})
    assert tree.feature_names == ("goal_dist", "goal_angle")
    np.testing.assert_array_equal(tree.predict(df.to_numpy()), clf.predict(df).astype(int))
    assert tree.metadata == {"env": "toy"}


def half_classes() -> DecisionTreeClassifier:
    clf = DecisionTreeClassifier().fit([[0.0], [1.0]], [0, 1])
    clf.classes_ = np.array([0.5, 1.5])
    return clf


@pytest.mark.parametrize(
    ("make", "message"),
    [
        (lambda: DecisionTreeRegressor().fit([[0.0], [1.0]], [0.0, 1.0]), "DecisionTreeClassifier"),
        (lambda: DecisionTreeClassifier(), "not fitted"),
        (lambda: DecisionTreeClassifier().fit([[0.0], [1.0]], [-1, 2]), "non-negative integer"),
        (lambda: DecisionTreeClassifier().fit([[0.0], [1.0]], ["a", "b"]), "non-negative integer"),
        (lambda: half_classes(), "non-negative integer"),
        (lambda: DecisionTreeClassifier().fit([[0.0], [1.0]], [[0, 1], [1, 0]]), "single-output"),
    ],
)
def test_from_sklearn_refuses(make, message) -> None:
    with pytest.raises(TreeInputError, match=message) as info:
        DecisionTree.from_sklearn(make())
    assert isinstance(info.value, MsviperError)


# ---------------------------------------------------------------------------- float32 semantics
@SETTINGS
@given(
    st.floats(allow_nan=False, allow_infinity=False),
    st.integers(-3, 3),
    st.sampled_from(["t", "f32", "mid", "random"]),
    st.floats(allow_nan=False),
)
def test_f32_cut_is_exact(t: float, step: int, anchor: str, other: float) -> None:
    with np.errstate(over="ignore"):
        f = np.float32(t)
        base = {
            "t": t,
            "f32": float(f),
            "mid": (float(f) + float(np.nextafter(f, np.float32(np.inf)))) / 2
            if abs(float(f)) < F32_MAX
            else t,
            "random": other,
        }[anchor]
        c = f32_cut(t)
        v = base
        for _ in range(abs(step)):
            v = math.nextafter(v, math.inf if step > 0 else -math.inf)
        for value in (v, c, math.nextafter(c, math.inf), math.nextafter(c, -math.inf)):
            assert (float(np.float32(value)) <= t) == (value <= c), (t, value, c)


def test_extreme_values_route_like_sklearn() -> None:
    X = np.array(
        [
            [-1e300],
            [-3.4e38],
            [-1e-45],
            [0.0],
            [1e-45],
            [3.4e38],
            [F32_MAX],
            [1e300],
            [np.inf],
            [-np.inf],
        ]
    )
    thresholds = [-F32_MAX * 1.5, -F32_MAX, -1e-46, 0.0, 2e-45, F32_MAX, 1e39]
    for t in thresholds:
        tree = DecisionTree(
            feature=[0, -1, -1],
            threshold=[t, 0, 0],
            left=[1, -1, -1],
            right=[2, -1, -1],
            action=[0, 1, 2],
            n_features=1,
        )
        with np.errstate(over="ignore"):
            expected = np.where(X[:, 0].astype(np.float32).astype(np.float64) <= t, 1, 2)
        np.testing.assert_array_equal(tree.predict(X), expected)
        assert [tree.predict_one(x) for x in X] == expected.tolist()
        assert [tree.predict_one(x.tolist()) for x in X] == expected.tolist()


# ---------------------------------------------------------------------------- input handling
def test_input_dtypes_and_layouts() -> None:
    clf, tree, X = fitted(3, depth=6)
    expected = clf.predict(X)
    half = X.astype(np.float16)
    np.testing.assert_array_equal(tree.predict(half), clf.predict(half))
    for variant in (
        X.astype(">f8"),
        X.astype(np.longdouble),
        X.astype(object),
        X.tolist(),
        X[::-1][::-1],
        np.asfortranarray(X),
    ):
        np.testing.assert_array_equal(tree.predict(variant), expected)
    ints = (X * 1000).astype(np.int64)
    np.testing.assert_array_equal(tree.predict(ints), clf.predict(ints))
    big = np.full((2, X.shape[1]), 2**62 + 12345, dtype=np.int64)
    np.testing.assert_array_equal(tree.predict(big), clf.predict(big))
    wide = np.zeros((X.shape[0], 2 * X.shape[1]))
    wide[:, ::2] = X
    np.testing.assert_array_equal(tree.predict(wide[:, ::2]), expected)  # strided, no copy
    np.testing.assert_array_equal(tree.predict(X[::-1]), expected[::-1])
    np.testing.assert_array_equal(
        tree.predict(np.broadcast_to(X[:1], (7, X.shape[1]))), np.repeat(expected[:1], 7)
    )
    frozen = X.copy()
    frozen.flags.writeable = False
    np.testing.assert_array_equal(tree.predict(frozen), expected)
    assert tree.predict(X[:0]).shape == (0,) and tree.apply(X[:0]).dtype == np.int64
    assert tree.predict(X[0]).tolist() == [expected[0]]
    assert tree.predict_one(X[0].tolist()) == expected[0]
    assert tree.predict_one(X[:1]) == expected[0]
    assert tree.predict_one(X[0].astype(np.float16)) == tree.predict(X[:1].astype(np.float16))[0]
    assert tree.predict_one(X[0, ::1][::-1][::-1]) == expected[0]
    assert tree.predict_one(wide[0, ::2]) == expected[0]


@pytest.mark.parametrize(
    ("bad", "message"),
    [
        (np.zeros((3, 4)), r"shape \(n, 5\)"),
        (np.zeros((2, 3, 5)), r"shape \(n, 5\)"),
        (np.zeros(()), r"shape \(n, 5\)"),
        (np.array([["a"] * 5]), "real numbers"),
        (np.zeros((1, 5), dtype=complex), "real numbers"),
        ([[1, 2], [3]], "could not be read"),
        (np.array([["a", 1, 2, 3, 4]], dtype=object), "could not be converted"),
        (np.array([[None] * 5], dtype=object), "NaN"),
    ],
)
def test_bad_observations_are_refused(bad, message) -> None:
    _, tree, _ = fitted()
    with pytest.raises(TreeInputError, match=message):
        tree.predict(bad)
    with pytest.raises(TreeInputError):
        tree.predict_one(bad)


def test_sparse_and_wrong_single_shapes() -> None:
    from scipy.sparse import csr_matrix

    _, tree, X = fitted()
    with pytest.raises(TreeInputError, match="sparse"):
        tree.predict(csr_matrix(X))
    with pytest.raises(TreeInputError, match="one observation"):
        tree.predict_one(X[:2])
    with pytest.raises(TreeInputError, match=r"shape \(5,\)"):
        tree.predict_one(X[:1].T)


def test_nan_on_the_path_is_refused_with_node_and_feature() -> None:
    _, tree, X = fitted(depth=3)
    root_feature = int(tree.feature[0])
    x = X[:2].copy()
    x[1, root_feature] = np.nan
    with pytest.raises(
        TreeInputError, match=rf"observation 1 has NaN in feature {root_feature} .* node 0"
    ):
        tree.predict(x)
    with pytest.raises(TreeInputError, match="NaN"):
        tree.predict_one(x[1])
    with pytest.raises(TreeInputError, match="NaN"):
        tree.apply(x.astype(np.float32))
    unused = sorted(set(range(5)) - set(tree.feature[tree.feature >= 0].tolist()))
    if unused:  # NaN in a feature no node tests does not matter
        y = X[:3].copy()
        y[:, unused[0]] = np.nan
        np.testing.assert_array_equal(tree.predict(y), tree.predict(X[:3]))


def test_nan_read_at_a_leaf_is_harmless_and_blocks_are_redone_exactly() -> None:
    # the tree tests only feature 1; the lockstep kernel parks finished rows on feature 0
    tree = DecisionTree(
        feature=[1, -1, -1],
        threshold=[0.5, 0, 0],
        left=[1, -1, -1],
        right=[2, -1, -1],
        action=[0, 1, 2],
        n_features=2,
    )
    X = np.zeros((100, 2))
    X[:, 1] = np.linspace(0, 1, 100)
    X[::3, 0] = np.nan
    np.testing.assert_array_equal(tree.predict(X), np.where(X[:, 1] <= 0.5, 1, 2))
    np.testing.assert_array_equal(tree.apply(X), np.where(X[:, 1] <= 0.5, 1, 2))
    X[70, 1] = np.nan
    with pytest.raises(TreeInputError, match="observation 70 has NaN in feature 1"):
        tree.predict(X)


def test_python_kernels_agree_with_compiled() -> None:
    clf, tree, X = fitted(5, n=300, depth=7)
    X = near_thresholds(tree, X, 5)
    out = np.empty(len(X), dtype=np.int64)
    args = (tree._feature, tree._threshold, tree._left, tree._right, tree._action)
    assert _kernels._apply_rows_py(X, *args, True, out) == -1
    np.testing.assert_array_equal(out, clf.predict(X))
    assert _kernels._apply_rows_py(X, *args, False, out) == -1
    np.testing.assert_array_equal(out, walk(tree, X))
    out[:] = -5
    py_globals = {**vars(_kernels), "_prefetch": lambda *a: None, "_prefetch_l2": lambda *a: None}
    py_globals["route_ahead"] = types.FunctionType(_kernels._route_ahead_py.__code__, py_globals)
    route_py = types.FunctionType(_kernels._route_rows_py.__code__, py_globals)
    feat, child, inner = tree._lockstep()
    rest = (tree._feature, tree._left, tree._right, tree._action)
    assert route_py(X, feat, tree._threshold, child, inner, *rest, False, out) == -1
    np.testing.assert_array_equal(out, walk(tree, X))
    assert _kernels.route(X, feat, tree._threshold, child, inner, *rest, True, out) == -1
    np.testing.assert_array_equal(out, clf.predict(X))
    n = tree.node_count
    order, parent, depth = np.empty(n, np.int64), np.full(n, -1), np.full(n, -1)
    count, bad, _ = _kernels._preorder_py(tree._left, tree._right, order, parent, depth)
    assert (count, bad) == (n, -1)
    np.testing.assert_array_equal(order, tree.preorder)
    np.testing.assert_array_equal(depth, tree.node_depth)
    lower, upper = np.full((n, 5), -np.inf), np.full((n, 5), np.inf)
    _kernels._boxes_py(order, n, *args[:4], lower, upper)
    ref = tree.boxes()
    np.testing.assert_array_equal(lower, ref[0])
    np.testing.assert_array_equal(upper, ref[1])


# ---------------------------------------------------------------------------- structure
def test_parent_depth_path_and_preorder() -> None:
    clf, tree, X = fitted(2, depth=6)
    parent = tree.parent
    for i in range(tree.node_count):
        for child in (tree.left[i], tree.right[i]):
            if child != LEAF:
                assert parent[child] == i
                assert tree.node_depth[child] == tree.node_depth[i] + 1
    assert parent[0] == -1 and tree.parent_of(0) == -1
    # sklearn numbers nodes depth-first, left child first
    np.testing.assert_array_equal(tree.preorder, np.arange(tree.node_count))
    paths = clf.decision_path(X)
    for r in range(0, len(X), 37):
        leaf = int(tree.apply(X[r])[0])
        assert tree.path_to(leaf) == paths.indices[paths.indptr[r] : paths.indptr[r + 1]].tolist()
        assert len(tree.path_to(leaf)) == tree.node_depth[leaf] + 1
    assert tree.subtree(0) == tree.preorder.tolist()
    top = int(tree.left[0])
    assert set(tree.subtree(top)) == {i for i in range(tree.node_count) if top in tree.path_to(i)}
    assert tree.depth == int(tree.node_depth.max()) == clf.get_depth()


@SETTINGS
@given(st.integers(0, 10_000), st.sampled_from([1, 2, 4, 7]))
def test_boxes_describe_exactly_the_rows_reaching_each_node(seed: int, n_features: int) -> None:
    _, tree, X = fitted(seed, n=150, n_features=n_features, depth=6)
    rng = np.random.default_rng(seed)
    Xt = near_thresholds(tree, np.vstack([X, rng.normal(size=(100, n_features)) * 2]), seed)
    lower, upper = tree.boxes()
    assert lower.shape == upper.shape == (tree.node_count, n_features)
    with np.errstate(over="ignore"):
        X32 = Xt.astype(np.float32).astype(np.float64)
    inside = np.all((X32[:, None, :] > lower[None]) & (X32[:, None, :] <= upper[None]), axis=2)
    np.testing.assert_array_equal(inside, tree.decision_path(Xt).toarray().astype(bool))
    for i in range(tree.node_count):
        lo, up = tree.node_box(i)
        np.testing.assert_array_equal(lo, lower[i])
        np.testing.assert_array_equal(up, upper[i])


def test_box_convention_on_a_hand_built_tree() -> None:
    # root: x0 <= 1 ? (node 1: x1 <= 5 ? leaf 3 : leaf 4) : leaf 2
    tree = DecisionTree(
        feature=[0, 1, -1, -1, -1],
        threshold=[1.0, 5.0, 0, 0, 0],
        left=[1, 3, -1, -1, -1],
        right=[2, 4, -1, -1, -1],
        action=[0, 0, 1, 2, 3],
        n_features=2,
    )
    assert [a.tolist() for a in tree.node_box(2)] == [[1.0, -np.inf], [np.inf, np.inf]]
    assert [a.tolist() for a in tree.node_box(4)] == [[-np.inf, 5.0], [1.0, np.inf]]
    assert tree.predict([[1.0, 5.0], [1.0, 5.000001], [1.0000001, 0.0]]).tolist() == [2, 3, 1]


def test_arrays_are_read_only_and_names_validated() -> None:
    _, tree, _ = fitted()
    for name in ("feature", "threshold", "left", "right", "action", "n_node_samples", "detached"):
        with pytest.raises(ValueError, match="read-only"):
            getattr(tree, name)[0] = 1
        with pytest.raises(AttributeError):
            setattr(tree, name, np.zeros(3))
    tree.feature_names = ["a", "b", "c", "d", "e"]
    assert tree.feature_names[4] == "e"
    with pytest.raises(TreeStructureError, match="4 feature names for n_features=5"):
        tree.feature_names = ["a", "b", "c", "d"]
    with pytest.raises(TreeStructureError, match="one record per feature"):
        tree.layout = [{"name": "a"}]
    tree.layout = [{"name": n, "group": "grid"} for n in "abcde"]
    assert tree.layout[0] == {"name": "a", "group": "grid"}


def test_copy_and_pickle_are_independent() -> None:
    _, tree, X = fitted(4, depth=5)
    tree.metadata["run"] = {"seed": 4}
    twin = tree.copy()
    leaf = int(np.flatnonzero(tree.is_leaf)[0])
    twin.set_leaf_action(leaf, (int(tree.action[leaf]) + 1) % tree.n_actions)
    twin.metadata["run"]["seed"] = 5
    assert tree.metadata["run"]["seed"] == 4 and len(tree.edit_log) == 0
    assert tree.action[leaf] != twin.action[leaf]
    clone = pickle.loads(pickle.dumps(twin))
    np.testing.assert_array_equal(clone.predict(X), twin.predict(X))
    assert clone.edit_log == twin.edit_log and "fast" not in clone._cache


# ---------------------------------------------------------------------------- constructor checks
def chain_arrays():
    """root x0<=0 -> leaf 1 | node 2: x1<=1 -> leaf 3 | leaf 4."""
    return {
        "feature": [0, -1, 1, -1, -1],
        "threshold": [0.0, 0.0, 1.0, 0.0, 0.0],
        "left": [1, -1, 3, -1, -1],
        "right": [2, -1, 4, -1, -1],
        "action": [0, 1, 0, 2, 3],
    }


@pytest.mark.parametrize(
    ("change", "message"),
    [
        ({"left": [1, -1, 3, -1, 0]}, "node 4 has one child"),
        (
            {"left": [1, -1, 3, -1, 2], "right": [2, -1, 4, -1, 3], "feature": [0, -1, 1, -1, 0]},
            "several nodes",
        ),
        ({"right": [2, -1, 1, -1, -1]}, r"node 1 is a child of several nodes \[0, 2\]"),
        ({"left": [1, -1, 0, -1, -1], "right": [2, -1, 4, -1, -1]}, "root.*cycle"),
        ({"left": [1, -1, 9, -1, -1]}, "node 2: left child 9 is out of range"),
        ({"right": [2, -1, -7, -1, -1]}, "node 2: right child -7 is out of range"),
        ({"right": [2, -1, -1, -1, -1]}, "node 2 has one child"),
        ({"threshold": [0.0, 0.0, np.nan, 0.0, 0.0]}, "node 2 has threshold nan"),
        ({"threshold": [np.inf, 0.0, 1.0, 0.0, 0.0]}, "node 0 has threshold inf"),
        ({"feature": [0, -1, 2, -1, -1]}, "inner node 2 splits on feature 2, out of range"),
        ({"feature": [0, -1, -1, -1, -1]}, "inner node 2 has the leaf feature -1"),
        ({"feature": [0, 1, 1, -1, -1]}, "leaf node 1 has feature 1"),
        ({"action": [0, 1, 0, 2, 9]}, "node 4 has action 9"),
        ({"action": [0, 1, 0, 2, -1]}, "node 4 has action -1"),
        (
            {
                "left": [1, -1, -1, -1, -1],
                "right": [2, -1, -1, -1, -1],
                "feature": [0, -1, -1, -1, -1],
            },
            "node 3 is unreachable from the root and not marked detached",
        ),
        ({"feature": [0, -1, 1, -1]}, "differ in length"),
        ({"feature": [], "threshold": [], "left": [], "right": [], "action": []}, "no nodes"),
        ({"feature": [[0]]}, "one-dimensional"),
        ({"feature": [0.5, -1, 1, -1, -1]}, "node 0: feature is 0.5"),
        ({"threshold": ["a", "b", "c", "d", "e"]}, "real numbers"),
    ],
)
def test_constructor_refuses_invalid_structure(change, message) -> None:
    arrays = chain_arrays()
    arrays.update(change)
    with pytest.raises(TreeStructureError, match=message):
        DecisionTree(**arrays, n_features=2, action_names=list("abcd"))


def test_constructor_detached_rules() -> None:
    arrays = chain_arrays()
    arrays.update(left=[1, -1, -1, -1, -1], right=[2, -1, -1, -1, -1], feature=[0, -1, -1, -1, -1])
    tree = DecisionTree(**arrays, n_features=2, detached=[False, False, False, True, True])
    assert (tree.node_count, tree.n_nodes, tree.n_leaves) == (5, 3, 2)
    assert tree.is_leaf.tolist() == [False, True, True, False, False]
    assert tree.node_depth.tolist() == [0, 1, 1, -1, -1]
    assert np.isnan(tree.boxes()[0][3]).all()
    assert "detached=2" in repr(tree)
    with pytest.raises(TreeStructureError, match="node 1 is marked detached but is reachable"):
        DecisionTree(**arrays, n_features=2, detached=[False, True, False, True, True])
    with pytest.raises(
        TreeStructureError, match="node 2 is marked detached but still has children"
    ):
        DecisionTree(**chain_arrays(), n_features=2, detached=[False, False, True, False, False])
    with pytest.raises(TreeStructureError, match="boolean mask"):
        DecisionTree(**chain_arrays(), n_features=2, detached=[0, 0, 0, 0, 0])


def test_constructor_names_and_defaults() -> None:
    tree = DecisionTree(**chain_arrays(), n_features=2)
    assert tree.feature_names == ("x[0]", "x[1]")
    assert tree.action_names == ("0", "1", "2", "3")
    assert tree.n_node_samples.tolist() == [0] * 5
    with pytest.raises(TreeStructureError, match=r"node 4 has action 3.*3 action names"):
        DecisionTree(**chain_arrays(), n_features=2, action_names=["a", "b", "c"])
    with pytest.raises(TreeStructureError, match="3 feature names for n_features=2"):
        DecisionTree(**chain_arrays(), n_features=2, feature_names=["a", "b", "c"])
    with pytest.raises(TreeStructureError, match="feature_names must be a list"):
        DecisionTree(**chain_arrays(), n_features=2, feature_names="ab")
    with pytest.raises(TreeStructureError, match=r"action_names\[1\] is int"):
        DecisionTree(**chain_arrays(), n_features=2, action_names=["a", 1, "c", "d"])
    with pytest.raises(TreeStructureError, match="n_features must be an integer"):
        DecisionTree(**chain_arrays(), n_features=2.0)
    with pytest.raises(TreeStructureError, match="n_node_samples -3"):
        DecisionTree(**chain_arrays(), n_features=2, n_node_samples=[1, 1, 1, 1, -3])
    tree = DecisionTree(**chain_arrays(), n_features=2, metadata={"bad": object()})
    with pytest.raises(TreeStructureError, match=r"metadata\['bad'\] is a object"):
        tree.validate()


def test_deep_chain_has_no_recursion_limit() -> None:
    depth = 5000
    n = 2 * depth + 1
    feature, left, right = np.full(n, -1), np.full(n, -1), np.full(n, -1)
    for k in range(depth):
        feature[2 * k], left[2 * k], right[2 * k] = 0, 2 * k + 1, 2 * k + 2
    threshold = np.zeros(n)
    threshold[0 : 2 * depth : 2] = np.arange(depth, dtype=float)
    action = np.arange(n) % 3
    tree = DecisionTree(
        feature=feature, threshold=threshold, left=left, right=right, action=action, n_features=1
    )
    assert tree.depth == depth
    X = np.array([[-1.0], [depth - 1.5], [depth + 1.0]])
    np.testing.assert_array_equal(tree.apply(X), walk(tree, X))
    assert tree.predict_one(X[2]) == tree.predict(X[2:])[0]
    assert len(tree.path_to(n - 1)) == depth + 1
    assert tree.decision_path(X).sum() == 2 + 2 * (depth + 1)
