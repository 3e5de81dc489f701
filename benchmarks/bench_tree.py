"""Prediction speed of a paper-sized tree: ``TreePolicy`` against SB3's PPO and scikit-learn.

The tree has the size MSVIPER reports (Table I: 411 nodes, depth 16 over the 213-feature state):
a ``DecisionTreeClassifier(max_depth=16, max_leaf_nodes=200)`` fitted on seeded synthetic data
shaped like the paper's state — 210 binary occupancy cells (3 lags x 7 rings x 10 sectors), goal
distance, goal angle, previous action — with labels from a fixed avoid-and-seek rule plus 15%
label noise, which makes the tree use all 200 leaves (399 nodes) and reach depth 16.

Figures (all medians of repeated ``timeit`` runs):

* one observation: ``TreePolicy.predict``, ``DecisionTree.predict_one`` (when the tree has it)
  and ``PPO.predict`` of a 64x64 MLP policy on the same observation; targets <= 10 µs and >= 15x;
* 100,000 observations: ``DecisionTree.predict`` and ``TreePolicy.predict`` against
  ``DecisionTreeClassifier.predict`` on the same float64 data and on float32 data; target >= 4x.
  Batches this large are split into row chunks routed on a thread pool (the compiled kernels
  release the GIL), one chunk per core; scikit-learn's ``predict`` runs on one core.
  ``TreePolicy.predict`` also checks every value for NaN/infinity, chunk by chunk just before
  routing it (the check alone, on one thread over all rows, has its own row), which the raw
  tree does not do.

Run ``python -m benchmarks tree [--quick]``.
"""

from __future__ import annotations

import argparse
import statistics
import time
import timeit
from collections.abc import Callable, Sequence
from typing import Any

import gymnasium as gym
import numpy as np
from numpy.typing import NDArray

__all__ = ["N_ACTIONS", "N_FEATURES", "fit_tree", "main", "synthetic_data"]

N_FEATURES = 213
N_ACTIONS = 15
SINGLE_TARGET_US = 10.0
SPEEDUP_TARGET = 15.0
BATCH_TARGET = 4.0
BATCH_SIZE = 100_000


def synthetic_data(n: int, seed: int) -> tuple[NDArray[np.float64], NDArray[np.int64]]:
    """``n`` seeded observations shaped like the paper's state, with rule-plus-noise labels."""
    rng = np.random.default_rng(seed)
    grid = (rng.random((n, 210)) < 0.12).astype(np.float64)
    dist = rng.uniform(0.0, 4.0, n)
    angle = rng.uniform(-np.pi, np.pi, n)
    prev = rng.integers(0, N_ACTIONS, n).astype(np.float64)
    X = np.column_stack([grid, dist, angle, prev])
    lag0 = grid[:, :70].reshape(n, 7, 10)  # (ring, sector), sector 0 rightmost
    lag1 = grid[:, 70:140].reshape(n, 7, 10)
    weight = np.array([4.0, 3.0, 2.0, 1.5, 1.0, 0.5, 0.25])[None, :, None]
    danger = (lag0 * weight).sum(axis=1)
    left, right, front = danger[:, 5:].sum(1), danger[:, :5].sum(1), danger[:, 3:7].sum(1)
    y = np.where(angle > 0.3, 5, np.where(angle < -0.3, 1, 2))
    y = np.where(front > 3.0, np.where(left > right, 11, 12), y)
    y = np.where((front > 1.5) & (front <= 3.0), np.where(left > right, 13, 14), y)
    y = np.where(dist < 0.3, 3, y)
    y = np.where((prev == 3) & (front < 1.0), 6, y)
    y = np.where(lag1[:, 0, 4] + lag1[:, 1, 5] + lag0[:, 0, 4] >= 2, 7, y)
    noisy = rng.random(n) < 0.15
    y = np.where(noisy, rng.integers(0, N_ACTIONS, n), y)
    return X, y.astype(np.int64)


def fit_tree(seed: int = 0, n_samples: int = 20_000) -> Any:
    """The benchmark's fitted ``DecisionTreeClassifier`` (399 nodes, depth 16 with the defaults)."""
    from sklearn.tree import DecisionTreeClassifier

    X, y = synthetic_data(n_samples, seed)
    return DecisionTreeClassifier(max_depth=16, max_leaf_nodes=200, random_state=seed).fit(X, y)


class _DummyNavEnv(gym.Env[NDArray[np.float32], int]):
    """An env with the paper's spaces, only so PPO can be built (it is never stepped)."""

    observation_space = gym.spaces.Box(-np.inf, np.inf, (N_FEATURES,), np.float32)
    action_space = gym.spaces.Discrete(N_ACTIONS)

    def reset(
        self, *, seed: int | None = None, options: dict[str, Any] | None = None
    ) -> tuple[NDArray[np.float32], dict[str, Any]]:
        super().reset(seed=seed)
        return np.zeros(N_FEATURES, np.float32), {}

    def step(self, action: int) -> tuple[NDArray[np.float32], float, bool, bool, dict[str, Any]]:
        return np.zeros(N_FEATURES, np.float32), 0.0, False, False, {}


def _median_us(fn: Callable[[], object], *, number: int, repeat: int) -> float:
    """Median over ``repeat`` runs of the mean time of one call, in microseconds."""
    fn()  # warm up caches and lazy imports
    runs = timeit.Timer(fn).repeat(repeat=repeat, number=number)
    return statistics.median(runs) / number * 1e6


def _mark(ok: bool) -> str:
    return "PASS" if ok else "SHORT"


def _row(label: str, value: str, target: str = "", mark: str = "") -> None:
    print(f"  {label:<40s}{value:>12s}   {target:<18s}{mark}")


def main(argv: Sequence[str] | None = None) -> None:
    """Print the figures; ``--quick`` takes fewer repeats, ``--seed`` changes the data."""
    parser = argparse.ArgumentParser(prog="python -m benchmarks tree", description=__doc__)
    parser.add_argument("--quick", action="store_true", help="fewer repeats (a rough figure)")
    parser.add_argument("--seed", type=int, default=0, help="seed of the data and models")
    args = parser.parse_args(argv)

    import torch as th
    from stable_baselines3 import PPO

    from msviper_gym.policy import TreePolicy
    from msviper_gym.tree import DecisionTree

    single_number, single_repeat = (300, 7) if args.quick else (3000, 25)
    ppo_number, ppo_repeat = (50, 5) if args.quick else (300, 15)
    batch_repeat = 3 if args.quick else 9

    start = time.perf_counter()
    clf = fit_tree(args.seed)
    tree = DecisionTree.from_sklearn(clf, metadata={"benchmark": "bench_tree", "seed": args.seed})
    fit_s = time.perf_counter() - start
    depth = int(clf.get_depth())
    print(
        f"tree: {tree.node_count} nodes, {tree.n_leaves} leaves, depth {depth}, "
        f"{tree.n_features} features, {N_ACTIONS} actions (fitted in {fit_s:.1f} s)"
    )
    if tree.node_count < 350 or depth != 16:
        print("  warning: the tree is not paper-sized (expected ~400 nodes at depth 16)")

    env = _DummyNavEnv()
    policy = TreePolicy.from_tree(tree, env)
    X64, _ = synthetic_data(BATCH_SIZE, args.seed + 1)
    X32 = X64.astype(np.float32)
    obs = X32[0].copy()

    # ---------------------------------------------------------------- one observation
    print(f"one observation (median of {single_repeat} x {single_number} calls)")
    tree_us = _median_us(lambda: policy.predict(obs), number=single_number, repeat=single_repeat)
    _row(
        "TreePolicy.predict",
        f"{tree_us:.2f} µs",
        f"<= {SINGLE_TARGET_US:g} µs",
        _mark(tree_us <= SINGLE_TARGET_US),
    )
    if hasattr(tree, "predict_one"):
        one_us = _median_us(
            lambda: tree.predict_one(obs), number=single_number, repeat=single_repeat
        )
        _row("DecisionTree.predict_one", f"{one_us:.2f} µs")
    else:
        _row("DecisionTree.predict_one", "n/a", "(not in this tree version)")
    th.manual_seed(args.seed)
    model = PPO(
        "MlpPolicy",
        env,
        policy_kwargs={"net_arch": [64, 64]},
        n_steps=64,
        batch_size=64,
        seed=args.seed,
        device="cpu",
    )
    ppo_us = _median_us(
        lambda: model.predict(obs, deterministic=True), number=ppo_number, repeat=ppo_repeat
    )
    _row("PPO.predict (64x64 MLP)", f"{ppo_us:.1f} µs")
    ratio = ppo_us / tree_us
    _row(
        "PPO.predict / TreePolicy.predict",
        f"{ratio:.1f}x",
        f">= {SPEEDUP_TARGET:g}x",
        _mark(ratio >= SPEEDUP_TARGET),
    )

    # ---------------------------------------------------------------- batch
    from msviper_gym.tree import _kernels, core

    print(
        f"{BATCH_SIZE:,} observations (median of {batch_repeat} runs; "
        f"{core._n_threads()} threads for batches of {2 * core.PARALLEL_MIN_ROWS:,}+ rows)"
    )
    for label, X in (("float64", X64), ("float32", X32)):
        expected = clf.predict(X)
        got, _ = policy.predict(X)
        agree = bool(np.array_equal(got, expected)) and bool(
            np.array_equal(tree.predict(X), expected)
        )
        sk_ms = _median_us(lambda X=X: clf.predict(X), number=1, repeat=batch_repeat) / 1e3
        pol_ms = _median_us(lambda X=X: policy.predict(X), number=1, repeat=batch_repeat) / 1e3
        dt_ms = _median_us(lambda X=X: tree.predict(X), number=1, repeat=batch_repeat) / 1e3
        check_ms = (
            _median_us(
                lambda X=X: _kernels.first_nonfinite(X, 0, X.shape[0]),
                number=1,
                repeat=batch_repeat,
            )
            / 1e3
        )
        print(f" {label} data (predictions equal sklearn's: {agree})")
        _row("sklearn DecisionTreeClassifier.predict", f"{sk_ms:.1f} ms")
        _row(
            "DecisionTree.predict",
            f"{dt_ms:.1f} ms",
            f"{sk_ms / dt_ms:.1f}x (>= {BATCH_TARGET:g}x)",
            _mark(sk_ms / dt_ms >= BATCH_TARGET),
        )
        _row("  NaN/inf check alone (one thread)", f"{check_ms:.1f} ms")
        _row(
            "TreePolicy.predict",
            f"{pol_ms:.1f} ms",
            f"{sk_ms / pol_ms:.1f}x (>= {BATCH_TARGET:g}x)",
            _mark(sk_ms / pol_ms >= BATCH_TARGET),
        )


if __name__ == "__main__":
    main()
