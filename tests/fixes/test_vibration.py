"""Vibration detection and fixes (Algorithms 6–9) on synthetic layouts with IMU features."""

from __future__ import annotations

import itertools

import numpy as np
import pytest
from hypothesis import given, settings
from hypothesis import strategies as st

from msviper_gym.actions import EXPANDED_ACTIONS
from msviper_gym.fixes import apply_modifier, run_detector
from msviper_gym.fixes.vibration import (
    PAPER_MAPPING,
    VibrationSpaceDetector,
    VibrationSpaceModifier,
    VibrationThresholdDetector,
    VibrationThresholdModifier,
    action_mapping,
    box_relation,
    weighted_l1_range,
)
from msviper_gym.layout import Feature, FeatureLayout, FeatureLookupError, MissingFeatureGroupError
from msviper_gym.metrics import vibration_features
from msviper_gym.plugins import DetectionContext
from msviper_gym.testing import build_tree, synthetic_layout, synthetic_tree

# goal + roll_rate, pitch_rate at lags 0..3 (roll_rate, pitch_rate, roll_rate[l1], ...)
IMU = FeatureLayout.from_names(["roll_rate", "pitch_rate"], "imu").stacked(4)
LAYOUT = FeatureLayout.goal() + IMU


def ctx(tree, **options) -> DetectionContext:
    return DetectionContext.for_tree(tree, options=options)


def test_layout_convention_finds_roll_and_pitch_at_every_lag() -> None:
    feats = vibration_features(LAYOUT)
    assert [LAYOUT[i].name for i in feats.indices] == [
        "roll_rate", "pitch_rate", "roll_rate[l1]", "pitch_rate[l1]",
        "roll_rate[l2]", "pitch_rate[l2]", "roll_rate[l3]", "pitch_rate[l3]",
    ]
    assert feats.lags.tolist() == [0, 0, 1, 1, 2, 2, 3, 3]
    assert feats.quantities[:2] == ("roll", "pitch")
    np.testing.assert_allclose(feats.weights(0.5), [1, 1, 0.5, 0.5, 0.25, 0.25, 0.125, 0.125])
    # the lag may come from the name alone, and other names can be configured
    custom = FeatureLayout([Feature("wx[l2]", "imu"), Feature("wy", "imu"), Feature("z", "imu")])
    feats = vibration_features(custom, roll=("wx",), pitch=("wy",))
    assert feats.indices.tolist() == [0, 1] and feats.lags.tolist() == [2, 0]


def test_missing_imu_features_are_named() -> None:
    tree, _ = build_tree(FeatureLayout.goal(), ("goal_angle", 0.0, 2, 0))
    for det in (VibrationSpaceDetector(), VibrationThresholdDetector()):
        with pytest.raises(MissingFeatureGroupError, match="'imu'"):
            run_detector(det, ctx(tree))
    odd = FeatureLayout.goal() + FeatureLayout.from_names(["accel_x"], "imu")
    tree, _ = build_tree(odd, ("goal_angle", 0.0, 2, 0))
    with pytest.raises(FeatureLookupError, match=r"roll/pitch-rate.*accel_x"):
        run_detector(VibrationSpaceDetector(), ctx(tree))


# ----------------------------------------------------------------------------- method 1
def test_method_1_flags_splits_on_angular_rates_and_shifts_them() -> None:
    spec = (
        "goal_angle", 0.0,
        ("roll_rate[l2]", 0.3, 2, 0),
        ("goal_distance", 1.0, 4, ("pitch_rate", -0.1, 10, 9)),
    )
    tree, _ = build_tree(LAYOUT, spec)
    c = ctx(tree, h=0.25)
    found = run_detector(VibrationThresholdDetector(), c)
    assert [tree.feature_names[tree.feature[n]] for n in found.nodes] == ["roll_rate[l2]", "pitch_rate"]
    assert found.items[0].evidence["lag"] == 2 and found.items[1].evidence["quantity"] == "pitch"
    change = apply_modifier(VibrationThresholdModifier(), found, c)
    for n in found.nodes:
        assert change.tree.threshold[n] == pytest.approx(tree.threshold[n] + 0.25)
    assert change.n_plus == 2 and set(change.diff.changed) == set(found.nodes)


# ----------------------------------------------------------------------------- geometry
W2 = np.array([1.0, 0.5])


@pytest.mark.parametrize(
    ("lower", "upper", "expected"),
    [
        ([2.0, -1.0], [3.0, 1.0], "outside"),  # |x| alone exceeds V = 1
        ([-0.2, -0.2], [0.2, 0.2], "inside"),  # max 0.2 + 0.1 < 1
        ([-5.0, -5.0], [5.0, 5.0], "contains"),  # vertices (±1, 0), (0, ±2) strictly inside
        ([-np.inf, -np.inf], [np.inf, np.inf], "contains"),  # the root
        ([-5.0, -5.0], [0.5, 5.0], "boundary"),  # the face x = 0.5 crosses the diamond
        ([0.5, 0.5], [3.0, 3.0], "boundary"),  # corner region: f from 0.75 to 4.5
        ([-1.0, -5.0], [5.0, 5.0], "boundary"),  # touches the vertex (-1, 0) from the face
        ([0.0, 0.0], [0.0, 1.0], "empty"),
    ],
)
def test_box_relation_cases(lower, upper, expected) -> None:
    assert box_relation(np.array(lower), np.array(upper), W2, 1.0) == expected


def test_weighted_l1_range_is_closed_form() -> None:
    lo, hi = np.array([-1.0, 2.0, -3.0]), np.array([4.0, 5.0, -1.0])
    w = np.array([1.0, 2.0, 0.5])
    assert weighted_l1_range(lo, hi, w) == (0.0 + 4.0 + 0.5, 4.0 + 10.0 + 1.5)


def _surface_range(lo: np.ndarray, hi: np.ndarray, w: np.ndarray) -> tuple[float, float]:
    """min and max of the weighted L1 norm over the box surface, by exhaustive sampling.

    Each face fixes one coordinate at a bound; the other coordinates run over a grid holding
    both bounds and the point nearest 0, where the face minimum lies (the maximum is at a
    vertex), so the sampled range is exact.
    """
    d = lo.shape[0]
    axes = [sorted({lo[j], hi[j], float(np.clip(0.0, lo[j], hi[j]))}) for j in range(d)]
    values = []
    for j in range(d):
        for bound in (lo[j], hi[j]):
            grids = [axes[k] if k != j else [bound] for k in range(d)]
            for point in itertools.product(*grids):
                values.append(float(np.sum(w * np.abs(point))))
    return min(values), max(values)


coords = st.integers(-30, 30).map(lambda v: v / 10)


@settings(max_examples=300, deadline=None, derandomize=True)
@given(
    box=st.lists(st.tuples(coords, coords), min_size=2, max_size=3),
    radius=st.integers(1, 30).map(lambda v: v / 10),
    gamma=st.sampled_from([1.0, 0.5, 0.9]),
)
def test_boundary_means_the_surfaces_meet(box, radius, gamma) -> None:
    lo = np.array([min(a, b) for a, b in box])
    hi = np.array([max(a, b) for a, b in box])
    if np.any(lo >= hi):
        return
    w = gamma ** np.arange(lo.shape[0], dtype=float)
    s_min, s_max = _surface_range(lo, hi, w)
    meets = s_min <= radius <= s_max  # the box surface is connected: f = V on it (IVT)
    assert (box_relation(lo, hi, w, radius) == "boundary") == meets


# ----------------------------------------------------------------------------- method 2
def _paper_search(tree, cols, weights, radius) -> set[int]:
    """Algorithm 8 as printed: descend into every node whose surface does not meet."""
    lower, upper = tree.boxes()
    out, stack = set(), [0]
    while stack:
        n = stack.pop()
        if box_relation(lower[n, cols], upper[n, cols], weights, radius) == "boundary":
            out.add(n)
        elif tree.left[n] != -1:
            stack += [int(tree.left[n]), int(tree.right[n])]
    return out


@settings(max_examples=30, deadline=None, derandomize=True)
@given(seed=st.integers(0, 10_000), radius=st.sampled_from([0.2, 0.5, 1.0]))
def test_pruned_search_equals_the_papers_full_descent(seed, radius) -> None:
    layout = synthetic_layout()
    tree = synthetic_tree(layout, seed=seed, depth=7)
    found = run_detector(VibrationSpaceDetector(), ctx(tree, threshold=radius, gamma=0.9))
    feats = vibration_features(layout)
    assert set(found.nodes) == _paper_search(tree, feats.indices, feats.weights(0.9), radius)
    # flagged nodes are never nested
    for a in found.nodes:
        assert not set(tree.subtree(a)[1:]) & set(found.nodes)


def test_method_2_remaps_the_leaves_under_boundary_nodes() -> None:
    # V = 0.5, gamma = 1. Node 1 (roll_rate <= 2.0) still holds the whole diamond inside, so
    # the search goes on; its split at roll_rate <= 0.3 cuts the diamond, so both children's
    # surfaces meet it (nodes 2 and 5). The right side of the root (roll_rate > 2) is outside.
    spec = (
        "roll_rate", 2.0,
        ("roll_rate", 0.3,
            ("goal_angle", 0.0, (0, "a"), (4, "b")),
            (2, "c")),
        (9, "far"),
    )
    tree, tags = build_tree(LAYOUT, spec)
    c = ctx(tree, threshold=0.5, gamma=1.0)
    found = run_detector(VibrationSpaceDetector(), c)
    assert set(found.nodes) == {2, tags["c"]}
    assert {f.node: f.evidence["n_leaves"] for f in found} == {2: 2, tags["c"]: 1}
    assert found.summary["nodes_tested"] == 5  # root, its children, node 1's children
    change = apply_modifier(VibrationSpaceModifier(), found, c)
    new = change.tree
    assert [new.action[tags[t]] for t in "abc"] == [13, 14, 6]
    assert new.action[tags["far"]] == 9  # outside the vibration space: untouched
    assert change.n_plus == 3


def test_mappings() -> None:
    reduced = action_mapping("reduced", EXPANDED_ACTIONS)
    assert reduced == {a: EXPANDED_ACTIONS.reduced(a) for a in range(15)}
    paper = action_mapping("paper", EXPANDED_ACTIONS)
    assert paper[7] == 8 and 5 not in paper and paper == PAPER_MAPPING
    # the paper's mapping differs from the reduced one exactly at its likely typos
    assert {a for a in paper if paper[a] != reduced[a]} == {7, 8}
    assert action_mapping({"0": "6"}, EXPANDED_ACTIONS) == {0: 6}  # JSON keys from the CLI


def test_paper_preset_is_applied_literally() -> None:
    tree, tags = build_tree(LAYOUT, ("roll_rate", 0.1, (7, "gentle_right"), (5, "left")))
    c = ctx(tree, threshold=0.5, mapping="paper")
    found = run_detector(VibrationSpaceDetector(), c)
    change = apply_modifier(VibrationSpaceModifier(), found, c)
    assert change.tree.action[tags["gentle_right"]] == 8
    assert change.tree.action[tags["left"]] == 5
