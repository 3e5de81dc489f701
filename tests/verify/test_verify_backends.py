"""The LP backend (HiGHS) and the box engine agree on every property both can express; on
linear constraints the LP backend is sound against brute force and its witnesses check."""

from __future__ import annotations

import numpy as np
import pytest
from hypothesis import given, settings
from hypothesis import strategies as st
from verify_cases import (
    brute_force_states,
    brute_force_violating,
    random_property,
    random_tree,
    spec_text,
)

from msviper_gym.actions import EXPANDED_ACTIONS
from msviper_gym.verify import HOLDS, UNKNOWN, SpecError, parse_spec, verify
from msviper_gym.verify.compile import compile_spec
from msviper_gym.verify.engine import LeafBoxes, box_result, check_witnesses
from msviper_gym.verify.milp import lp_result


def _compile(tree, text):
    return compile_spec(parse_spec(text), tree.layout, EXPANDED_ACTIONS, tree.action_names)


@pytest.mark.slow
@settings(max_examples=40)
@given(st.integers(0, 10**6), st.integers(0, 10**6))
def test_both_backends_find_the_same_leaves(tree_seed: int, prop_seed: int) -> None:
    tree = random_tree(tree_seed, n_splits=8)
    try:
        compiled = _compile(tree, spec_text(random_property(prop_seed)))
    except SpecError:
        return
    cp = compiled.properties[0]
    boxes = LeafBoxes.of(tree, compiled.domain)
    box = box_result(tree, cp, boxes, compiled)
    lp = lp_result(tree, cp, boxes, compiled, prefilter=False)  # HiGHS on every leaf
    assert lp.undecided == []
    assert sorted(lp.violating.tolist()) == sorted(box.violating.tolist())
    assert lp.status == box.status
    assert check_witnesses(tree, cp, compiled.domain, lp.violations).all()


@pytest.mark.slow
@settings(max_examples=40)
@given(st.integers(0, 10**6), st.integers(0, 10**6))
def test_linear_properties_are_sound_and_witnessed(tree_seed: int, prop_seed: int) -> None:
    tree = random_tree(tree_seed, n_splits=8)
    try:
        compiled = _compile(tree, spec_text(random_property(prop_seed, linear=True)))
    except SpecError:
        return
    cp = compiled.properties[0]
    res = verify(tree, compiled)[cp.name]
    assert res.backend == "lp"
    found = brute_force_violating(tree, cp, brute_force_states(tree, cp))
    # every violation brute force finds is reported (or left undecided, never "holds")
    assert found <= set(res.violating.tolist()) | set(res.undecided)
    if res.status == HOLDS:
        assert not found
    assert res.status != UNKNOWN or res.undecided
    assert check_witnesses(tree, cp, compiled.domain, res.violations).all()
    # the pre-passes (interval bounds, vertex witnesses) change nothing but speed
    boxes = LeafBoxes.of(tree, compiled.domain)
    full = lp_result(tree, cp, boxes, compiled, prefilter=False)
    assert sorted(full.violating.tolist()) == sorted(res.violating.tolist())


def test_a_linear_boundary_between_two_leaves() -> None:
    from verify_cases import small_layout

    from msviper_gym.fixes.testing import build_tree

    layout = small_layout()
    # goal_distance <= 2 -> fwd (2), else stop (3)
    tree, _ = build_tree(layout, ("goal_distance", 2.0, 2, 3))
    text = spec_text(
        '[[property]]\nname = "lin"\nnever = ["stop"]\n[property.where]\n'
        'linear = ["goal_distance + goal_angle <= 1"]\n',
        '[[property]]\nname = "lin2"\nnever = ["stop"]\n[property.where]\n'
        'linear = ["goal_distance + 0.5*goal_angle <= 0.4"]\n',
    )
    res = verify(tree, _compile(tree, text))
    # d > 2 and d + a <= 1 needs a <= -1 - ...: angle down to -pi allows it
    assert res["lin"].status == "violated"
    w = res["lin"].violations[0].witness
    assert w[layout.index("goal_distance")] > 2
    assert w[layout.index("goal_distance")] + w[layout.index("goal_angle")] <= 1
    # d > 2 and d + a/2 <= 0.4 needs a <= -3.2 < -pi: infeasible, a proof
    assert res["lin2"].status == HOLDS
    assert np.isfinite(w).all()
