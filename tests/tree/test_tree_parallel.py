"""Large batches split across threads, and the NaN/infinity check folded into the routing pass:
the same predictions as scikit-learn and the same errors as one pass over all rows."""

from __future__ import annotations

import gymnasium as gym
import numpy as np
import pytest
from sklearn.tree import DecisionTreeClassifier

from msviper_gym.policy import ObservationError, TreePolicy
from msviper_gym.tree import DecisionTree, _kernels, core
from msviper_gym.tree.errors import TreeInputError

N_FEATURES = 12


@pytest.fixture(scope="module")
def fitted() -> tuple[DecisionTreeClassifier, DecisionTree]:
    rng = np.random.default_rng(0)
    X = rng.normal(size=(6000, N_FEATURES))
    X[:, -1] = 0.0  # constant: no node splits on the last feature
    y = ((X[:, 0] > 0).astype(int) + 2 * (X[:, 3] > 0.5) + (X[:, 7] * X[:, 1] > 0)) % 5
    noisy = rng.random(6000) < 0.2
    y[noisy] = rng.integers(0, 5, int(noisy.sum()))
    clf = DecisionTreeClassifier(max_depth=12, random_state=0).fit(X, y)
    return clf, DecisionTree.from_sklearn(clf)


@pytest.fixture()
def four_threads(monkeypatch: pytest.MonkeyPatch) -> None:
    """Split into 4 chunks of at least 1,000 rows, whatever the machine has."""
    monkeypatch.setattr(core, "_n_threads", lambda: 4)
    monkeypatch.setattr(core, "PARALLEL_MIN_ROWS", 1000)
    monkeypatch.setattr(_kernels, "CHECK_CHUNK_BYTES", 300 * N_FEATURES * 8)  # 256-512 rows


def batch(n: int, dtype, seed: int = 1) -> np.ndarray:
    return np.random.default_rng(seed).normal(size=(n, N_FEATURES)).astype(dtype)


@pytest.mark.parametrize("dtype", [np.float32, np.float64])
@pytest.mark.parametrize("layout", ["C", "F", "strided"])
def test_split_batches_predict_what_sklearn_predicts(fitted, four_threads, dtype, layout) -> None:
    clf, tree = fitted
    X = batch(5003, dtype)
    if layout == "F":
        X = np.asfortranarray(X)
    elif layout == "strided":
        X = np.repeat(X, 2, axis=0)[::2]
    expected = clf.predict(X)
    np.testing.assert_array_equal(tree.predict(X), expected)
    np.testing.assert_array_equal(tree.apply(X), clf.apply(X))
    policy = TreePolicy.from_tree(tree, (gym.spaces.Box(-np.inf, np.inf, (N_FEATURES,)),
                                         gym.spaces.Discrete(5)))  # fmt: skip
    np.testing.assert_array_equal(policy.predict(X)[0], expected)


def test_a_nan_on_a_path_names_the_first_row_over_all_chunks(fitted, four_threads) -> None:
    _, tree = fitted
    X = batch(5003, np.float64)
    root = int(tree.feature[0])
    X[4200, root] = np.nan  # last chunk
    X[1300, root] = np.nan  # second chunk: the one named
    with pytest.raises(TreeInputError, match=rf"observation 1300 has NaN in feature {root}"):
        tree.predict(X)


@pytest.mark.parametrize("dtype", [np.float32, np.float64])
@pytest.mark.parametrize("layout", ["C", "F", "strided", "row-by-row kernel"])
def test_the_policy_refuses_nan_or_infinity_anywhere_naming_the_first(
    fitted, four_threads, dtype, layout, monkeypatch: pytest.MonkeyPatch
) -> None:
    _, tree = fitted
    used = set(tree.feature[tree.feature >= 0].tolist())
    unused = next(f for f in range(N_FEATURES) if f not in used)
    policy = TreePolicy.from_tree(tree, (gym.spaces.Box(-np.inf, np.inf, (N_FEATURES,)),
                                         gym.spaces.Discrete(5)))  # fmt: skip
    if layout == "row-by-row kernel":  # where numba cannot build the block kernels
        monkeypatch.setattr(_kernels, "_ROUTE_FAILED", ["no numba"])
    arrange = {"F": np.asfortranarray, "strided": lambda a: np.repeat(a, 2, axis=0)[::2]}.get(
        layout, lambda a: a
    )
    for value in (np.nan, np.inf, -np.inf):
        X = batch(5003, dtype)
        X[3999, 2] = value
        X[2600, unused] = value  # a feature no node reads: still refused, and named first
        X[2601, 0] = value  # same chunk, a later row
        with pytest.raises(ObservationError, match=rf"value {value} at index \(2600, {unused}\)"):
            policy.predict(arrange(X))
    X = arrange(batch(5003, dtype))
    np.testing.assert_array_equal(policy.predict(X)[0], tree.predict(X))
    X = batch(5003, dtype)
    tree.predict(np.where(np.arange(N_FEATURES) == unused, np.inf, X))  # the raw tree allows it


def test_first_nonfinite_finds_the_first_bad_row() -> None:
    X = np.zeros((50, 7))
    assert _kernels.first_nonfinite(X, 0, 50) == -1
    X[31, 6], X[40, 0] = -np.inf, np.nan
    assert _kernels.first_nonfinite(X, 0, 50) == 31
    assert _kernels.first_nonfinite(X, 32, 50) == 40
    assert _kernels.first_nonfinite(X, 0, 31) == -1
    big = np.full((3, 4), np.finfo(np.float64).max)  # huge but finite values are fine
    assert _kernels.first_nonfinite(big, 0, 3) == -1


@pytest.mark.parametrize("dtype", [np.float32, np.float64])
def test_the_bit_check_agrees_with_isfinite_on_every_kind_of_value(dtype) -> None:
    info = np.finfo(dtype)
    uint = np.uint32 if dtype == np.float32 else np.uint64
    payload_nan = (np.array([np.nan], dtype).view(uint) | uint(1)).view(dtype)[0]  # quiet, payload
    fine = [0.0, -0.0, 1.0, -1.0, info.max, -info.max, info.tiny, info.smallest_subnormal]
    bad = [np.nan, -np.nan, np.inf, -np.inf, payload_nan]
    for values, expected in ((fine, False), *(([*fine, b], True) for b in bad)):
        a = np.array(values, dtype=dtype)
        assert bool(np.any(~np.isfinite(a))) is expected
        assert bool(_kernels.any_nonfinite(a.view(uint), _kernels._EXPONENT_BITS[a.dtype][1])) is expected
        for shift in range(len(a)):  # every value in each place of a word (float32: both halves)
            b = np.roll(a, shift)
            words, mask, low, tail_bad = _kernels.as_words(b[None, :])
            assert (tail_bad or bool(_kernels.any_nonfinite_words(words, mask, low))) is expected


@pytest.mark.parametrize("dtype", [np.float32, np.float64])
@pytest.mark.parametrize("n_features", [13, 12])
def test_a_bad_last_value_of_an_odd_float32_batch_is_found(dtype, n_features, four_threads) -> None:
    """The word-wise check reads float32 memory 8 bytes at a time, so an odd number of values
    leaves the last one outside the words; it is checked on its own (and each thread's slice
    of the batch has its own last value)."""
    rng = np.random.default_rng(5)
    X = rng.normal(size=(3000, n_features))
    y = (X[:, 0] > 0).astype(int) + (X[:, 1] > 0.3)
    tree = DecisionTree.from_sklearn(DecisionTreeClassifier(max_depth=4, random_state=0).fit(X, y))
    policy = TreePolicy.from_tree(tree, (gym.spaces.Box(-np.inf, np.inf, (n_features,)),
                                         gym.spaces.Discrete(3)))  # fmt: skip
    for n in (4999, 5000, 5001):
        for row, col in ((n - 1, n_features - 1), (0, 0), (n // 2, n_features - 1), (n // 2, 0)):
            batch_x = rng.normal(size=(n, n_features)).astype(dtype)
            batch_x[row, col] = np.nan
            with pytest.raises(ObservationError, match=rf"value nan at index \({row}, {col}\)"):
                policy.predict(batch_x)
            assert _kernels.first_nonfinite(batch_x, 0, n) == row
        batch_x[row, col] = 0.0
        np.testing.assert_array_equal(policy.predict(batch_x)[0], tree.predict(batch_x))


@pytest.mark.parametrize("dtype", [np.float32, np.float64])
@pytest.mark.parametrize("layout", ["C", "F", "strided"])
def test_first_nonfinite_is_the_same_in_every_memory_layout(dtype, layout) -> None:
    rng = np.random.default_rng(3)
    for _trial in range(20):
        X = rng.normal(size=(97, 9)).astype(dtype)
        bad_rows = rng.choice(97, size=int(rng.integers(0, 4)), replace=False)
        for r in bad_rows:
            X[r, rng.integers(0, 9)] = rng.choice([np.nan, np.inf, -np.inf])
        if layout == "F":
            X = np.asfortranarray(X)
        elif layout == "strided":
            X = np.repeat(X, 2, axis=1)[:, ::2]
        start, stop = sorted(rng.integers(0, 98, size=2).tolist())
        rows = [r for r in range(start, stop) if not np.isfinite(X[r]).all()]
        assert _kernels.first_nonfinite(X, start, stop) == (rows[0] if rows else -1)


def test_small_batches_stay_on_the_calling_thread(fitted, monkeypatch: pytest.MonkeyPatch) -> None:
    _, tree = fitted

    def no_pool():
        raise AssertionError("a small batch used the thread pool")

    monkeypatch.setattr(core, "_pool", no_pool)
    tree.predict(batch(core.PARALLEL_MIN_ROWS + 5, np.float32))


def test_a_forked_child_predicts_with_a_pool_of_its_own(fitted, four_threads) -> None:
    import multiprocessing

    clf, tree = fitted
    X = batch(5003, np.float32)
    tree.predict(X)  # the parent's pool now has threads
    ctx = multiprocessing.get_context("fork")
    with ctx.Pool(1) as pool:
        got = pool.apply_async(tree.predict, (X,)).get(timeout=120)
    np.testing.assert_array_equal(got, clf.predict(X))
