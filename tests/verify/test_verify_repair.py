"""verified-repair: edits only violating leaves, keeps behaviour outside the regions, and ends
with every property proved; through fix_tree like any fix."""

from __future__ import annotations

from dataclasses import replace
from pathlib import Path

import numpy as np
import pytest
from hypothesis import given, settings
from hypothesis import strategies as st
from verify_cases import (
    brute_force_states,
    random_property,
    random_tree,
    small_layout,
    spec_text,
)

from msviper_gym.actions import EXPANDED_ACTIONS, STANDARD_ACTIONS, ActionTable
from msviper_gym.fixes import fix_tree
from msviper_gym.tree import DecisionTree
from msviper_gym.verify import RepairError, SpecError, parse_spec, verify
from msviper_gym.verify.compile import compile_spec, region_mask
from msviper_gym.verify.repair import (
    VerifiedRepairDetector,
    VerifiedRepairModifier,
    assignable_actions,
    closest_action,
    repair_tree,
)


def _compile(tree, text):
    return compile_spec(parse_spec(text), tree.layout, EXPANDED_ACTIONS, tree.action_names)


def test_the_closest_allowed_action_rule() -> None:
    table = EXPANDED_ACTIONS
    names = table.names
    forward = table.fractions[:, 0] > 0
    # fwd (1, 0) without forward motion: stop (0, 0) is nearest
    assert names[closest_action(2, ~forward, table)] == "stop"
    # stop without stop: slow (0.4, 0) and the gentle spins (0, ±0.4) are equally near; slow
    # changes the angular speed least
    no_stop = np.ones(table.n, dtype=bool)
    no_stop[3] = False
    assert names[closest_action(3, no_stop, table)] == "slow"
    # fwd+left (1, 1) without full speed: slow+left (0.4, 1)
    fast = table.fractions[:, 0] == 1.0
    assert names[closest_action(4, ~fast, table)] == "slow+left"
    with pytest.raises(RepairError):
        closest_action(0, np.zeros(table.n, dtype=bool), table)


@pytest.mark.slow
@settings(max_examples=30)
@given(st.integers(0, 10**6), st.integers(0, 10**6), st.integers(0, 10**6))
def test_repair_proves_every_property_and_keeps_the_rest(t: int, p1: int, p2: int) -> None:
    tree = random_tree(t, n_splits=10)
    text = spec_text(random_property(p1, name="p1"), random_property(p2, name="p2"))
    try:
        compiled = _compile(tree, text)
    except SpecError:
        return
    before = verify(tree, compiled)
    violating = {leaf for r in before for leaf in r.violating.tolist()}
    fixed = tree.copy()
    try:
        res = repair_tree(fixed, compiled)
    except RepairError:
        return  # two random properties may demand different actions on the same states
    after = verify(fixed, compiled)
    assert after.all_hold
    assert res.n_plus == fixed.n_plus()
    assert (res.n_plus > 0) == bool(violating)
    # only violating leaves were edited (split or relabelled)
    edited = {n for n in fixed.edited_nodes() if n < tree.node_count}
    assert edited <= violating
    # behaviour outside every region's boxes is unchanged (unchanged-lags and linear conditions
    # are repaired conservatively, over their boxes)
    cps = [replace(cp, prop=replace(cp.prop, unchanged=(), linear=()))
           for cp in compiled.properties]
    X = brute_force_states(tree, cps[0])[::7]
    outside = ~np.any([region_mask(cp, compiled.domain, X.astype(np.float64)) for cp in cps],
                      axis=0)
    assert np.array_equal(tree.predict(X[outside]), fixed.predict(X[outside]))


def test_conflicting_properties_are_reported() -> None:
    tree = random_tree(2)
    text = spec_text("[[property]]\nname = 'no-stop'\nnever = ['stop']\n",
                     "[[property]]\nname = 'only-stop'\nalways = ['stop']\n")
    with pytest.raises(RepairError, match="still fail"):
        repair_tree(tree.copy(), _compile(tree, text), max_rounds=5)


def test_verified_repair_through_fix_tree(tmp_path: Path) -> None:
    tree = random_tree(7, n_splits=14)
    spec = tmp_path / "s.toml"
    spec.write_text(spec_text(
        "[[property]]\nname = 'no-forward-near'\nnever = ['forward']\n[property.where]\n"
        "cells = { lags = [0], rings = [0], occupied = 'any' }\n"), encoding="utf-8")
    report = fix_tree(tree, VerifiedRepairDetector(), VerifiedRepairModifier(),
                      options={"spec": str(spec)})
    assert report.findings.nodes
    assert report.modification.notes["all_hold_after"] is True
    assert report.modification.n_plus == report.tree.n_plus() > 0
    assert verify(report.tree, spec).all_hold
    assert not verify(tree, spec).all_hold  # the input tree is untouched


def test_the_detector_needs_a_spec() -> None:
    tree = random_tree(7)
    with pytest.raises(SpecError, match="needs a spec"):
        fix_tree(tree, VerifiedRepairDetector(), VerifiedRepairModifier())


def test_no_findings_change_nothing() -> None:
    from msviper_gym.plugins import DetectionContext, Findings

    tree = random_tree(7, n_splits=14)
    copy = tree.copy()
    notes = VerifiedRepairModifier().modify(copy, Findings("verified-repair"),
                                            DetectionContext.for_tree(tree))
    assert notes["n_plus"] == 0 and copy.n_plus() == 0 and copy.n_nodes == tree.n_nodes


def _stop_everywhere(action_names: tuple[str, ...]) -> DecisionTree:
    layout = small_layout()
    return DecisionTree(
        feature=np.array([-1]), threshold=np.array([0.0]), left=np.array([-1]),
        right=np.array([-1]), action=np.array([3]), n_features=len(layout),
        feature_names=layout.names, action_names=action_names, layout=layout.to_list(),
    )


NEVER_STOP = spec_text("[[property]]\nname = 'no-stop'\nnever = ['stop']\n")


@pytest.mark.parametrize(("names", "table", "expected"), [
    (EXPANDED_ACTIONS.names, EXPANDED_ACTIONS, "slow"),  # 15-action tree in the 15-action env
    (EXPANDED_ACTIONS.names, STANDARD_ACTIONS, "fwd"),   # 15-action tree run in the 6-action env
    (STANDARD_ACTIONS.names, EXPANDED_ACTIONS, "fwd"),   # 6-action tree, spec on the big table
    (STANDARD_ACTIONS.names, STANDARD_ACTIONS, "fwd"),   # 6-action tree in its own env
])
def test_the_repair_assigns_only_actions_of_the_trees_action_set(
    names: tuple[str, ...], table: ActionTable, expected: str
) -> None:
    # "never stop" on a tree that always stops: in the 15-action set the nearest move is slow
    # (id 6); where the tree or the env has only the 6 standard actions it must be one of 0-5
    tree = _stop_everywhere(names)
    compiled = compile_spec(parse_spec(NEVER_STOP), tree.layout, table, tree.action_names)
    n = min(len(names), table.n)
    assert assignable_actions(tree, compiled).tolist() == [i < n for i in range(len(names))]
    fixed = tree.copy()
    res = repair_tree(fixed, compiled)
    assert res.after.all_hold and verify(fixed, compiled).all_hold
    assert set(fixed.action[fixed.is_leaf].tolist()) == {names.index(expected)}
    assert all(e["new_action"] < n for e in res.edits)


def test_allowed_actions_outside_the_action_set_are_refused() -> None:
    tree = _stop_everywhere(EXPANDED_ACTIONS.names)
    compiled = compile_spec(parse_spec(NEVER_STOP), tree.layout, STANDARD_ACTIONS,
                            tree.action_names)
    with pytest.raises(RepairError, match=r"not in the action set.*ids \[0, 1, 2, 3, 4, 5\]"):
        repair_tree(tree.copy(), compiled, allowed_actions=[6])
    fixed = tree.copy()
    repair_tree(fixed, compiled, allowed_actions=[1, 5])  # the spins only
    assert set(fixed.action[fixed.is_leaf].tolist()) <= {1, 5}
