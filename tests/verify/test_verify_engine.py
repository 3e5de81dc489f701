"""The box engine is exact: it finds exactly the leaves a brute-force search finds, and every
witness is a valid observation that the tree sends to its leaf with a forbidden action."""

from __future__ import annotations

from pathlib import Path

import numpy as np
import pytest
from hypothesis import given, settings
from hypothesis import strategies as st
from verify_cases import (
    brute_force_states,
    brute_force_violating,
    random_property,
    random_tree,
    small_layout,
    spec_text,
)

from msviper_gym.actions import EXPANDED_ACTIONS
from msviper_gym.fixes.testing import build_tree
from msviper_gym.tree import DecisionTree
from msviper_gym.verify import HOLDS, VIOLATED, SpecError, load_spec, parse_spec, verify
from msviper_gym.verify.compile import compile_spec, region_contains
from msviper_gym.verify.engine import check_witnesses

ROOT = Path(__file__).resolve().parents[2]
SPEC = ROOT / "specs" / "indoor-safety.toml"


def _compile(tree: DecisionTree, text: str):
    return compile_spec(parse_spec(text), tree.layout, EXPANDED_ACTIONS, tree.action_names)


def test_a_hand_built_tree_is_decided_exactly() -> None:
    layout = small_layout()
    # goal_distance <= 1 -> stop (3); else front cell l0 r0 s1 free -> fwd (2) / occupied -> spin (5)
    tree, tags = build_tree(
        layout, ("goal_distance", 1.0, (3, "stop"), ("grid[l0,r0,s1]", 0.5, (2, "fwd"), 5))
    )
    text = spec_text(
        '[[property]]\nname = "no-forward-when-occupied"\nnever = ["forward"]\n'
        '[property.where]\ncells = { lags = [0], rings = [0], sectors = [1], occupied = "all" }\n',
        '[[property]]\nname = "no-stop-far"\nnever = ["stop"]\n[property.where]\n'
        'goal_distance = "> 1"\n',
        '[[property]]\nname = "no-stop-at-1"\nnever = ["stop"]\n[property.where]\n'
        'goal_distance = ">= 1"\n',
        '[[property]]\nname = "forward-when-free"\nalways = ["forward", "rotation"]\n'
        '[property.where]\ncells = { lags = [0], rings = [0], sectors = [1], occupied = "none" }\n'
        'goal_distance = "> 1.5"\n',
    )
    result = verify(tree, _compile(tree, text))
    assert result["no-forward-when-occupied"].status == HOLDS
    assert result["no-stop-far"].status == HOLDS  # the stop leaf is goal_distance <= 1 exactly
    at1 = result["no-stop-at-1"]
    assert at1.status == VIOLATED and at1.violating.tolist() == [tags["stop"]]
    w = at1.violations[0].witness
    assert float(w[layout.index("goal_distance")]) == 1.0  # the only such state: d = 1 exactly
    assert result["forward-when-free"].status == HOLDS
    assert not result.all_hold


@pytest.mark.slow
@settings(max_examples=60)
@given(st.integers(0, 10**6), st.integers(0, 10**6))
def test_the_box_engine_finds_exactly_the_violating_leaves(tree_seed: int, prop_seed: int) -> None:
    tree = random_tree(tree_seed)
    try:
        compiled = _compile(tree, spec_text(random_property(prop_seed)))
    except SpecError:
        return  # an empty region is refused, which another test covers
    cp = compiled.properties[0]
    res = verify(tree, compiled)[cp.name]
    expected = brute_force_violating(tree, cp, brute_force_states(tree, cp))
    assert set(res.violating.tolist()) == expected
    assert (res.status == HOLDS) == (not expected)
    assert len(res.violations) == len(res.violating)
    assert check_witnesses(tree, cp, compiled.domain, res.violations).all()
    for v in res.violations:  # each witness lies in its sub-box
        assert np.all(v.lower <= v.witness) and np.all(v.witness <= v.upper)


@pytest.mark.slow
def test_every_witness_on_a_committed_tree_is_checked() -> None:
    tree = DecisionTree.load(ROOT / "reports" / "table1" / "trees" / "seed0-bc.json")
    result = verify(tree, load_spec(SPEC))
    compiled = result.compiled
    n = 0
    for r in result:
        cp = compiled.get(r.name)
        assert len(r.violations) == len(r.violating)
        X = np.stack([v.witness for v in r.violations]) if r.violations else np.zeros((0, 213))
        if len(X):
            leaves = tree.apply(X)
            assert leaves.tolist() == [v.leaf for v in r.violations]
            assert all(cp.forbidden[tree.action[leaf]] for leaf in leaves)
            assert all(region_contains(cp, compiled.domain, x) for x in X.astype(np.float64))
            cells = X[:, compiled.domain.cells]
            assert set(np.unique(cells).tolist()) <= {0.0, 1.0}
        n += len(r.violations)
    assert n > 0


def test_unchanged_lags_make_witnesses_with_equal_lags() -> None:
    tree = random_tree(3, n_splits=14)
    text = spec_text('[[property]]\nname = "u"\nnever = [0, 1, 2, 3, 4, 5]\n'
                     "[property.where]\nunchanged = { lags = [0, 1] }\n")
    compiled = _compile(tree, text)
    res = verify(tree, compiled)["u"]
    grid = compiled.layout.grid_array()
    assert res.violations
    for v in res.violations:
        assert np.array_equal(v.witness[grid[0]], v.witness[grid[1]])


def test_max_witnesses_lists_every_leaf_but_builds_few() -> None:
    tree = random_tree(5, n_splits=20)
    text = spec_text('[[property]]\nname = "all"\nnever = [0, 1, 2, 3, 4, 5]\n')
    res = verify(tree, _compile(tree, text), max_witnesses=2)["all"]
    assert len(res.violating) == res.n_leaves and len(res.violations) == 2  # reachable leaves


@pytest.mark.slow
@pytest.mark.parametrize("method", ["bc", "msviper"])
def test_the_shipped_spec_compiles_for_the_committed_trees(method: str) -> None:
    tree = DecisionTree.load(ROOT / "reports" / "table1" / "trees" / f"seed1-{method}.json")
    result = verify(tree, SPEC, max_witnesses=1)
    assert len(result.results) == len(load_spec(SPEC))
    assert {r.backend for r in result} == {"box", "lp"}
