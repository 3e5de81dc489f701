"""Freezing detection and fix (Algorithms 2 and 3) on hand-built trees and layouts."""

from __future__ import annotations

import numpy as np
import pytest
from hypothesis import given, settings
from hypothesis import strategies as st

from msviper_gym.actions import EXPANDED_ACTIONS
from msviper_gym.fixes import apply_modifier, run_detector
from msviper_gym.fixes.freezing import (
    FreezingDetector,
    FreezingModifier,
    cell_support,
    rotation_actions,
    stop_actions,
)
from msviper_gym.layout import FeatureLayout, MissingFeatureGroupError
from msviper_gym.plugins import DetectionContext
from msviper_gym.testing import build_tree, synthetic_layout, synthetic_tree

# synthetic_layout(): 3 lags x 2 rings x 4 sectors; sectors 0, 1 are right of straight ahead.
LAYOUT = synthetic_layout()

_LEFT_SIDE = (
    "grid[l0,r1,s3]", 0.3,
    ("grid[l1,r1,s3]", 0.7, ("grid[l2,r1,s3]", 0.5, (3, "E"), 2), 2),  # all lags {0}
    (3, "F"),  # lag 0 forced occupied on the left (sector 3), lags 1-2 {0, 1}
)
_RIGHT_SIDE = (
    "grid[l0,r0,s0]", 0.5,
    ("grid[l1,r0,s0]", 0.5, (3, "B"), 2),  # {0}, {0}, {0, 1}
    (
        "grid[l1,r0,s0]", 0.5,
        # C: {1} then {0} in two cells: obstacles that moved away (m_C = 2)
        ("grid[l0,r0,s1]", 0.5, 2, ("grid[l1,r0,s1]", 0.5, (3, "C"), 2)),
        (
            "grid[l2,r0,s0]", 0.5,
            (5, "rotation"),
            ("goal_angle", 2.5, (3, "D"), (1, "spin")),  # {1} at every lag, on the right
        ),
    ),
)
# (3, "A"): a stop leaf whose path tests nothing on the grid, so it is static (m_C = 0).
SPEC = ("goal_distance", 1.0, (3, "A"), ("goal_angle", 2.0, _LEFT_SIDE, _RIGHT_SIDE))


@pytest.fixture(scope="module")
def case():
    return build_tree(LAYOUT, SPEC)


def detect(tree, **options):
    return run_detector(FreezingDetector(), DetectionContext.for_tree(tree, options=options))


def test_stop_and_rotation_actions_follow_the_paper() -> None:
    assert stop_actions(EXPANDED_ACTIONS) == (3,)
    assert rotation_actions(EXPANDED_ACTIONS) == (1, 5)


def test_paper_rule_flags_only_stop_leaves_with_unchanged_cell_bounds(case) -> None:
    tree, tags = case
    found = detect(tree)
    assert set(found.nodes) == {tags["A"], tags["E"], tags["D"]}
    by_node = {f.node: f for f in found}
    assert by_node[tags["D"]].evidence["m_c"] == 0
    assert by_node[tags["D"]].evidence["forced_occupied_cells_lag0"] == 1
    assert found.summary["n_stop_leaves"] == 6
    # the rotation leaves are never freezing candidates
    assert tags["rotation"] not in found.nodes and tags["spin"] not in found.nodes


def test_m_a_tolerates_moving_cells(case) -> None:
    tree, tags = case
    found = detect(tree, m_a=1)
    assert set(found.nodes) == {tags[t] for t in "AEDBF"}
    moving = {f.node: f.evidence["moving_cells"] for f in found}
    assert moving[tags["B"]] == [[0, 0]] and moving[tags["F"]] == [[1, 3]]
    assert set(detect(tree, m_a=2).nodes) == {tags[t] for t in "AEDBFC"}
    c = next(f for f in detect(tree, m_a=2) if f.node == tags["C"])
    assert c.evidence["m_c"] == 2 and c.evidence["moving_cells"] == [[0, 0], [0, 1]]


def test_forced_rule_counts_only_histories_without_a_constant(case) -> None:
    tree, tags = case
    assert set(detect(tree, rule="forced").nodes) == {tags[t] for t in "AEDBF"}


def test_stop_actions_option_widens_a_f(case) -> None:
    tree, tags = case
    found = detect(tree, stop_actions=[3, 1])
    assert tags["spin"] in found.nodes and tags["rotation"] not in found.nodes


def test_modifier_turns_away_from_the_obstacles(case) -> None:
    tree, tags = case
    ctx = DetectionContext.for_tree(tree, options={"m_a": 1})
    findings = run_detector(FreezingDetector(), ctx)
    change = apply_modifier(FreezingModifier(), findings, ctx)
    new = change.tree
    assert new.action[tags["D"]] == 5  # forced obstacle on the right (sector 0): turn left
    assert new.action[tags["F"]] == 1  # forced obstacle on the left (sector 3): turn right
    assert new.action[tags["A"]] == 1  # no evidence either way: the paper's else branch
    assert change.notes[str(tags["D"])]["turn"] == "left"
    assert change.n_plus == len(findings) == 5
    assert set(change.diff.changed) == set(findings.nodes)
    assert tree.action[tags["D"]] == 3  # the original is untouched
    new.validate()
    assert not detect(new, m_a=1).nodes


def test_modifier_options_choose_the_rotations(case) -> None:
    tree, tags = case
    ctx = DetectionContext.for_tree(tree, options={"right_action": 7, "left_action": 8})
    change = apply_modifier(FreezingModifier(), run_detector(FreezingDetector(), ctx), ctx)
    assert change.tree.action[tags["D"]] == 8 and change.tree.action[tags["A"]] == 7


def test_standard_set_tree_gets_rotations(case) -> None:
    tree, tags = build_tree(LAYOUT, SPEC, action_names=EXPANDED_ACTIONS.names[:6])
    ctx = DetectionContext.for_tree(tree)
    change = apply_modifier(FreezingModifier(), run_detector(FreezingDetector(), ctx), ctx)
    assert change.tree.n_actions == 6 and change.tree.action[tags["D"]] == 5


def test_missing_grid_group_is_named() -> None:
    layout = FeatureLayout.goal()
    tree, _ = build_tree(layout, ("goal_angle", 0.0, 3, 2))
    with pytest.raises(MissingFeatureGroupError, match=r"'grid'.*freezing"):
        detect(tree)


def test_empty_boxes_are_not_flagged() -> None:
    spec = ("grid[l0,r0,s0]", 0.5, ("grid[l0,r0,s0]", 0.7, 2, (3, "dead")), 2)
    tree, tags = build_tree(LAYOUT, spec)
    found = detect(tree)
    assert tags["dead"] not in found.nodes
    assert found.summary["unreachable_stop_leaves"] == [tags["dead"]]


def test_single_lag_layout_flags_every_stop_leaf() -> None:
    layout = FeatureLayout.grid(LAYOUT_SPEC, history=1) + FeatureLayout.goal()
    tree, tags = build_tree(layout, ("grid[l0,r0,s0]", 0.5, (3, "a"), ("goal_angle", 0, (3, "b"), 2)))
    assert set(detect(tree).nodes) == {tags["a"], tags["b"]}


class _Spec:
    ring_edges = (0.1, 0.5, 1.0)
    n_sectors = 4
    near = "clamp"


LAYOUT_SPEC = _Spec()


@settings(max_examples=25, deadline=None, derandomize=True)
@given(seed=st.integers(0, 10_000), obs_seed=st.integers(0, 10_000))
def test_boxes_admit_the_cell_values_of_every_observation_they_receive(seed, obs_seed) -> None:
    tree = synthetic_tree(LAYOUT, seed=seed)
    rng = np.random.default_rng(obs_seed)
    x = rng.uniform(-1.0, 1.0, (64, len(LAYOUT)))
    grid = LAYOUT.grid_array()
    x[:, grid.ravel()] = rng.integers(0, 2, (64, grid.size))
    x[:, LAYOUT.index("goal_distance")] = rng.uniform(0.0, 5.0, 64)
    leaves = tree.apply(x)
    support = cell_support(tree, LAYOUT, leaves)
    values = x[:, grid]  # (n, lags, rings, sectors)
    assert np.all(np.where(values == 1, support.one, support.zero))
    assert not support.empty.any()


@settings(max_examples=25, deadline=None, derandomize=True)
@given(seed=st.integers(0, 10_000), m_a=st.integers(0, 3))
def test_flagged_sets_are_nested(seed, m_a) -> None:
    tree = synthetic_tree(LAYOUT, seed=seed, depth=7)
    paper = set(detect(tree, m_a=m_a).nodes)
    assert paper <= set(detect(tree, m_a=m_a, rule="forced").nodes)
    assert paper <= set(detect(tree, m_a=m_a + 1).nodes)
    assert all(tree.action[n] == 3 and tree.is_leaf[n] for n in paper)


@pytest.mark.slow
def test_indoor_blockade_freezing_is_found_and_fixed() -> None:
    """A tree that stops whenever a cell ahead (ring 3, sectors 4/5) is occupied freezes in
    MSViper/Indoor-v0's blockade; rotating away from the obstacle un-freezes it."""
    from msviper_gym.fixes import fix_tree

    layout = FeatureLayout.navigation()
    drive = ("goal_angle", -0.3, 0, ("goal_angle", 0.3, 2, 4))
    spec = (
        "grid[l0,r3,s4]", 0.5,
        ("grid[l0,r3,s5]", 0.5, drive, (3, "obstacle_left")),
        (3, "obstacle_right"),
    )
    tree, tags = build_tree(layout, spec)
    # the tree tests the current lag only, so the paper's rule sees moving cells (1 or 2)
    assert not detect(tree).nodes
    report = fix_tree(tree, "freezing", make_env="MSViper/Indoor-v0", scenario="blockade",
                      n_episodes=5, seed=0, options={"m_a": 2})
    assert set(report.findings.nodes) == {tags["obstacle_left"], tags["obstacle_right"]}
    assert report.tree.action[tags["obstacle_left"]] == 1  # turn right, away from the left
    assert report.tree.action[tags["obstacle_right"]] == 5
    assert report.before["freezing_rate"] == 1.0
    assert report.after["freezing_rate"] < 0.5
    assert report.e_o is not None and report.e_r == pytest.approx(report.e_o * tree.n_nodes)
