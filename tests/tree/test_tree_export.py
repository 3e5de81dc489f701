"""Exports of the decision tree: text, DOT, and standalone Python and C that predict bit for bit."""

from __future__ import annotations

import ast
import ctypes
import re
import shutil
import subprocess
import sys
from collections.abc import Callable, Sequence
from pathlib import Path

import numpy as np
import pytest
from hypothesis import given, settings
from hypothesis import strategies as st
from sklearn.tree import DecisionTreeClassifier
from sklearn.tree import export_text as sk_export_text

from msviper_gym.tree.core import LEAF, DecisionTree
from msviper_gym.tree.errors import TreeError, TreeStructureError
from msviper_gym.tree.export import (
    NESTED_MAX_DEPTH,
    TreeExportError,
    export_c,
    export_graphviz,
    export_python,
    export_text,
    float32_cut,
)

CC = shutil.which("cc") or shutil.which("gcc") or shutil.which("clang")
needs_cc = pytest.mark.skipif(CC is None, reason="no C compiler on this machine")
pytestmark = pytest.mark.filterwarnings("ignore:overflow encountered in cast:RuntimeWarning")
F32_MAX = float(np.finfo(np.float32).max)
F32_TINY = float(np.finfo(np.float32).smallest_subnormal)


# ---------------------------------------------------------------------------- trees and data
def fitted_tree(seed: int, *, n_features: int = 5, n_actions: int = 4, scale: float = 1.0,
                max_depth: int | None = 8, n: int = 600) -> DecisionTree:  # fmt: skip
    """A scikit-learn tree fitted to random labels (so it has many splits)."""
    rng = np.random.default_rng(seed)
    X = rng.normal(size=(n, n_features)) * scale
    y = (np.floor(X[:, 0] * 3 / scale) + (X[:, -1] > 0) + rng.integers(0, 2, n)) % n_actions
    clf = DecisionTreeClassifier(max_depth=max_depth, random_state=seed).fit(X, y.astype(int))
    names = [f"f{i}" for i in range(n_features)]
    return DecisionTree.from_sklearn(
        clf, feature_names=names, action_names=[f"a{k}" for k in range(n_actions)]
    )


class RawTree:
    """The node arrays and names an export reads, without DecisionTree's checks.

    ``DecisionTree`` refuses broken structures and infinite thresholds at construction (and its
    arrays are read-only), but the exports take any tree-like object and must check what they
    walk themselves; this stand-in lets the tests hand them such trees.
    """

    def __init__(self, **arrays: object) -> None:
        n_features = arrays.pop("n_features")
        for key in ("feature", "left", "right", "action", "n_node_samples"):
            setattr(self, key, np.array(arrays[key], dtype=np.int64))
        self.threshold = np.array(arrays["threshold"], dtype=np.float64)
        self.n_features = int(n_features)  # type: ignore[call-overload]
        self.feature_names = [f"x[{i}]" for i in range(self.n_features)]
        self.action_names = [str(a) for a in range(int(self.action.max()) + 1)]

    @property
    def node_count(self) -> int:
        return int(self.feature.shape[0])

    def to_tree(self) -> DecisionTree:
        return DecisionTree(
            feature=self.feature, threshold=self.threshold, left=self.left, right=self.right,
            action=self.action, n_node_samples=self.n_node_samples, n_features=self.n_features,
        )  # fmt: skip


def chain_arrays(depth: int, *, n_features: int = 3) -> RawTree:
    """A right-leaning chain: node 2k splits feature k % n_features at k, leaf 2k+1 returns k % 3."""
    n = 2 * depth + 1
    feature = np.full(n, LEAF)
    threshold = np.zeros(n)
    left = np.full(n, LEAF)
    right = np.full(n, LEAF)
    action = np.zeros(n, dtype=int)
    for k in range(depth):
        i = 2 * k
        feature[i], threshold[i], left[i], right[i] = k % n_features, float(k), i + 1, i + 2
        action[i + 1] = k % 3
    action[n - 1] = 1
    return RawTree(feature=feature, threshold=threshold, left=left, right=right, action=action,
                   n_node_samples=np.zeros(n), n_features=n_features)  # fmt: skip


def chain(depth: int, *, n_features: int = 3) -> DecisionTree:
    return chain_arrays(depth, n_features=n_features).to_tree()


EXTREME_THRESHOLDS = [
    0.0, -0.0, 0.5, -0.5, 1.0 / 3.0, -1.0 / 3.0, 0.1, 1e-7, -1e-7, 1e-30,
    F32_TINY, F32_TINY / 2, 3 * F32_TINY / 2, -F32_TINY, 5e-324, -5e-324, 1e-300,
    float(np.float32(0.1)), 16777217.0, -16777217.0, 3.0e38, -3.0e38,
    F32_MAX, -F32_MAX, F32_MAX + 2.0**103, -(F32_MAX + 2.0**103), F32_MAX + 2.0**102, 1e300,
    -1e300, float(np.finfo(np.float64).max), -float(np.finfo(np.float64).max),
]  # fmt: skip


def balanced_arrays(thresholds: list[float], *, n_features: int = 4, seed: int = 0) -> RawTree:
    """A complete tree of given split thresholds (breadth-first), features cycling."""
    rng = np.random.default_rng(seed)
    k = len(thresholds)
    n = 2 * k + 1
    feature = np.full(n, LEAF)
    threshold = np.zeros(n)
    left = np.full(n, LEAF)
    right = np.full(n, LEAF)
    for i, t in enumerate(thresholds):
        feature[i], threshold[i], left[i], right[i] = i % n_features, t, 2 * i + 1, 2 * i + 2
    return RawTree(feature=feature, threshold=threshold, left=left, right=right,
                   action=rng.integers(0, 6, n), n_node_samples=np.arange(n) + 10,
                   n_features=n_features)  # fmt: skip


def balanced(thresholds: list[float], *, n_features: int = 4, seed: int = 0) -> DecisionTree:
    return balanced_arrays(thresholds, n_features=n_features, seed=seed).to_tree()


def edge_values(thresholds: np.ndarray) -> np.ndarray:
    """Values at and around each threshold: itself, its float32 rounding and that rounding's
    float32 neighbours, its float64 neighbours, and the float64 cut and the cut's neighbours."""
    out: list[float] = []
    with np.errstate(over="ignore"):
        for t in np.asarray(thresholds, dtype=np.float64).tolist():
            f = np.float32(t)
            out += [t, float(f), float(np.nextafter(f, np.float32(np.inf))),
                    float(np.nextafter(f, np.float32(-np.inf))),
                    float(np.nextafter(t, np.inf)), float(np.nextafter(t, -np.inf))]  # fmt: skip
            if t == t:
                c = float32_cut(t)
                out += [c, float(np.nextafter(c, np.inf)), float(np.nextafter(c, -np.inf))]
    return np.array([v for v in out if np.isfinite(v)], dtype=np.float64)


def observations(tree: DecisionTree, n: int, seed: int) -> np.ndarray:
    """``n`` float64 observations: a third random, two thirds put on or next to thresholds."""
    rng = np.random.default_rng(seed)
    inner = tree.left != LEAF
    thr = tree.threshold[inner]
    scale = float(np.max(np.abs(thr[np.isfinite(thr)]), initial=1.0))
    X = rng.normal(size=(n, tree.n_features)) * min(scale, 1e300)
    special = edge_values(thr)
    if special.size:
        mask = rng.random(X.shape) < 2 / 3
        X[mask] = rng.choice(special, size=int(mask.sum()))
    return X


def reference_predict(tree: DecisionTree, X: np.ndarray) -> np.ndarray:
    """The tree's convention written out plainly: left when float32(x[f]) <= threshold."""
    with np.errstate(over="ignore"):
        X32 = np.asarray(X, dtype=np.float64).astype(np.float32)
    out = np.empty(len(X32), dtype=np.int64)
    for r, x in enumerate(X32):
        i = 0
        while tree.left[i] != LEAF:
            i = tree.left[i] if x[tree.feature[i]] <= tree.threshold[i] else tree.right[i]
        out[r] = tree.action[i]
    return out


def load_python(source: str, name: str = "policy") -> Callable[[Sequence[float]], int]:
    """Exec the source with nothing but the three builtins it may use."""
    namespace: dict = {"__builtins__": {"float": float, "len": len, "ValueError": ValueError}}
    exec(compile(source, "<export>", "exec"), namespace)
    return namespace[name]


def run_python(source: str, X: np.ndarray, name: str = "policy") -> np.ndarray:
    fn = load_python(source, name)
    return np.array([fn(row) for row in X.tolist()], dtype=np.int64)


HARNESS = r"""
int {name}(const float *obs);
void run_batch(const float *X, long n, long d, int *out)
{{
    long r;
    for (r = 0; r < n; ++r)
        out[r] = {name}(X + r * d);
}}
"""


def compile_c(source: str, tmp_path: Path, name: str = "policy") -> ctypes.CDLL:
    """Compile the export strictly (C99, pedantic, warnings are errors) into a shared library."""
    assert CC is not None
    src = tmp_path / f"{name}.c"
    src.write_text(source)
    harness = tmp_path / "harness.c"
    harness.write_text(HARNESS.format(name=name))
    lib = tmp_path / f"lib{name}.so"
    flags = ["-std=c99", "-pedantic", "-Wall", "-Wextra", "-Werror", "-O1", "-shared", "-fPIC"]
    proc = subprocess.run([CC, *flags, str(src), str(harness), "-o", str(lib)],
                          capture_output=True, text=True)  # fmt: skip
    assert proc.returncode == 0, proc.stderr
    dll = ctypes.CDLL(str(lib))
    dll.run_batch.argtypes = [ctypes.c_void_p, ctypes.c_long, ctypes.c_long, ctypes.c_void_p]
    dll.run_batch.restype = None
    return dll


def run_c(dll: ctypes.CDLL, X: np.ndarray) -> np.ndarray:
    with np.errstate(over="ignore"):
        X32 = np.ascontiguousarray(X, dtype=np.float32)
    out = np.zeros(len(X32), dtype=np.int32)
    dll.run_batch(X32.ctypes.data, len(X32), X32.shape[1], out.ctypes.data)
    return out.astype(np.int64)


TREES = {
    "fitted-unit": lambda: fitted_tree(1),
    "fitted-deep": lambda: fitted_tree(2, n_features=8, n_actions=6, max_depth=None, n=2000),
    "fitted-huge-scale": lambda: fitted_tree(3, scale=1e30),
    "fitted-tiny-scale": lambda: fitted_tree(4, scale=1e-35),
    "extremes": lambda: balanced(EXTREME_THRESHOLDS),
    "chain-40": lambda: chain(40),
}


# ---------------------------------------------------------------------------- float32_cut
def f32(x: float) -> float:
    """float32 rounding as a Python float (a bare np.float32 would pull the other operand of a
    comparison down to float32 too: NumPy 2 treats Python floats as "weak")."""
    with np.errstate(over="ignore"):
        return float(np.float32(x))


@settings(max_examples=300, deadline=None)
@given(st.floats(allow_nan=False), st.integers(-3, 3))
def test_float32_cut_is_the_largest_float64_on_the_left(t: float, k: int) -> None:
    c = float32_cut(t)
    assert f32(c) <= t
    if c != np.inf:
        assert not f32(float(np.nextafter(c, np.inf))) <= t
    # and any value near the cut or the threshold compares the same way
    for x in (c, t, f32(t)):
        if np.isfinite(x):
            y = x
            with np.errstate(over="ignore"):
                for _ in range(abs(k)):
                    y = float(np.nextafter(y, np.inf if k > 0 else -np.inf))
            assert (f32(y) <= t) == (y <= c)


@settings(max_examples=200, deadline=None)
@given(st.floats(allow_nan=False), st.floats(allow_nan=True))
def test_float32_cut_agrees_with_float32_comparison(t: float, x: float) -> None:
    assert (f32(x) <= t) == (x <= float32_cut(t))


def test_float32_cut_extremes() -> None:
    assert float32_cut(np.inf) == np.inf
    assert float32_cut(F32_MAX) == np.nextafter(F32_MAX + 2.0**103, -np.inf)
    assert float32_cut(-np.inf) == -(F32_MAX + 2.0**103)  # ties at -overflow round to -inf
    assert float32_cut(0.0) == F32_TINY / 2  # the tie 2**-150 rounds to +0 (even)
    assert float32_cut(1.0) == 1.0 + 2.0**-24  # the tie rounds to 1.0 (even mantissa)
    assert float32_cut(1.0 + 2.0**-23) == np.nextafter(1.0 + 3 * 2.0**-24, -np.inf)  # odd
    with pytest.raises(TreeExportError):
        float32_cut(float("nan"))


# ---------------------------------------------------------------------------- Python and C agree
@pytest.mark.parametrize("key", list(TREES))
@pytest.mark.parametrize("style", ["auto", "table"])
def test_python_matches_predict(key: str, style: str) -> None:
    tree = TREES[key]()
    X = observations(tree, 10_000, seed=len(key))
    expected = tree.predict(X)
    np.testing.assert_array_equal(run_python(export_python(tree, style=style), X), expected)


@needs_cc
@pytest.mark.parametrize("key", list(TREES))
def test_c_matches_predict(key: str, tmp_path: Path) -> None:
    tree = TREES[key]()
    X = observations(tree, 10_000, seed=len(key) + 7)
    dll = compile_c(export_c(tree), tmp_path)
    np.testing.assert_array_equal(run_c(dll, X), tree.predict(X))


@settings(max_examples=12, deadline=None)
@given(st.integers(0, 2**32 - 1))
def test_python_matches_predict_on_random_fitted_trees(seed: int) -> None:
    rng = np.random.default_rng(seed)
    tree = fitted_tree(seed, n_features=int(rng.integers(1, 6)), n_actions=int(rng.integers(2, 7)),
                       scale=float(10.0 ** rng.integers(-20, 21)), n=300)  # fmt: skip
    X = observations(tree, 2000, seed=seed)
    np.testing.assert_array_equal(run_python(export_python(tree), X), tree.predict(X))


def test_non_finite_observations_follow_the_convention(tmp_path: Path) -> None:
    """NaN goes right at every split; +-inf (and values past float32 range) compare as inf."""
    tree = balanced_arrays([*EXTREME_THRESHOLDS, np.inf, -np.inf])  # DecisionTree refuses inf
    rng = np.random.default_rng(5)
    specials = np.array([np.nan, np.inf, -np.inf, 1e39, -1e39, F32_MAX + 2.0**103,
                         np.nextafter(F32_MAX + 2.0**103, -np.inf), 0.0, -0.0])  # fmt: skip
    X = rng.choice(np.concatenate([specials, edge_values(np.array(EXTREME_THRESHOLDS))]),
                   size=(3000, tree.n_features))  # fmt: skip
    expected = reference_predict(tree, X)
    np.testing.assert_array_equal(run_python(export_python(tree), X), expected)
    np.testing.assert_array_equal(run_python(export_python(tree, style="table"), X), expected)
    if CC is not None:
        np.testing.assert_array_equal(run_c(compile_c(export_c(tree), tmp_path), X), expected)
    all_nan = np.full((1, tree.n_features), np.nan)
    rightmost = 0
    while tree.left[rightmost] != LEAF:
        rightmost = int(tree.right[rightmost])
    assert run_python(export_python(tree), all_nan)[0] == tree.action[rightmost]
    # the reference is the tree's own convention: it agrees with predict where predict answers
    finite_tree = balanced(EXTREME_THRESHOLDS)
    no_nan = ~np.isnan(X).any(axis=1)
    np.testing.assert_array_equal(
        finite_tree.predict(X[no_nan]), reference_predict(finite_tree, X[no_nan])
    )


def test_python_accepts_numpy_float32_rows() -> None:
    """numpy scalars are converted with float(): no float32 comparison sneaks in."""
    tree = TREES["extremes"]()
    X = observations(tree, 2000, seed=9).astype(np.float32)
    fn = load_python(export_python(tree))
    got = np.array([fn(row) for row in X])  # rows are float32 arrays
    np.testing.assert_array_equal(got, tree.predict(X))
    with pytest.raises(ValueError, match="expected 4 features, got 3"):
        fn([0.0, 1.0, 2.0])


@pytest.mark.parametrize("depth", [1500, 20_000])
def test_deep_chain_exports_without_recursion(depth: int, tmp_path: Path) -> None:
    tree = chain(depth)
    assert depth > sys.getrecursionlimit()
    X = np.random.default_rng(0).uniform(-1, depth + 1, size=(300, tree.n_features))
    X[:100] = np.floor(X[:100])  # right on the integer thresholds
    expected = tree.predict(X)
    source = export_python(tree)  # auto: the table form
    assert "while f >= 0:" in source
    np.testing.assert_array_equal(run_python(source, X), expected)
    if depth == 1500:  # text indentation grows with depth: a 20,000-deep chain is ~1 GB of it
        text = export_text(tree)
        assert text.count("\n") == 3 * depth + 1  # two split lines per inner node, one per leaf
        assert text.splitlines()[-1] == "|   " * depth + "|--- action: 1"
    dot = export_graphviz(tree)
    assert dot.count(" -> ") == 2 * depth
    if CC is not None and depth == 1500:
        np.testing.assert_array_equal(run_c(compile_c(export_c(tree), tmp_path), X), expected)


def test_nested_style_is_readable_and_limited() -> None:
    tree = TREES["fitted-unit"]()
    source = export_python(tree, style="nested")
    assert "while" not in source
    assert "# f0 <= " in source and "return " in source
    chain_src = export_python(chain(NESTED_MAX_DEPTH), style="nested")
    assert chain_src.count("if float(obs[") == NESTED_MAX_DEPTH
    with pytest.raises(TreeExportError, match="style='table'"):
        export_python(chain(NESTED_MAX_DEPTH + 1), style="nested")
    with pytest.raises(TreeExportError, match="style"):
        export_python(tree, style="flat")  # type: ignore[arg-type]


def test_python_source_imports_nothing() -> None:
    for key in ("fitted-unit", "extremes"):
        for style in ("nested", "table"):
            source = export_python(TREES[key](), style=style, name="drive")
            module = ast.parse(source)
            assert not [n for n in ast.walk(module) if isinstance(n, (ast.Import, ast.ImportFrom))]
            (fn,) = module.body
            assert isinstance(fn, ast.FunctionDef) and fn.name == "drive"
            assert ast.get_docstring(fn)
            called = {n.func.id for n in ast.walk(module) if isinstance(n, ast.Call)
                      and isinstance(n.func, ast.Name)}  # fmt: skip
            assert called <= {"float", "len", "ValueError"}


@needs_cc
def test_c_source_is_standalone(tmp_path: Path) -> None:
    """It compiles alone into an object file and into a program with its own main."""
    tree = TREES["fitted-unit"]()
    source = export_c(tree, name="nav_policy")
    assert "#include" not in source
    (tmp_path / "p.c").write_text(source)
    main = tmp_path / "main.c"
    X = observations(tree, 5, seed=1).astype(np.float32)
    rows = ",".join("{" + ",".join(f"{v:.9g}f" for v in row) + "}" for row in X)
    main.write_text(
        "#include <stdio.h>\nint nav_policy(const float *obs);\n"
        f"static const float X[5][5] = {{{rows}}};\n"
        'int main(void) { int r; for (r = 0; r < 5; ++r) printf("%d\\n", nav_policy(X[r]));'
        " return 0; }\n"
    )
    exe = tmp_path / "prog"
    flags = ["-std=c99", "-pedantic", "-Wall", "-Wextra", "-Werror"]
    subprocess.run([CC, *flags, "-c", str(tmp_path / "p.c"), "-o", str(tmp_path / "p.o")],
                   check=True)  # fmt: skip
    subprocess.run([CC, *flags, str(main), str(tmp_path / "p.o"), "-o", str(exe)], check=True)
    out = subprocess.run([str(exe)], capture_output=True, text=True, check=True).stdout
    assert [int(v) for v in out.split()] == tree.predict(X).tolist()


def test_c_includes_math_only_for_infinite_thresholds() -> None:
    source = export_c(balanced_arrays([0.5, np.inf, -np.inf]))  # type: ignore[arg-type]
    assert "#include <math.h>" in source and "INFINITY" in source
    assert "0.5," in source


@pytest.mark.parametrize(
    "bad",
    ["", "9lives", "my-policy", "politique_é", "class", "int", "float", "while", "main", "_Bool",
     "__p", "_P", "len", "print", None, 3],
)  # fmt: skip
def test_bad_function_names(bad: object) -> None:
    tree = TREES["fitted-unit"]()
    for export in (export_python, export_c):
        if export is export_c and bad in ("len", "print"):
            continue  # Python builtins are fine names in C
        with pytest.raises(TreeExportError, match="name"):
            export(tree, name=bad)  # type: ignore[arg-type]
    assert issubclass(TreeExportError, TreeError) and issubclass(TreeExportError, ValueError)


def test_good_function_name_used_everywhere(tmp_path: Path) -> None:
    tree = TREES["fitted-unit"]()
    assert "def my_policy_2(obs) -> int:" in export_python(tree, name="my_policy_2")
    source = export_c(tree, name="my_policy_2")
    assert "int my_policy_2(const float *obs)" in source
    assert "static const double my_policy_2_threshold[" in source


# ---------------------------------------------------------------------------- structure checks
def broken(kind: str) -> RawTree:
    tree = chain_arrays(3)
    if kind == "cycle":
        tree.right[4] = 0
        tree.left[4] = 5
    elif kind == "shared":
        tree.right[2] = 1
    elif kind == "out-of-range":
        tree.left[2] = 99
    elif kind == "one-child":
        tree.right[2] = LEAF
    elif kind == "nan":
        tree.threshold[2] = np.nan
    elif kind == "bad-feature":
        tree.feature[0] = 3
    return tree


@pytest.mark.parametrize(
    ("kind", "message"),
    [("cycle", "reached twice"), ("shared", "reached twice"), ("out-of-range", "child 99"),
     ("one-child", "one child"), ("nan", "NaN"), ("bad-feature", "feature 3")],
)  # fmt: skip
def test_broken_trees_are_refused(kind: str, message: str) -> None:
    tree = broken(kind)
    for export in (export_text, export_graphviz, export_python, export_c):
        with pytest.raises(TreeStructureError, match=message):
            export(tree)


def test_detached_nodes_are_left_out(tmp_path: Path) -> None:
    """A pruned subtree stays in the arrays but no export shows it."""
    tree = TREES["fitted-unit"]()
    victim = int(tree.left[0])
    detached = tree.prune(victim)
    assert len(detached) > 2
    reachable = tree.node_count - len(detached)
    dot = export_graphviz(tree)
    assert len(re.findall(r"^  \d+ \[label=", dot, re.M)) == reachable
    for i in detached:
        assert not re.search(rf"^  {i} \[", dot, re.M)
    assert f"{reachable} nodes" in export_python(tree, style="table")
    assert f"[{reachable}] = {{" in export_c(tree)
    X = observations(tree, 3000, seed=3)
    np.testing.assert_array_equal(run_python(export_python(tree, style="table"), X),
                                  tree.predict(X))  # fmt: skip
    if CC is not None:
        np.testing.assert_array_equal(run_c(compile_c(export_c(tree), tmp_path), X),
                                      tree.predict(X))  # fmt: skip


# ---------------------------------------------------------------------------- text
def test_text_matches_sklearn_layout() -> None:
    rng = np.random.default_rng(0)
    X = rng.normal(size=(400, 4))
    y = (X[:, 0] > 0).astype(int) + (X[:, 2] > 0.3) * 2
    clf = DecisionTreeClassifier(max_depth=5, random_state=0).fit(X, y)
    fnames, anames = ["goal_dist", "goal_angle", "ring0", "prev"], ["fwd", "left", "right", "stop"]
    tree = DecisionTree.from_sklearn(clf, feature_names=fnames, action_names=anames)
    theirs = sk_export_text(clf, feature_names=fnames, class_names=anames, max_depth=50,
                            decimals=3)  # fmt: skip
    assert export_text(tree, decimals=3) == theirs.replace("class: ", "action: ")


def test_text_truncation_samples_and_names() -> None:
    tree = balanced([0.5, 1.5, 2.5, 3.5, 4.5, 5.5, 6.5])  # complete, depth 3
    full = export_text(tree)
    assert full.count("|--- action:") == 8
    cut = export_text(tree, max_depth=1, show_samples=True)
    assert cut.splitlines() == [
        "|--- x[0] <= 0.50",
        "|   |--- truncated branch of depth 2 (samples: 11)",
        "|--- x[0] >  0.50",
        "|   |--- truncated branch of depth 2 (samples: 12)",
    ]
    assert export_text(tree, max_depth=0) == "|--- truncated branch of depth 3\n"
    stump = balanced([0.25])
    names = export_text(stump, max_depth=1, feature_names=list("abcd"), action_names=list("pqrstu"))
    assert names.splitlines() == [
        "|--- a <= 0.25",
        f"|   |--- action: {'pqrstu'[stump.action[1]]}",
        "|--- a >  0.25",
        f"|   |--- action: {'pqrstu'[stump.action[2]]}",
    ]
    leaf = DecisionTree(feature=[LEAF], threshold=[0.0], left=[LEAF], right=[LEAF], action=[2],
                        n_features=1, action_names=["a", "b", "stop"])  # fmt: skip
    assert export_text(leaf) == "|--- action: stop\n"
    with pytest.raises(TreeExportError, match="feature_names must have 4"):
        export_text(tree, feature_names=["a"])
    with pytest.raises(TreeExportError, match="max_depth"):
        export_text(tree, max_depth=-1)


# ---------------------------------------------------------------------------- graphviz
def dot_structure(dot: str) -> tuple[dict[int, str], list[tuple[int, int]]]:
    """Check brace balance outside strings; return node id -> attributes, and edges."""
    depth, in_string, escaped = 0, False, False
    for ch in dot:
        if in_string:
            if escaped:
                escaped = False
            elif ch == "\\":
                escaped = True
            elif ch == '"':
                in_string = False
        elif ch == '"':
            in_string = True
        elif ch in "{[":
            depth += 1
        elif ch in "}]":
            depth -= 1
            assert depth >= 0
    assert depth == 0 and not in_string
    lines = dot.strip().splitlines()
    assert lines[0].startswith("digraph ") and lines[-1] == "}"
    string = r'"(?:[^"\\]|\\.)*"'
    nodes = {int(m[1]): m[2] for m in re.finditer(rf"^  (\d+) \[((?:[^\]\"]|{string})*)\];$",
                                                   dot, re.M)}  # fmt: skip
    edges = [(int(a), int(b)) for a, b in re.findall(r"^  (\d+) -> (\d+)\b", dot, re.M)]
    return nodes, edges


def test_graphviz_structure_colours_and_highlight() -> None:
    tree = TREES["fitted-deep"]()
    leaves = [i for i in range(tree.node_count) if tree.left[i] == LEAF]
    chosen = [0, leaves[0], int(tree.right[0])]
    dot = export_graphviz(tree, highlight=chosen, node_ids=True)
    nodes, edges = dot_structure(dot)
    assert set(nodes) == set(range(tree.node_count))
    assert len(edges) == len(nodes) - 1
    children = {(i, int(tree.left[i])) for i in nodes if tree.left[i] != LEAF}
    children |= {(i, int(tree.right[i])) for i in nodes if tree.left[i] != LEAF}
    assert set(edges) == children
    for i in chosen:
        assert "penwidth=3" in nodes[i]
    assert sum("penwidth=3" in a for a in nodes.values()) == len(chosen)
    colour = {}
    for i in leaves:
        (fill,) = re.findall(r'fillcolor="([^"]+)"', nodes[i])
        colour.setdefault(int(tree.action[i]), set()).add(fill)
        assert f"action = a{tree.action[i]}" in nodes[i] and f"#{i}\\n" in nodes[i]
    assert all(len(c) == 1 for c in colour.values())
    assert len({next(iter(c)) for c in colour.values()}) == len(colour)
    inner = next(i for i in nodes if tree.left[i] != LEAF)
    assert f"samples = {tree.n_node_samples[inner]}" in nodes[inner]
    assert 'headlabel="True"' in dot and 'headlabel="False"' in dot
    with pytest.raises(TreeExportError, match="highlight"):
        export_graphviz(tree, highlight=[tree.node_count])


def test_graphviz_escapes_and_truncates() -> None:
    tree = balanced([0.5, 1.5, 2.5])
    tree.feature_names = ['say "hi"', "back\\slash", "new\nline", "d"]
    nodes, edges = dot_structure(export_graphviz(tree, max_depth=1, rotate=True))
    assert 'say \\"hi\\" <= 0.50' in nodes[0]
    assert "(...)" in nodes[1] and "(...)" in nodes[2]
    assert set(nodes) == {0, 1, 2} and len(edges) == 2
    nodes, _ = dot_structure(export_graphviz(tree))
    assert "back\\\\slash" in nodes[1] and "new line" in nodes[2]


@pytest.mark.skipif(shutil.which("dot") is None, reason="graphviz 'dot' is not installed")
def test_graphviz_renders(tmp_path: Path) -> None:
    dot = export_graphviz(TREES["fitted-unit"](), highlight=[0])
    proc = subprocess.run(["dot", "-Tsvg"], input=dot, capture_output=True, text=True)
    assert proc.returncode == 0, proc.stderr
    assert "<svg" in proc.stdout
