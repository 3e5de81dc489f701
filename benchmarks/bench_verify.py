"""Verification speed: 1,000 properties on a 10,000-leaf tree with the exact box engine.

The tree is a ``DecisionTreeClassifier(max_leaf_nodes=10_000)`` fitted on the seeded synthetic
navigation data of :mod:`benchmarks.bench_tree` (210 binary occupancy cells over 3 lags x 7 rings
x 10 sectors, goal distance and angle, previous action; rule-plus-noise labels over 15 actions),
with the paper's 213-feature layout. The 1,000 properties are seeded random ones in the shipped
spec's style: a few lag-0 cells of the front rings (``occupied`` = all / none / any of up to 4
cells), bounds on goal distance, angle and previous action, 10% with ``unchanged`` lags, and a
claim — ``never``/``always`` an action set, or ``same_as_previous``. They are written as TOML and
go through the parser like a user's file.

Figures (medians of repeated runs):

* parse and compile the 1,000 properties (TOML → arrays against the layout);
* the leaf boxes of the tree (once per tree);
* **decide** all 1,000: holds / violated with every violating leaf (no witnesses built);
  target ≤ 1 s;
* decide and build checked witnesses, 10 per violated property (each run through the tree).

Run ``python -m benchmarks verify [--quick]``.
"""

from __future__ import annotations

import argparse
import statistics
import time
from collections.abc import Callable, Sequence
from typing import Any

import numpy as np

from benchmarks.bench_tree import N_ACTIONS, synthetic_data

__all__ = ["DECIDE_TARGET_S", "fit_big_tree", "main", "random_spec"]

DECIDE_TARGET_S = 1.0
N_LEAVES = 10_000
N_PROPERTIES = 1_000
_SETS = ["forward", "stop", "rotation", "fast", "left", "right"]


def fit_big_tree(seed: int = 0, n_leaves: int = N_LEAVES, n_samples: int = 120_000) -> Any:
    """The benchmark's tree as a :class:`~msviper_gym.tree.DecisionTree` with the 213-feature
    navigation layout."""
    from sklearn.tree import DecisionTreeClassifier

    from msviper_gym.actions import EXPANDED_ACTIONS
    from msviper_gym.layout import FeatureLayout
    from msviper_gym.tree import DecisionTree

    X, y = synthetic_data(n_samples, seed)
    clf = DecisionTreeClassifier(max_leaf_nodes=n_leaves, random_state=seed).fit(X, y)
    layout = FeatureLayout.navigation(goal_distance_high=17.0,
                                      prev_action_bounds=(0, N_ACTIONS - 1))
    return DecisionTree.from_sklearn(
        clf, feature_names=layout.names, action_names=EXPANDED_ACTIONS.names,
        layout=layout.to_list(), metadata={"benchmark": "bench_verify", "seed": seed},
    )


def random_spec(n: int, seed: int = 0) -> str:
    """``n`` seeded random properties (see the module docstring) as spec TOML."""
    rng = np.random.default_rng(seed)
    out = ["version = 1", ""]
    for k in range(n):
        out += ["[[property]]", f'name = "p{k}"']
        u = rng.random()
        if u < 0.15:
            out.append("same_as_previous = true")
        else:
            kind = "never" if u < 0.75 else "always"
            if rng.random() < 0.5:
                acts = sorted(set(int(a) for a in rng.integers(0, N_ACTIONS, rng.integers(1, 4))))
                out.append(f"{kind} = {acts}")
            else:
                out.append(f'{kind} = ["{rng.choice(_SETS)}"]')
        out.append("[property.where]")
        n_cells = int(rng.integers(1, 5))
        rings = sorted(set(int(r) for r in rng.integers(0, 3, n_cells)))
        sectors = sorted(set(int(s) for s in rng.integers(2, 8, n_cells)))
        occ = rng.choice(["all", "none", "any"])
        out.append(f'cells = {{ lags = [0], rings = {rings}, sectors = {sectors}, '
                   f'occupied = "{occ}" }}')
        if rng.random() < 0.5:
            out.append(f'goal_distance = "> {rng.uniform(0.3, 3.0):.3f}"')
        if rng.random() < 0.4:
            a = rng.uniform(-1.5, 1.0)
            out.append(f'goal_angle = ">= {a:.3f}, < {a + rng.uniform(0.2, 1.5):.3f}"')
        if rng.random() < 0.2:
            out.append(f'prev_action = "<= {int(rng.integers(2, N_ACTIONS))}"')
        if rng.random() < 0.1:
            out.append("unchanged = { lags = [0, 1], rings = [0, 1] }")
        out.append("")
    return "\n".join(out)


def _median_s(fn: Callable[[], object], repeat: int) -> float:
    fn()  # warm up lazy imports and caches
    runs = []
    for _ in range(repeat):
        t = time.perf_counter()
        fn()
        runs.append(time.perf_counter() - t)
    return statistics.median(runs)


def _mark(ok: bool) -> str:
    return "PASS" if ok else "SHORT"


def _row(label: str, value: str, target: str = "", mark: str = "") -> None:
    print(f"  {label:<48s}{value:>10s}   {target:<12s}{mark}")


def main(argv: Sequence[str] | None = None) -> None:
    """Print the figures; ``--quick`` takes fewer repeats, ``--seed`` changes tree and specs."""
    parser = argparse.ArgumentParser(prog="python -m benchmarks verify", description=__doc__)
    parser.add_argument("--quick", action="store_true", help="fewer repeats (a rough figure)")
    parser.add_argument("--seed", type=int, default=0, help="seed of the data and properties")
    args = parser.parse_args(argv)

    from msviper_gym.verify import parse_spec
    from msviper_gym.verify.compile import compile_spec
    from msviper_gym.verify.engine import LeafBoxes, verify_compiled

    repeat = 3 if args.quick else 7
    start = time.perf_counter()
    tree = fit_big_tree(args.seed)
    print(f"tree: {tree.n_leaves} leaves, depth {tree.depth}, {tree.n_features} features "
          f"(fitted in {time.perf_counter() - start:.1f} s)")
    text = random_spec(N_PROPERTIES, args.seed)

    from msviper_gym.actions import EXPANDED_ACTIONS

    def compile_all() -> Any:
        return compile_spec(parse_spec(text), tree.layout, EXPANDED_ACTIONS, tree.action_names)

    compiled = compile_all()
    n_dis = sum(p.n_disjuncts for p in compiled.properties)
    print(f"spec: {len(compiled)} properties, {n_dis} boxes in their regions")
    boxes = LeafBoxes.of(tree, compiled.domain)
    result = verify_compiled(tree, compiled, boxes=boxes, max_witnesses=0)
    counts = result.counts()
    n_viol = sum(len(r.violating) for r in result)
    print(f"result: {counts['holds']} hold, {counts['violated']} violated, "
          f"{counts['unknown']} unknown; {n_viol:,} violating (leaf, property) pairs")
    print(f"times (median of {repeat} runs)")
    _row("parse + compile 1,000 properties", f"{_median_s(compile_all, repeat):.3f} s")
    _row("leaf boxes of the tree",
         f"{_median_s(lambda: LeafBoxes.of(tree, compiled.domain), repeat):.3f} s")
    decide = _median_s(
        lambda: verify_compiled(tree, compiled, boxes=boxes, max_witnesses=0), repeat
    )
    _row(f"decide 1,000 properties on {tree.n_leaves:,} leaves", f"{decide:.3f} s",
         f"<= {DECIDE_TARGET_S:g} s", _mark(decide <= DECIDE_TARGET_S))
    full = _median_s(lambda: verify_compiled(tree, compiled, boxes=boxes, max_witnesses=10),
                     repeat)
    _row("... and build + check 10 witnesses per property", f"{full:.3f} s")


if __name__ == "__main__":
    main()
