"""Versioned JSON files: exact round trips, and a typed error for every kind of bad file."""

from __future__ import annotations

import copy
import json
from pathlib import Path

import numpy as np
import pytest
from hypothesis import HealthCheck, given, settings
from hypothesis import strategies as st
from sklearn.tree import DecisionTreeClassifier

from msviper_gym.errors import MsviperError
from msviper_gym.tree import (
    LEAF,
    DecisionTree,
    TreeFormatError,
    TreeStructureError,
    load_tree,
    save_tree,
)
from msviper_gym.tree.io import FORMAT, SUPPORTED_VERSIONS, tree_from_dict

SETTINGS = settings(
    derandomize=True,
    deadline=None,
    database=None,
    max_examples=150,
    suppress_health_check=[HealthCheck.function_scoped_fixture],
)
F32 = np.float32
AWKWARD = [
    0.1,
    1.0 / 3.0,
    -0.0,
    5e-324,
    1e-300,
    2.5e38,
    -1e300,
    (1.0 + float(np.nextafter(F32(1.0), F32(2.0)))) / 2,
]


def walk(tree: DecisionTree, X: np.ndarray) -> np.ndarray:
    X32 = np.asarray(X, dtype=np.float64).astype(np.float32)
    out = np.empty(len(X32), dtype=np.int64)
    for r, x in enumerate(X32):
        i = 0
        while tree.left[i] != LEAF:
            i = tree.left[i] if x[tree.feature[i]] <= tree.threshold[i] else tree.right[i]
        out[r] = tree.action[i]
    return out


def edited_tree(seed: int = 0) -> tuple[DecisionTree, np.ndarray]:
    """A fitted tree with every kind of edit in its log, detached rows and awkward thresholds."""
    rng = np.random.default_rng(seed)
    X = rng.normal(size=(300, 4))
    y = (np.floor(X[:, 0] * 2) + (X[:, 1] > 0) + rng.integers(0, 2, 300)) % 4
    clf = DecisionTreeClassifier(max_depth=5, random_state=seed).fit(X, y.astype(int))
    tree = DecisionTree.from_sklearn(
        clf,
        feature_names=["goal_dist", "goal_angle", 'ring "0"', "prev\naction"],
        action_names=["fwd", "right", "left", "stop"],
        layout=[
            {"name": f"f{i}", "group": "goal" if i < 2 else "grid", "lag": None} for i in range(4)
        ],
        metadata={"env": "MSViper/Indoor-v0", "seed": np.int64(seed), "run": {"iters": [1, 2.5]}},
    )
    inner = [i for i in range(tree.node_count) if tree.left[i] != LEAF]
    tree.prune(next(i for i in inner if tree.node_depth[i] == 2))
    slow = tree.add_action("slow")
    leaf = int(np.flatnonzero(tree.is_leaf)[0])
    tree.split_leaf(leaf, feature=2, threshold=0.5, left_action=slow, right_action=0)
    tree.set_feature(inner[1], 3, threshold=-0.25)
    tree.set_leaf_action(int(np.flatnonzero(tree.is_leaf)[-1]), slow)
    live_inner = [i for i in tree.preorder.tolist() if tree.left[i] != LEAF]
    for node, t in zip(live_inner[2:], AWKWARD, strict=False):
        tree.set_threshold(node, t)
    return tree, X


def assert_same(a: DecisionTree, b: DecisionTree) -> None:
    for name in ("feature", "left", "right", "action", "n_node_samples", "detached"):
        np.testing.assert_array_equal(getattr(a, name), getattr(b, name))
    np.testing.assert_array_equal(a.threshold.view(np.uint64), b.threshold.view(np.uint64))  # bits
    assert (a.n_features, a.feature_names, a.action_names) == (
        b.n_features,
        b.feature_names,
        b.action_names,
    )
    assert a.layout == b.layout and a.metadata == b.metadata and a.edit_log == b.edit_log


# ---------------------------------------------------------------------------- round trips
def test_dict_round_trip_is_exact() -> None:
    tree, X = edited_tree()
    data = tree.to_dict()
    assert (data["format"], data["version"]) == (FORMAT, 1) and data[
        "node_count"
    ] == tree.node_count
    assert data["metadata"]["seed"] == 0 and type(data["metadata"]["seed"]) is int
    back = DecisionTree.from_dict(json.loads(json.dumps(data)))
    assert_same(tree, back)
    np.testing.assert_array_equal(back.predict(X), tree.predict(X))
    assert back.n_plus() == tree.n_plus() > 0
    assert back.edited_nodes() == tree.edited_nodes()
    assert back.to_dict() == data


def test_file_round_trip(tmp_path: Path) -> None:
    tree, X = edited_tree(1)
    path = tmp_path / "policy.tree.json"
    tree.save(path)
    assert [p.name for p in tmp_path.iterdir()] == ["policy.tree.json"]  # no temporary left over
    assert path.stat().st_mode & 0o777 == 0o644
    text = path.read_text(encoding="utf-8")
    assert text.startswith('{\n  "format": "msviper-gym/tree",\n  "version": 1,')
    assert json.loads(text)["nodes"]["threshold"] == tree.threshold.tolist()
    back = DecisionTree.load(path)
    assert_same(tree, back)
    np.testing.assert_array_equal(back.predict(X), walk(tree, X))
    save_tree(back, str(tmp_path / "again.json"))
    assert (tmp_path / "again.json").read_text(encoding="utf-8") == text
    assert_same(load_tree(tmp_path / "again.json"), tree)
    bits = set(back.threshold.view(np.uint64).tolist())
    assert all(int(np.float64(t).view(np.uint64)) in bits for t in AWKWARD)  # -0.0 included


def test_single_leaf_and_compacted_trees_round_trip(tmp_path: Path) -> None:
    leaf = DecisionTree(
        feature=[-1], threshold=[0.0], left=[-1], right=[-1], action=[2], n_features=0
    )
    leaf.save(tmp_path / "leaf.json")
    assert_same(DecisionTree.load(tmp_path / "leaf.json"), leaf)
    tree, _X = edited_tree(2)
    tree.compact()
    tree.set_leaf_action(int(np.flatnonzero(tree.is_leaf)[0]), 1)
    tree.save(tmp_path / "c.json")
    back = DecisionTree.load(tmp_path / "c.json")
    assert_same(back, tree)
    assert back.n_plus(since=len(back.edit_log) - 1) == 1


def test_save_refuses_what_json_cannot_hold(tmp_path: Path) -> None:
    tree, _ = edited_tree()
    tree.metadata["when"] = object()
    with pytest.raises(TreeStructureError, match=r"metadata\['when'\] is a object"):
        tree.save(tmp_path / "x.json")
    tree.metadata["when"] = float("nan")
    with pytest.raises(TreeStructureError, match=r"metadata\['when'\] is nan"):
        tree.to_dict()
    tree.metadata = {
        "deep": [
            [
                [
                    [
                        [
                            [
                                [
                                    [
                                        [
                                            [
                                                [
                                                    [
                                                        [
                                                            [
                                                                [
                                                                    [
                                                                        [
                                                                            [
                                                                                [
                                                                                    [
                                                                                        [
                                                                                            [
                                                                                                [
                                                                                                    [
                                                                                                        [
                                                                                                            [
                                                                                                                [
                                                                                                                    [
                                                                                                                        [
                                                                                                                            [
                                                                                                                                [
                                                                                                                                    [
                                                                                                                                        [
                                                                                                                                            [
                                                                                                                                                [
                                                                                                                                                    [
                                                                                                                                                        [
                                                                                                                                                            [
                                                                                                                                                                [
                                                                                                                                                                    [
                                                                                                                                                                        [
                                                                                                                                                                            [
                                                                                                                                                                                [
                                                                                                                                                                                    [
                                                                                                                                                                                        [
                                                                                                                                                                                            [
                                                                                                                                                                                                [
                                                                                                                                                                                                    [
                                                                                                                                                                                                        [
                                                                                                                                                                                                            [
                                                                                                                                                                                                                [
                                                                                                                                                                                                                    [
                                                                                                                                                                                                                        [
                                                                                                                                                                                                                            [
                                                                                                                                                                                                                                [
                                                                                                                                                                                                                                    [
                                                                                                                                                                                                                                        [
                                                                                                                                                                                                                                            [
                                                                                                                                                                                                                                                [
                                                                                                                                                                                                                                                    [
                                                                                                                                                                                                                                                        [
                                                                                                                                                                                                                                                            [
                                                                                                                                                                                                                                                                [
                                                                                                                                                                                                                                                                    [
                                                                                                                                                                                                                                                                        1
                                                                                                                                                                                                                                                                    ]
                                                                                                                                                                                                                                                                ]
                                                                                                                                                                                                                                                            ]
                                                                                                                                                                                                                                                        ]
                                                                                                                                                                                                                                                    ]
                                                                                                                                                                                                                                                ]
                                                                                                                                                                                                                                            ]
                                                                                                                                                                                                                                        ]
                                                                                                                                                                                                                                    ]
                                                                                                                                                                                                                                ]
                                                                                                                                                                                                                            ]
                                                                                                                                                                                                                        ]
                                                                                                                                                                                                                    ]
                                                                                                                                                                                                                ]
                                                                                                                                                                                                            ]
                                                                                                                                                                                                        ]
                                                                                                                                                                                                    ]
                                                                                                                                                                                                ]
                                                                                                                                                                                            ]
                                                                                                                                                                                        ]
                                                                                                                                                                                    ]
                                                                                                                                                                                ]
                                                                                                                                                                            ]
                                                                                                                                                                        ]
                                                                                                                                                                    ]
                                                                                                                                                                ]
                                                                                                                                                            ]
                                                                                                                                                        ]
                                                                                                                                                    ]
                                                                                                                                                ]
                                                                                                                                            ]
                                                                                                                                        ]
                                                                                                                                    ]
                                                                                                                                ]
                                                                                                                            ]
                                                                                                                        ]
                                                                                                                    ]
                                                                                                                ]
                                                                                                            ]
                                                                                                        ]
                                                                                                    ]
                                                                                                ]
                                                                                            ]
                                                                                        ]
                                                                                    ]
                                                                                ]
                                                                            ]
                                                                        ]
                                                                    ]
                                                                ]
                                                            ]
                                                        ]
                                                    ]
                                                ]
                                            ]
                                        ]
                                    ]
                                ]
                            ]
                        ]
                    ]
                ]
            ]
        ]
    }
    with pytest.raises(TreeStructureError, match="nested more than 64 levels"):
        tree.to_dict()
    tree.metadata = {1: "x"}
    with pytest.raises(TreeStructureError, match="keys must be str"):
        tree.to_dict()
    assert list(tmp_path.iterdir()) == []


# ---------------------------------------------------------------------------- bad files
def small() -> dict:
    """A 5-node tree's data: root x0<=0 -> leaf 1 | node 2: x1<=1 -> leaf 3 | leaf 4."""
    tree = DecisionTree(
        feature=[0, -1, 1, -1, -1],
        threshold=[0.0, 0, 1.0, 0, 0],
        left=[1, -1, 3, -1, -1],
        right=[2, -1, 4, -1, -1],
        action=[0, 1, 0, 2, 3],
        n_features=2,
    )
    tree.set_leaf_action(3, 1)
    return tree.to_dict()


def both(*changes):
    def change(d: dict) -> dict:
        for c in changes:
            d = c(d)
        return d

    return change


def setting(path: str, value):
    def change(d: dict) -> dict:
        keys = path.split(".")
        target = d
        for k in keys[:-1]:
            target = target[int(k)] if isinstance(target, list) else target[k]
        last = keys[-1]
        if isinstance(target, list):
            target[int(last)] = value
        elif value is DELETE:
            del target[last]
        else:
            target[last] = value
        return d

    return change


DELETE = object()

BAD_DATA = [
    (setting("format", "sklearn/tree"), r"not an msviper-gym tree: format is 'sklearn/tree'"),
    (setting("version", 2), r"version 2 is not supported; this msviper-gym reads versions \[1\]"),
    (setting("version", "1"), "version '1' is not supported"),
    (setting("nodes", DELETE), r"missing keys \['nodes'\]"),
    (setting("extra", 1), r"unknown keys \['extra'\]"),
    (setting("node_count", "5"), r"node_count must be an integer in \[1, 10000000\], got '5'"),
    (setting("node_count", 10**9), r"node_count must be an integer in \[1, 10000000\]"),
    (setting("node_count", 6), "nodes.feature has 5 entries; node_count says 6"),
    (setting("node_count", True), "node_count must be an integer"),
    (setting("n_features", -1), "n_features must be an integer in"),
    (setting("nodes.feature.2", 1.5), "node 2: feature is 1.5; expected an integer"),
    (setting("nodes.feature.2", True), "node 2: feature is True; expected an integer"),
    (setting("nodes.left.2", 2**70), "node 2: left .* is out of range"),
    (setting("nodes.threshold.2", "1.0"), "node 2: threshold is '1.0'; expected a number"),
    (setting("nodes.threshold.2", 1e999), "node 2 has threshold inf; thresholds must be finite"),
    (setting("nodes.threshold.2", 10**400), "thresholds must be finite"),
    (setting("nodes.right", [2, -1, 4, -1]), "nodes.right has 4 entries; node_count says 5"),
    (setting("nodes.action", None), "nodes.action must be a list"),
    (setting("nodes.leaf", [0] * 5), "nodes must hold exactly"),
    (setting("nodes", [1, 2]), "nodes must hold exactly"),
    (
        setting("nodes.left.2", 99),
        r"node 2: left child 99 is out of range; expected -1 \(leaf\) or a node id in \[0, 5\)",
    ),
    (setting("nodes.left.2", 0), "node 0 .*the root.* is a child of node 2: the tree has a cycle"),
    (setting("nodes.left.2", 2), r"node 2 is a child of several nodes \[0, 2\]"),
    (setting("nodes.right.2", 1), r"node 1 is a child of several nodes \[0, 2\]"),
    (setting("nodes.right.2", -1), "node 2 has one child"),
    (setting("nodes.feature.2", -1), "inner node 2 has the leaf feature -1"),
    (setting("nodes.feature.2", 2), "inner node 2 splits on feature 2, out of range"),
    (setting("nodes.feature.3", 0), "leaf node 3 has feature 0"),
    (
        setting("nodes.action.4", 4),
        r"node 4 has action 4, out of range; expected an action id in \[0, 4\)",
    ),
    (setting("nodes.n_node_samples.1", -1), "n_node_samples -1"),
    (setting("feature_names", ["a"]), "got 1 feature names for n_features=2"),
    (setting("feature_names", "ab"), "feature_names must be a list"),
    (setting("action_names", []), "got 0 action names"),
    (setting("layout", [{"a": 1}]), "layout has 1 records for n_features=2"),
    (setting("layout", [1, 2]), r"layout\[0\] is int; expected a dict"),
    (setting("metadata", []), "metadata must be an object"),
    (setting("detached", [7]), r"detached must be a list of node ids in \[0, 5\)"),
    (setting("detached", [3, 3]), "detached lists a node id twice"),
    (setting("detached", [3]), "node 3 is marked detached but is reachable"),
    (setting("edit_log", {}), "edit_log must be a list"),
    (setting("edit_log.0.kind", "rotate"), r"edit_log\[0\]: unknown edit kind 'rotate'"),
    (setting("edit_log.0.nodes", [-1]), "nodes must be a list of node ids"),
    (setting("edit_log.0.changes", [[3, None]]), r"changes\[0\] must be \[node, before, after\]"),
    (setting("edit_log.0.changes.0.2.4", 0), "set_leaf_action record says action 1 but node 3"),
    (
        both(setting("edit_log.0.changes.0.1.5", 7), setting("edit_log.0.changes.0.2.5", 7)),
        "edit log does not fit the tree.*left node 3 as",
    ),
    (setting("edit_log.0.changes.0.1.1", float("inf")), "threshold must be a finite number"),
    (
        setting("edit_log.0.changes.0.1.0", 7),
        r"set_leaf_action record may change only \['action'\], but node 3 changes \['action', 'f",
    ),
    (setting("edit_log.0.before", [1]), r"edit_log\[0\]: before must be an object"),
    (setting("edit_log.0.extra", 1), r"edit_log\[0\] has keys"),
]


@pytest.mark.parametrize(("change", "message"), BAD_DATA)
def test_bad_data_raises_tree_format_error(change, message, tmp_path: Path) -> None:
    data = change(small())
    with pytest.raises(TreeFormatError, match=message) as info:
        DecisionTree.from_dict(data)
    assert isinstance(info.value, MsviperError) and isinstance(info.value, ValueError)
    path = tmp_path / "bad.json"
    path.write_text(json.dumps(data).replace("Infinity", "1e999"), encoding="utf-8")
    with pytest.raises(TreeFormatError, match=message):
        load_tree(path)


def test_unreachable_nodes_must_be_marked_detached() -> None:
    data = small()
    data["nodes"]["left"][2] = data["nodes"]["right"][2] = -1
    data["nodes"]["feature"][2] = -1
    data["edit_log"] = []
    with pytest.raises(TreeFormatError, match="node 3 is unreachable from the root and not marked"):
        DecisionTree.from_dict(copy.deepcopy(data))
    data["detached"] = [3, 4]
    tree = DecisionTree.from_dict(data)
    assert (tree.n_nodes, tree.node_count) == (3, 5)


def test_forged_add_action_record_is_refused() -> None:
    data = small()
    data["action_names"].append("new")
    data["nodes"]["action"][4] = 4
    data["edit_log"].append(
        {
            "kind": "add_action",
            "nodes": [],
            "before": {"n_actions": 4},
            "after": {"n_actions": 5, "name": "new"},
            "changes": [],
        }
    )
    with pytest.raises(TreeFormatError, match="cannot undo add_action: node 4 uses action 4"):
        DecisionTree.from_dict(data)


@pytest.mark.parametrize(
    ("content", "message"),
    [
        (b"", "malformed JSON at line 1 column 1.*truncated"),
        (b'{\n  "format": "msviper-gym/tree",\n  "vers', "malformed JSON at line 3.*truncated"),
        (b"{'format': 1}", "malformed JSON at line 1 column 2"),
        (b"\xff\xfe{}", "not a UTF-8 text file"),
        (b"[1, 2]", "expected a JSON object, got list"),
        (b"null", "expected a JSON object, got NoneType"),
        (b"[" * 100_000 + b"]" * 100_000, "nested too deeply"),
        (b'{"a": 1, "a": 2}', "the key 'a' appears twice"),
        (b'{"format": NaN}', "the JSON constant NaN"),
        (b'{"format": -Infinity}', "the JSON constant -Infinity"),
        (b'{"format": ' + b"1" * 5000 + b"}", "unreadable JSON value"),
    ],
)
def test_unreadable_files(content: bytes, message: str, tmp_path: Path) -> None:
    path = tmp_path / "bad.json"
    path.write_bytes(content)
    with pytest.raises(TreeFormatError, match=message):
        load_tree(path)


def test_truncated_files_and_size_cap(tmp_path: Path) -> None:
    tree, _ = edited_tree(3)
    path = tmp_path / "t.json"
    tree.save(path)
    raw = path.read_bytes()
    for cut in range(0, len(raw) - 2, max(1, len(raw) // 97)):
        path.write_bytes(raw[:cut])
        with pytest.raises(TreeFormatError, match=r"malformed JSON|not a UTF-8"):
            load_tree(path)
    path.write_bytes(raw)
    with pytest.raises(TreeFormatError, match=f"larger than {len(raw) - 1} bytes"):
        load_tree(path, max_bytes=len(raw) - 1)
    assert_same(load_tree(path, max_bytes=len(raw)), tree)
    with pytest.raises(FileNotFoundError):
        load_tree(tmp_path / "missing.json")


def test_deeply_nested_metadata_in_a_file_is_refused() -> None:
    data = small()
    inner: list = []
    data["metadata"] = {"deep": inner}
    for _ in range(200):
        inner.append([])
        inner = inner[0]
    with pytest.raises(TreeFormatError, match="nested more than 64 levels"):
        DecisionTree.from_dict(data)


def test_supported_versions_are_listed() -> None:
    assert SUPPORTED_VERSIONS == (1,)


# ---------------------------------------------------------------------------- fuzzing
@pytest.fixture(scope="module")
def valid_file() -> tuple[str, np.ndarray]:
    tree, X = edited_tree(4)
    from msviper_gym.tree.io import _dumps

    return _dumps(tree.to_dict()), X


def check_loads_or_format_error(text_or_data, X: np.ndarray, tmp_path: Path | None = None) -> None:
    try:
        if isinstance(text_or_data, bytes):
            assert tmp_path is not None
            path = tmp_path / "fuzz.json"
            path.write_bytes(text_or_data)
            tree = load_tree(path)
        else:
            tree = tree_from_dict(text_or_data)
    except TreeFormatError:
        return
    tree.validate()  # whatever loads is a valid tree that predicts by the rule
    Xs = (
        X[:, : tree.n_features] if tree.n_features <= X.shape[1] else np.zeros((5, tree.n_features))
    )
    np.testing.assert_array_equal(tree.predict(Xs), walk(tree, Xs))
    tree.reference().validate()


JSONISH = st.sampled_from(
    [*list('{}[]",:0123456789-.eE \n'), "null", "true", "NaN", "1e999", '"x"', "-1"]
)


@SETTINGS
@given(
    st.lists(
        st.tuples(
            st.sampled_from(["delete", "insert", "replace", "duplicate", "truncate"]),
            st.floats(0, 1),
            st.integers(1, 40),
            JSONISH,
        ),
        min_size=1,
        max_size=4,
    )
)
def test_fuzzed_text_loads_or_raises_tree_format_error(valid_file, tmp_path: Path, edits) -> None:
    text, X = valid_file
    for op, where, size, piece in edits:
        k = int(where * len(text))
        if op == "delete":
            text = text[:k] + text[k + size :]
        elif op == "insert":
            text = text[:k] + piece + text[k:]
        elif op == "replace":
            text = text[:k] + piece + text[k + len(piece) :]
        elif op == "duplicate":
            text = text[:k] + text[k : k + size] + text[k:]
        else:
            text = text[:k]
    check_loads_or_format_error(text.encode("utf-8"), X, tmp_path)


JSON_VALUES = st.recursive(
    st.none()
    | st.booleans()
    | st.integers(-(2**70), 2**70)
    | st.integers(-3, 12)
    | st.floats(allow_nan=False)
    | st.text(max_size=5),
    lambda children: (
        st.lists(children, max_size=4) | st.dictionaries(st.text(max_size=5), children, max_size=3)
    ),
    max_leaves=8,
)


def paths(data, prefix=()):
    """Every (container, key) pair in parsed JSON data, iteratively."""
    out, stack = [], [data]
    while stack:
        node = stack.pop()
        items = node.items() if isinstance(node, dict) else enumerate(node)
        for k, v in items:
            out.append((node, k))
            if isinstance(v, dict | list):
                stack.append(v)
    return out


@SETTINGS
@given(
    st.lists(
        st.tuples(
            st.integers(0, 10**9), JSON_VALUES, st.sampled_from(["set", "small-int", "drop"])
        ),
        min_size=1,
        max_size=3,
    )
)
def test_fuzzed_values_load_or_raise_tree_format_error(valid_file, edits) -> None:
    text, X = valid_file
    data = json.loads(text)
    for pick, value, how in edits:
        spots = paths(data)
        container, key = spots[pick % len(spots)]
        if how == "drop":
            if isinstance(container, dict):
                del container[key]
            else:
                del container[key]
        elif how == "small-int":  # node-array style damage: ids near the valid range
            container[key] = (pick % 9) - 2
        else:
            container[key] = value
    check_loads_or_format_error(data, X)
