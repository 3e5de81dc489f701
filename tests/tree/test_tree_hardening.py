"""Tree files that are valid but costly or deceptive (issue 14): long edit logs, records whose
kind does not match their changes, oversized metadata and names, bad layouts, deep chains."""

from __future__ import annotations

import json
from pathlib import Path

import numpy as np
import pytest

from msviper_gym.tree import DecisionTree
from msviper_gym.tree._checks import MAX_METADATA_CHARS, MAX_NAME_CHARS
from msviper_gym.tree.edits import TreeEditsMixin
from msviper_gym.tree.errors import TreeFormatError, TreeStructureError
from msviper_gym.tree.export import MAX_DECIMALS, TreeExportError, export_text, iter_text


def small() -> DecisionTree:
    """Root x0<=0 -> leaf 1 | node 2: x1<=1 -> leaf 3 | leaf 4."""
    return DecisionTree(
        feature=[0, -1, 1, -1, -1],
        threshold=[0.0, 0, 1.0, 0, 0],
        left=[1, -1, 3, -1, -1],
        right=[2, -1, 4, -1, -1],
        action=[0, 1, 0, 2, 3],
        n_features=2,
    )


def long_log(n_records: int, seed: int = 0) -> DecisionTree:
    """A tree with ``n_records`` edits of every node-changing kind (and some add_action)."""
    rng = np.random.default_rng(seed)
    tree = small()
    for k in range(n_records):
        leaves = np.flatnonzero(tree.is_leaf & ~tree.detached)
        inner = np.flatnonzero(~tree.is_leaf & ~tree.detached)
        choice = k % 6
        if choice == 0:
            tree.split_leaf(int(rng.choice(leaves)), feature=int(rng.integers(2)),
                            threshold=float(rng.normal()), left_action=0, right_action=1)
        elif choice == 1:
            tree.set_leaf_action(int(rng.choice(leaves)), int(rng.integers(len(tree.action_names))))
        elif choice == 2:
            tree.set_threshold(int(rng.choice(inner)), float(rng.normal()))
        elif choice == 3:
            tree.set_feature(int(rng.choice(inner)), int(rng.integers(2)))
        elif choice == 4 and k % 24 == 4:
            tree.add_action(f"extra{k}")
        elif choice == 5 and len(inner) > 8:
            tree.prune(int(inner[-1]))
    return tree


def undo_one_by_one(tree: DecisionTree, since: int = 0) -> DecisionTree:
    ref = tree.copy()
    while len(ref.edit_log) > since:
        ref.undo()
    return ref


def same(a: DecisionTree, b: DecisionTree) -> None:
    for name in ("feature", "threshold", "left", "right", "action", "n_node_samples", "detached"):
        np.testing.assert_array_equal(getattr(a, name), getattr(b, name), err_msg=name)
    assert a.action_names == b.action_names and a.edit_log == b.edit_log


# ---------------------------------------------------------------------------- edit-log replay
@pytest.mark.parametrize("since", [0, 1, 37, 150])
def test_one_pass_replay_equals_undoing_record_by_record(since: int) -> None:
    tree = long_log(300)
    same(tree.reference(since), undo_one_by_one(tree, since))
    assert tree.n_plus(since) == tree.diff(undo_one_by_one(tree, since)).n_plus


def test_loading_a_long_log_does_not_rewrite_the_arrays_per_record(
    tmp_path: Path, monkeypatch: pytest.MonkeyPatch
) -> None:
    """The replay writes rows in place: no per-record array copies (which made 100,000 records
    take 21 s); what it computes is still the one-by-one undo's result."""
    tree = long_log(2000, seed=1)
    path = tmp_path / "long.json"
    tree.save(path)
    expected = undo_one_by_one(tree)

    def refuse(*args, **kwargs):
        raise AssertionError("the replay copied the node arrays for one record")

    monkeypatch.setattr(TreeEditsMixin, "_write_states", refuse)
    monkeypatch.setattr(TreeEditsMixin, "undo", refuse)
    loaded = DecisionTree.load(path)
    same(loaded, tree)
    same(loaded.reference(0), expected)


def test_replay_still_refuses_a_log_that_does_not_fit() -> None:
    tree = long_log(30)
    data = tree.to_dict()
    data["nodes"]["action"][1] = (data["nodes"]["action"][1] + 1) % 2  # tree no longer matches
    assert any(c[0] == 1 for r in data["edit_log"] for c in r["changes"])
    with pytest.raises(TreeFormatError, match="edit log does not fit the tree"):
        DecisionTree.from_dict(data)


# ---------------------------------------------------------------------------- record kinds
def record(kind: str, changes: list, nodes: list | None = None, before=None, after=None) -> dict:
    return {
        "kind": kind,
        "nodes": [c[0] for c in changes] if nodes is None else nodes,
        "before": before or {},
        "after": after or {},
        "changes": changes,
    }


LEAF3 = [-1, 0.0, -1, -1, 2, 0, False]
INNER2 = [1, 1.0, 3, 4, 0, 0, False]


@pytest.mark.parametrize(
    ("rec", "message"),
    [
        (record("set_leaf_action", [[2, INNER2, [1, 1.0, 3, 4, 1, 0, False]]]),
         "changes a leaf, but node 2 is an inner node"),
        (record("set_threshold", [[3, LEAF3, [-1, 0.5, -1, -1, 2, 0, False]]]),
         "changes an inner node, but node 3 is a leaf"),
        (record("set_threshold", [[2, INNER2, [1, 1.0, 3, 4, 3, 0, False]]]),
         r"may change only \['threshold'\], but node 2 changes \['action'\]"),
        (record("set_leaf_action", [[3, LEAF3, [-1, 0.0, -1, -1, 1, 0, False]],
                                    [4, [-1, 0.0, -1, -1, 3, 0, False],
                                     [-1, 0.0, -1, -1, 1, 0, False]]]),
         "changes one node, but this one changes 2"),
        (record("split_leaf", [[3, LEAF3, [0, 0.5, 5, 6, 2, 0, False]]]),
         "adds the two new leaves 5 and 6 and nothing else"),
        (record("prune", [[2, INNER2, [-1, 0.0, -1, -1, 0, 0, False]],
                          [3, LEAF3, LEAF3]]),
         "only detaches the nodes below node 2; node 3 is not"),
        (record("add_action", [[3, LEAF3, LEAF3]],
                before={"n_actions": 4}, after={"n_actions": 5, "name": "x"}),
         "changes no node"),
        (record("set_leaf_action", [[3, LEAF3, [-1, 0.0, -1, -1, 1, 0, False]]], nodes=[4]),
         r"lists nodes \[4\] but changes nodes \[3\]"),
        (record("set_leaf_action", [[3, LEAF3, [-1, 0.0, -1, -1, 1, 0, False]]],
                after={"action": 3}),
         "says action 3 but node 3 has 1"),
        (record("set_leaf_action", []), "must change at least one node"),
    ],
)
def test_a_record_whose_kind_does_not_match_its_changes_is_refused(rec: dict, message: str) -> None:
    data = small().to_dict()
    data["edit_log"] = [rec]
    with pytest.raises(TreeFormatError, match=message):
        DecisionTree.from_dict(data)


def test_every_real_edit_kind_passes_the_kind_check(tmp_path: Path) -> None:
    tree = long_log(120, seed=3)
    tree.simplify()
    tree.compact()
    kinds = {r.kind for r in tree.edit_log}
    assert kinds == {"split_leaf", "set_leaf_action", "set_threshold", "set_feature",
                     "add_action", "prune", "merge_leaves", "compact"}
    tree.save(tmp_path / "t.json")
    assert DecisionTree.load(tmp_path / "t.json").edit_log == tree.edit_log


# ---------------------------------------------------------------------------- sizes
def test_metadata_is_bounded_on_load_and_save(tmp_path: Path) -> None:
    data = small().to_dict()
    data["metadata"] = {"blob": "x" * (MAX_METADATA_CHARS + 1)}
    with pytest.raises(TreeFormatError, match=rf"metadata is \d+ characters of JSON; at most {MAX_METADATA_CHARS}"):
        DecisionTree.from_dict(data)
    tree = small()
    tree.metadata = {"blob": "x" * (MAX_METADATA_CHARS + 1)}
    with pytest.raises(TreeStructureError, match="metadata is"):
        tree.save(tmp_path / "big.json")
    assert not (tmp_path / "big.json").exists()


def test_names_are_bounded_and_long_values_do_not_make_long_messages() -> None:
    data = small().to_dict()
    data["feature_names"] = ["a" * (MAX_NAME_CHARS + 1), "b"]
    with pytest.raises(TreeFormatError, match=rf"feature_names\[0\] is {MAX_NAME_CHARS + 1} char"):
        DecisionTree.from_dict(data)
    data = small().to_dict()
    data["metadata"] = {"k" * 20_000: float("nan")}  # a 20k-character key, a bad value
    with pytest.raises(TreeFormatError) as info:
        DecisionTree.from_dict(data)
    assert len(str(info.value)) < 500
    data = small().to_dict()
    data["feature_names"] = ["f"] * 200_000
    with pytest.raises(TreeFormatError) as info:
        DecisionTree.from_dict(data)
    assert "200000 feature names" in str(info.value) and len(str(info.value)) < 500
    data = small().to_dict()
    data["nodes"] = {f"k{i}": [] for i in range(200_000)}
    with pytest.raises(TreeFormatError) as info:
        DecisionTree.from_dict(data)
    assert len(str(info.value)) < 600


@pytest.mark.parametrize(
    ("layout", "message"),
    [
        ([{}, {}], "layout: "),
        ([{"name": "a", "group": "goal"}, {"name": "a", "group": "goal"}], "'a'"),
        ([{"name": "a", "group": "goal"}, {"name": "b", "group": "grid", "ring": -1}], "ring"),
    ],
)
def test_layout_entries_are_validated_on_load(layout: list, message: str) -> None:
    data = small().to_dict()
    data["layout"] = layout
    with pytest.raises(TreeFormatError, match=message):
        DecisionTree.from_dict(data)
    with pytest.raises(TreeStructureError):
        small().layout = layout


# ---------------------------------------------------------------------------- text output
def chain(depth: int) -> DecisionTree:
    """A valid chain: every inner node's left child is a leaf, its right child the next split."""
    n = 2 * depth + 1
    feature, threshold = np.full(n, -1), np.zeros(n)
    left, right, action = np.full(n, -1), np.full(n, -1), np.zeros(n, dtype=int)
    for d in range(depth):
        i = 2 * d
        feature[i], threshold[i], left[i], right[i] = 0, float(d), i + 1, i + 2
        action[i + 1] = d % 2
    return DecisionTree(feature=feature, threshold=threshold, left=left, right=right,
                        action=action, n_features=1)


def test_text_is_produced_line_by_line() -> None:
    tree = chain(5000)
    lines = iter_text(tree)
    first = next(lines)
    assert first == "|--- x[0] <= 0.00"
    rest = list(lines)
    assert len(rest) + 1 == 2 * 5000 + 5001  # two lines per split, one per leaf
    small_tree = chain(40)
    assert export_text(small_tree) == "".join(line + "\n" for line in iter_text(small_tree))


def test_decimals_are_bounded() -> None:
    with pytest.raises(TreeExportError, match=f"decimals must be an integer from 0 to {MAX_DECIMALS}"):
        export_text(small(), decimals=1_000_000_000)
    assert "<= 0." + "0" * MAX_DECIMALS in export_text(small(), decimals=MAX_DECIMALS)


def test_saved_json_is_unchanged(tmp_path: Path) -> None:
    """The checks add no field: a file saved now has the same keys and log as before."""
    tree = long_log(20)
    tree.save(tmp_path / "t.json")
    data = json.loads((tmp_path / "t.json").read_text())
    assert sorted(data) == sorted(tree.to_dict())
