"""Tree edits: each edit's effect and validation, the edit log, undo, N+ and diffs."""

from __future__ import annotations

import numpy as np
import pytest
from hypothesis import given, settings
from hypothesis import strategies as st
from sklearn.tree import DecisionTreeClassifier

from msviper_gym.errors import MsviperError
from msviper_gym.tree import (
    LEAF,
    DecisionTree,
    InvalidNodeError,
    TreeEditError,
    diff_trees,
)

SETTINGS = settings(derandomize=True, deadline=None, database=None, max_examples=40)


def fitted(seed: int = 0, *, n: int = 300, n_features: int = 4, n_classes: int = 4, depth=6):
    rng = np.random.default_rng(seed)
    X = rng.normal(size=(n, n_features))
    y = (np.floor(X[:, 0] * 2) + (X[:, 1] > 0) + rng.integers(0, 2, n)) % n_classes
    clf = DecisionTreeClassifier(max_depth=depth, random_state=seed).fit(X, y.astype(int))
    return clf, DecisionTree.from_sklearn(clf), X


def walk(tree: DecisionTree, X: np.ndarray) -> np.ndarray:
    """Leaf actions by the plain rule: left when float32(x[f]) <= threshold."""
    X32 = np.asarray(X, dtype=np.float64).astype(np.float32)
    out = np.empty(len(X32), dtype=np.int64)
    for r, x in enumerate(X32):
        i = 0
        while tree.left[i] != LEAF:
            i = tree.left[i] if x[tree.feature[i]] <= tree.threshold[i] else tree.right[i]
        out[r] = tree.action[i]
    return out


def leaves(tree: DecisionTree) -> list[int]:
    return np.flatnonzero(tree.is_leaf).tolist()


def inner(tree: DecisionTree) -> list[int]:
    return [i for i in tree.preorder.tolist() if tree.left[i] != LEAF]


def snapshot(tree: DecisionTree) -> dict:
    return tree.to_dict()


# ---------------------------------------------------------------------------- single edits
def test_set_leaf_action_changes_only_that_leaf() -> None:
    _, tree, X = fitted()
    before = tree.predict(X)
    reached = tree.apply(X)
    leaf = int(np.bincount(reached).argmax())
    new = (int(tree.action[leaf]) + 1) % tree.n_actions
    tree.set_leaf_action(leaf, new)
    after = tree.predict(X)
    np.testing.assert_array_equal(after[reached == leaf], new)
    np.testing.assert_array_equal(after[reached != leaf], before[reached != leaf])
    assert [tree.predict_one(x) for x in X] == after.tolist()  # the fast path saw the edit
    rec = tree.edit_log[-1]
    assert (rec.kind, rec.nodes, rec.after) == ("set_leaf_action", (leaf,), {"action": new})
    assert rec.before == {"action": int(before[reached == leaf][0])}
    assert tree.n_plus() == 1


def test_set_threshold_and_feature() -> None:
    _, tree, X = fitted(1)
    tree.set_threshold(0, 0.25)
    assert tree.threshold[0] == 0.25
    np.testing.assert_array_equal(tree.predict(X), walk(tree, X))
    node = inner(tree)[1]
    old_t = float(tree.threshold[node])
    tree.set_feature(node, 3)
    assert (tree.feature[node], tree.threshold[node]) == (3, old_t)
    tree.set_feature(node, 2, threshold=np.float32(-0.5))
    assert (tree.feature[node], tree.threshold[node]) == (2, -0.5)
    np.testing.assert_array_equal(tree.predict(X), walk(tree, X))
    assert [r.kind for r in tree.edit_log] == ["set_threshold", "set_feature", "set_feature"]
    assert tree.edit_log[-1].before == {"feature": 3, "threshold": old_t}
    assert tree.n_plus() == 2 and tree.edited_nodes() == (0, node)


def test_split_leaf_appends_two_leaves() -> None:
    _, tree, X = fitted(2)
    n = tree.node_count
    reached = tree.apply(X)
    leaf = int(np.bincount(reached, minlength=n).argmax())
    depth = int(tree.node_depth[leaf])
    before = tree.predict(X)
    a, b = tree.split_leaf(leaf, feature=1, threshold=0.0, left_action=0, right_action=3)
    assert (a, b) == (n, n + 1) and tree.node_count == n + 2
    assert tree.parent_of(a) == tree.parent_of(b) == leaf
    assert tree.node_depth[a] == depth + 1
    after = tree.predict(X)
    mine = reached == leaf
    np.testing.assert_array_equal(after[mine], np.where(X[mine, 1] <= 0.0, 0, 3))
    np.testing.assert_array_equal(after[~mine], before[~mine])
    lower, upper = tree.node_box(b)
    assert lower[1] == 0.0 and upper[1] >= 0.0
    assert tree.n_plus() == 3
    d = diff_trees(tree.reference(), tree)
    assert tree.diff(tree.reference()) == d
    assert (d.added, d.changed, d.removed) == ((a, b), (leaf,), ())
    tree.validate()


def test_prune_uses_majority_action_and_detaches() -> None:
    clf, tree, X = fitted(3)
    node = int(tree.left[0])
    below = tree.subtree(node)[1:]
    majority = int(clf.classes_[np.argmax(clf.tree_.value[node, 0])])
    detached = tree.prune(node)
    assert sorted(detached) == sorted(below)
    assert tree.is_leaf[node] and tree.action[node] == majority
    assert tree.detached[below].all() and not tree.is_leaf[below].any()
    assert tree.node_count == clf.tree_.node_count
    assert tree.n_nodes == clf.tree_.node_count - len(below)
    reached = clf.decision_path(X)[:, node].toarray().ravel().astype(bool)
    np.testing.assert_array_equal(tree.predict(X)[reached], majority)
    np.testing.assert_array_equal(tree.predict(X)[~reached], clf.predict(X)[~reached])
    assert np.isnan(tree.boxes()[0][below]).all() and (tree.node_depth[below] == -1).all()
    assert tree.n_plus() == 1 + len(below)
    d = diff_trees(tree.reference(), tree)
    assert d.changed == (node,) and d.removed == tuple(sorted(below)) and d.added == ()
    with pytest.raises(InvalidNodeError, match=f"node {below[0]} is detached"):
        tree.set_leaf_action(below[0], 0)
    tree.prune(0, action=2)  # prune the root: one leaf left
    assert tree.n_nodes == 1 and tree.predict(X).tolist() == [2] * len(X) and tree.depth == 0
    tree.validate()


def test_merge_leaves_and_simplify_keep_predictions() -> None:
    _, tree, X = fitted(4, n_classes=2, depth=7)
    rng = np.random.default_rng(4)
    for leaf in leaves(tree):  # make many siblings agree
        tree.set_leaf_action(leaf, int(rng.random() < 0.2))
    before = tree.predict(X)
    pair = next(
        i
        for i in inner(tree)
        if tree.is_leaf[tree.left[i]]
        and tree.is_leaf[tree.right[i]]
        and tree.action[tree.left[i]] == tree.action[tree.right[i]]
    )
    a, b = int(tree.left[pair]), int(tree.right[pair])
    assert tree.merge_leaves(pair) == (a, b)
    assert tree.is_leaf[pair] and tree.detached[[a, b]].all()
    mark = tree.mark()
    merges = tree.simplify()
    assert merges == len(tree.edit_log) - mark > 0
    assert all(r.kind == "merge_leaves" for r in tree.edit_log[mark:])
    np.testing.assert_array_equal(tree.predict(X), before)
    for i in inner(tree):
        a, b = tree.left[i], tree.right[i]
        assert not (tree.is_leaf[a] and tree.is_leaf[b] and tree.action[a] == tree.action[b])
    assert tree.simplify() == 0
    tree.validate()


def test_merge_leaves_refusals() -> None:
    tree = DecisionTree(
        feature=[0, -1, 1, -1, -1],
        threshold=[0.0, 0, 1.0, 0, 0],
        left=[1, -1, 3, -1, -1],
        right=[2, -1, 4, -1, -1],
        action=[0, 1, 0, 2, 3],
        n_features=2,
    )
    with pytest.raises(TreeEditError, match="children 1 and 2 must both be leaves"):
        tree.merge_leaves(0)
    with pytest.raises(TreeEditError, match="leaf 3 returns action 2 and leaf 4 action 3"):
        tree.merge_leaves(2)
    with pytest.raises(TreeEditError, match="node 1: it is a leaf"):
        tree.merge_leaves(1)
    assert tree.edit_log == ()


def test_add_action_extends_names() -> None:
    _, tree, X = fitted(5)
    leaf = leaves(tree)[0]
    with pytest.raises(
        TreeEditError, match=r"action 4 is not an action id in \[0, 4\).*add_action"
    ):
        tree.set_leaf_action(leaf, 4)
    assert tree.add_action("slow forward") == 4
    assert tree.action_names[-1] == "slow forward" and tree.n_actions == 5
    tree.set_leaf_action(leaf, 4)
    assert tree.predict(X).max() <= 4
    assert tree.reference(1).action_names == tree.action_names
    assert tree.reference(0).action_names == tree.action_names[:4]
    tree.undo()
    assert tree.undo().kind == "add_action" and tree.n_actions == 4
    assert tree.n_plus() == 0


@pytest.mark.parametrize(
    ("edit", "error", "message"),
    [
        (
            lambda t: t.set_leaf_action(999, 0),
            InvalidNodeError,
            r"node 999 does not exist; node ids are in \[0, ",
        ),
        (lambda t: t.set_leaf_action(-1, 0), InvalidNodeError, "node -1 does not exist"),
        (
            lambda t: t.set_leaf_action(1.0, 0),
            InvalidNodeError,
            "node id must be an integer, got float",
        ),
        (
            lambda t: t.set_leaf_action(True, 0),
            InvalidNodeError,
            "node id must be an integer, got bool",
        ),
        (lambda t: t.set_leaf_action(0, 0), TreeEditError, "node 0: it is an inner node"),
        (lambda t: t.set_leaf_action(LEAFS[0], 7), TreeEditError, "action 7 is not an action id"),
        (
            lambda t: t.set_leaf_action(LEAFS[0], 1.0),
            TreeEditError,
            "action 1.0 is not an action id",
        ),
        (
            lambda t: t.set_threshold(LEAFS[0], 0.0),
            TreeEditError,
            "it is a leaf; expected an inner node",
        ),
        (
            lambda t: t.set_threshold(0, np.nan),
            TreeEditError,
            "node 0: threshold must be finite, got nan",
        ),
        (lambda t: t.set_threshold(0, np.inf), TreeEditError, "threshold must be finite"),
        (
            lambda t: t.set_threshold(0, "0.5"),
            TreeEditError,
            "threshold must be a real number, got str",
        ),
        (
            lambda t: t.set_threshold(0, True),
            TreeEditError,
            "threshold must be a real number, got bool",
        ),
        (
            lambda t: t.set_feature(0, 4),
            TreeEditError,
            r"feature 4 is not a feature index in \[0, 4\)",
        ),
        (lambda t: t.set_feature(0, -1), TreeEditError, "feature -1 is not a feature index"),
        (
            lambda t: t.set_feature(0, 1, threshold=np.nan),
            TreeEditError,
            "threshold must be finite",
        ),
        (
            lambda t: t.split_leaf(0, feature=0, threshold=0.0, left_action=0, right_action=0),
            TreeEditError,
            "cannot split node 0: it is an inner node",
        ),
        (
            lambda t: t.split_leaf(
                LEAFS[0], feature=9, threshold=0.0, left_action=0, right_action=0
            ),
            TreeEditError,
            "feature 9",
        ),
        (
            lambda t: t.split_leaf(
                LEAFS[0], feature=0, threshold=1e400, left_action=0, right_action=0
            ),
            TreeEditError,
            "threshold must be finite",
        ),
        (
            lambda t: t.split_leaf(
                LEAFS[0], feature=0, threshold=0.0, left_action=0, right_action=5
            ),
            TreeEditError,
            "action 5",
        ),
        (lambda t: t.prune(LEAFS[0]), TreeEditError, "cannot prune node .*: it is a leaf"),
        (lambda t: t.prune(0, action=-2), TreeEditError, "action -2"),
        (lambda t: t.add_action(3), TreeEditError, "action name must be a string"),
        (lambda t: t.undo(), TreeEditError, "nothing to undo"),
        (
            lambda t: t.n_plus(since=5),
            TreeEditError,
            r"mark 5 is not a position in the edit log \[0, 0\]",
        ),
    ],
)
def test_invalid_edits_are_refused_and_change_nothing(edit, error, message) -> None:
    _, tree, _ = fitted(6)
    before = snapshot(tree)
    with pytest.raises(error, match=message) as info:
        edit(tree)
    assert isinstance(info.value, MsviperError) and isinstance(info.value, ValueError)
    assert snapshot(tree) == before


LEAFS = leaves(fitted(6)[1])


def test_invalid_node_error_is_an_index_error() -> None:
    _, tree, _ = fitted()
    with pytest.raises(IndexError):
        tree.node_box(10_000)
    with pytest.raises(InvalidNodeError):
        tree.path_to(-3)


# ---------------------------------------------------------------------------- log, undo, N+
def test_reverted_edit_counts_zero_but_is_logged() -> None:
    _, tree, _ = fitted(7)
    leaf = leaves(tree)[2]
    old = int(tree.action[leaf])
    tree.set_leaf_action(leaf, (old + 1) % 4)
    tree.set_leaf_action(leaf, old)
    assert tree.n_plus() == 0 and tree.edited_nodes() == (leaf,) and len(tree.edit_log) == 2


def test_paper_table_ii_freezing_row() -> None:
    """12 leaves re-labelled in a 319-node tree: N+ = 12, e_O = 0.079, e_R = 25.25 (Table II)."""
    rng = np.random.default_rng(8)
    X = rng.normal(size=(3000, 6))
    y = rng.integers(0, 6, 3000)
    clf = DecisionTreeClassifier(max_leaf_nodes=160, random_state=0).fit(X, y)
    tree = DecisionTree.from_sklearn(clf)
    assert tree.node_count == 319
    m = tree.mark()
    for leaf in leaves(tree)[:12]:
        tree.set_leaf_action(leaf, 3)  # "stop" replaced by a slow action in the paper; any id
        tree.set_leaf_action(leaf, (int(tree.edit_log[-1].before["action"]) + 1) % 6)
    n_plus = tree.n_plus(since=m)
    assert n_plus == 12
    m1, m2 = 100.0, 5.0
    assert round((abs(m2 - m1) / m1) / n_plus, 3) == 0.079
    assert round((abs(m2 - m1) / m1) / (n_plus / tree.n_nodes), 2) == 25.25


def test_compact_renumbers_and_blocks_replay_across_it() -> None:
    _, tree, X = fitted(9)
    before = tree.predict(X)
    assert tree.compact().tolist() == list(range(tree.node_count)) and tree.edit_log == ()
    node = int(tree.right[0])
    detached = tree.prune(node)
    tree.split_leaf(node, feature=0, threshold=0.5, left_action=1, right_action=2)
    expected = tree.predict(X)
    n_before = tree.node_count
    remap = tree.compact()
    assert remap.shape == (n_before,) and (remap[list(detached)] == -1).all()
    live = np.flatnonzero(remap >= 0)
    np.testing.assert_array_equal(remap[live], np.arange(len(live)))
    assert tree.node_count == tree.n_nodes == n_before - len(detached)
    assert not tree.detached.any()
    np.testing.assert_array_equal(tree.predict(X), expected)
    assert not np.array_equal(expected, before)
    assert tree.edit_log[-1].kind == "compact"
    with pytest.raises(TreeEditError, match="record 2 is a compact"):
        tree.n_plus()
    with pytest.raises(TreeEditError, match="cannot be undone"):
        tree.undo()
    m = tree.mark()
    leaf = leaves(tree)[0]
    tree.set_leaf_action(leaf, (int(tree.action[leaf]) + 1) % tree.n_actions)
    assert tree.n_plus(since=m) == 1
    tree.validate()


def test_undo_restores_everything() -> None:
    _, tree, X = fitted(10)
    original = snapshot(tree)
    leaf = leaves(tree)[0]
    tree.split_leaf(leaf, feature=1, threshold=0.1, left_action=2, right_action=1)
    tree.prune(int(tree.left[0]))
    tree.set_threshold(0, -0.3)
    assert [tree.undo().kind for _ in range(3)] == ["set_threshold", "prune", "split_leaf"]
    assert snapshot(tree) == original
    np.testing.assert_array_equal(tree.predict(X), walk(tree, X))


def test_undo_detects_a_log_that_does_not_match() -> None:
    _, tree, _ = fitted(11)
    leaf = leaves(tree)[0]
    tree.set_leaf_action(leaf, 1)
    rec = tree.edit_log[-1]
    forged = type(rec)(
        rec.kind,
        rec.nodes,
        rec.before,
        rec.after,
        (rec.changes[0]._replace(after=rec.changes[0].after._replace(action=3)),),
    )
    tree._log[-1] = forged
    with pytest.raises(TreeEditError, match=f"does not match the tree: it left node {leaf}"):
        tree.undo()


def brute_diff(ref: DecisionTree, new: DecisionTree) -> tuple[list[int], list[int], list[int]]:
    """TreeDiff's definition, one node at a time."""
    added, removed, changed = [], [], []
    for i in range(max(ref.node_count, new.node_count)):
        live_r = i < ref.node_count and not ref.detached[i]
        live_n = i < new.node_count and not new.detached[i]
        if live_n and not live_r:
            added.append(i)
        elif live_r and not live_n:
            removed.append(i)
        elif live_r and live_n:
            leaf_r, leaf_n = ref.left[i] == LEAF, new.left[i] == LEAF
            if (
                leaf_r != leaf_n
                or (leaf_r and ref.action[i] != new.action[i])
                or (
                    not leaf_r
                    and (ref.feature[i], ref.threshold[i], ref.left[i], ref.right[i])
                    != (new.feature[i], new.threshold[i], new.left[i], new.right[i])
                )
            ):
                changed.append(i)
    return added, removed, changed


# one random edit, chosen by hypothesis from what the tree allows
OPS = [
    "leaf_action",
    "threshold",
    "feature",
    "split",
    "prune",
    "merge",
    "simplify",
    "add_action",
    "undo",
    "mark",
]


def apply_op(tree: DecisionTree, op: str, pick: int, value: float) -> None:
    live_leaves, inners = leaves(tree), inner(tree)
    if op == "leaf_action":
        tree.set_leaf_action(live_leaves[pick % len(live_leaves)], pick % tree.n_actions)
    elif op == "threshold" and inners:
        tree.set_threshold(inners[pick % len(inners)], value)
    elif op == "feature" and inners:
        tree.set_feature(inners[pick % len(inners)], pick % tree.n_features, threshold=value)
    elif op == "split":
        tree.split_leaf(
            live_leaves[pick % len(live_leaves)],
            feature=pick % tree.n_features,
            threshold=value,
            left_action=pick % tree.n_actions,
            right_action=(pick // 3) % tree.n_actions,
        )
    elif op == "prune" and inners:
        tree.prune(inners[pick % len(inners)], action=None if pick % 2 else pick % tree.n_actions)
    elif op == "merge":
        for i in inners:
            a, b = tree.left[i], tree.right[i]
            if tree.is_leaf[a] and tree.is_leaf[b] and tree.action[a] == tree.action[b]:
                tree.merge_leaves(i)
                break
    elif op == "simplify":
        tree.simplify()
    elif op == "add_action":
        tree.add_action(f"extra{tree.n_actions}")
    elif op == "undo" and tree.edit_log:
        try:
            tree.undo()
        except TreeEditError as exc:  # add_action still in use
            assert "uses action" in str(exc)


@SETTINGS
@given(
    st.integers(0, 50),
    st.lists(
        st.tuples(st.sampled_from(OPS), st.integers(0, 10_000), st.floats(-3, 3, allow_nan=False)),
        min_size=1,
        max_size=25,
    ),
)
def test_random_edit_sequences_keep_the_tree_valid_and_n_plus_equals_diff(seed, ops) -> None:
    _, tree, X = fitted(seed, n=200, depth=5)
    X = np.vstack([X, X + 1e-7])
    mark, at_mark = 0, tree.copy()
    for op, pick, value in ops:
        if op == "mark":
            mark, at_mark = tree.mark(), tree.copy()
            continue
        if op == "undo" and len(tree.edit_log) <= mark:
            continue  # undoing past the mark is legal, but then the copy is no longer the mark
        apply_op(tree, op, pick, value)
        tree.validate()
        np.testing.assert_array_equal(tree.predict(X), walk(tree, X))
        assert tree.predict_one(X[pick % len(X)]) == walk(tree, X[pick % len(X) :][:1])[0]
        diff = diff_trees(at_mark, tree)
        assert (list(diff.added), list(diff.removed), list(diff.changed)) == brute_diff(
            at_mark, tree
        )
        assert tree.n_plus(since=mark) == diff.n_plus
        assert set(diff.nodes) <= set(tree.edited_nodes(since=mark))
        assert snapshot(tree.reference(mark)) == snapshot(at_mark)
    lower, upper = tree.boxes()
    live = np.flatnonzero(~tree.detached)
    X32 = X.astype(np.float32).astype(np.float64)
    inside = np.all(
        (X32[:, None, :] > lower[None, live]) & (X32[:, None, :] <= upper[None, live]), axis=2
    )
    np.testing.assert_array_equal(inside, tree.decision_path(X).toarray()[:, live].astype(bool))
