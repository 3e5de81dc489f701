"""Oscillation detection and fix (Algorithms 4 and 5) in a tiny env where a tree oscillates."""

from __future__ import annotations

import json
from typing import Any

import gymnasium as gym
import numpy as np
import pytest

from msviper_gym.actions import EXPANDED_ACTIONS
from msviper_gym.evaluation import oscillation_mask, reversal_mask
from msviper_gym.fixes import apply_modifier, fix_tree, run_detector
from msviper_gym.fixes._common import FindingsError, OptionError
from msviper_gym.fixes.oscillation import (
    AngularReversal,
    OscillationDetector,
    OscillationModifier,
    TurnReversal,
    mark_windows,
)
from msviper_gym.layout import FeatureLayout
from msviper_gym.plugins import DetectionContext, Findings, MissingEnvError
from msviper_gym.testing import build_tree

ANGULAR = EXPANDED_ACTIONS.fractions[:, 1]


class DelayedTurnEnv(gym.Env):
    """Heading control where a turn takes effect one step late.

    ``obs = [heading, calm]``. A bang-bang tree on the heading overshoots by one step, which
    gives the right-right-left-left... pattern of the oscillation rule. From step
    ``calm_from`` on, the heading is held at about 1 rad (``calm = 1``): the tree then turns
    right steadily, so its right leaf also sees states outside oscillating windows.
    """

    action_table = EXPANDED_ACTIONS
    feature_layout = FeatureLayout.from_names(["heading", "calm"], "state")

    def __init__(self, horizon: int = 40, calm_from: int = 20) -> None:
        self.observation_space = gym.spaces.Box(-10.0, 10.0, (2,), np.float32)
        self.action_space = gym.spaces.Discrete(EXPANDED_ACTIONS.n)
        self.horizon, self.calm_from = horizon, calm_from

    def _obs(self) -> np.ndarray:
        return np.array([self._heading, float(self._t >= self.calm_from)], np.float32)

    def reset(self, *, seed: int | None = None, options: Any = None):
        super().reset(seed=seed)
        self._heading = float(self.np_random.uniform(-0.2, 0.2))
        self._pending = 0.0
        self._t = 0
        return self._obs(), {}

    def step(self, action: int):
        lin, ang = EXPANDED_ACTIONS.fractions[int(action)]
        self._heading += 0.3 * self._pending
        self._pending = float(ang)
        self._t += 1
        if self._t >= self.calm_from:
            self._heading = 1.0 + 0.01 * self._t
        done = self._t >= self.horizon
        info = {
            "is_success": False,
            "collision": False,
            "timeout": done,
            "executed_velocity": np.array([lin, ang]),
        }
        return self._obs(), 0.0, False, done, info


def make_env(scenario: str | None, seed: int) -> gym.Env:
    return DelayedTurnEnv()


TREE, TAGS = build_tree(DelayedTurnEnv.feature_layout, ("heading", 0.0, (5, "left"), (1, "right")))


def context(**options: Any) -> DetectionContext:
    return DetectionContext.for_tree(TREE, make_env=make_env, n_episodes=4, seed=7, options=options)


@pytest.fixture(scope="module")
def findings() -> Findings:
    return run_detector(OscillationDetector(), context())


def test_detection_flags_the_oscillating_leaves(findings: Findings) -> None:
    assert set(findings.nodes) == {TAGS["left"], TAGS["right"]}
    ev = {f.node: f.evidence for f in findings}
    assert ev[TAGS["left"]]["n_other_visits"] == 0  # only ever visited while oscillating
    assert ev[TAGS["right"]]["n_other_visits"] > 0  # also the calm phase
    assert findings.summary["seeds"] == [7, 8, 9, 10]
    assert 0.3 < findings.summary["oscillation_rate"] < 0.7
    json.dumps(findings.to_dict())


def test_marked_states_are_exactly_the_evaluation_windows(findings: Findings) -> None:
    visits = findings.data["visits"]
    for k in range(4):
        at = visits.episode == k
        expected = oscillation_mask(ANGULAR[visits.actions[at]])
        np.testing.assert_array_equal(visits.oscillating[at], expected)
    np.testing.assert_array_equal(visits.leaves, TREE.apply(visits.states))


def test_detection_is_deterministic(findings: Findings) -> None:
    again = run_detector(OscillationDetector(), context())
    assert again.nodes == findings.nodes
    np.testing.assert_array_equal(again.data["visits"].states, findings.data["visits"].states)


def test_fix_splits_mixed_leaves_and_slows_pure_ones(findings: Findings) -> None:
    ctx = context()
    change = apply_modifier(OscillationModifier(), findings, ctx)
    new = change.tree
    assert new.action[TAGS["left"]] == 8  # (0, 1) -> (0, 0.4)
    right = TAGS["right"]
    assert not new.is_leaf[right]
    note = change.notes[str(right)]
    assert note["split"] and note["action"] == 7
    assert new.action[note["oscillating_leaf"]] == 7  # (0, -1) -> (0, -0.4)
    assert new.action[note["other_leaf"]] == 1
    assert change.n1 == 3 and change.n2 == 5
    assert change.n_plus == 4  # one action changed, one leaf split into two new leaves
    visits = findings.data["visits"]
    o_c, o_x = visits.o_c(right), visits.o_x(right)
    assert np.mean(new.predict(o_c) == 7) >= 0.8
    assert np.mean(new.predict(o_x) == 1) >= 0.8
    assert TREE.is_leaf[right]  # the original is untouched


def test_z_changes_whole_leaves(findings: Findings) -> None:
    change = apply_modifier(OscillationModifier(), findings, context(z=True))
    assert change.n2 == change.n1 == 3
    assert change.tree.action[TAGS["right"]] == 7 and change.tree.action[TAGS["left"]] == 8


def test_fix_tree_evaluates_on_held_out_seeds() -> None:
    report = fix_tree(TREE, "oscillation", make_env=make_env, n_episodes=4, seed=7)
    d = report.to_dict()
    assert d["detection_seeds"] == [7, 8, 9, 10]
    assert d["evaluation_seeds"] == [11, 12, 13, 14]
    assert report.after["mean_abs_delta_omega"] < report.before["mean_abs_delta_omega"]
    assert d["target_metric"] == "oscillation_rate" and d["M1"] > 0
    assert d["N+"] == 4 and d["N1"] == 3 and d["N2"] == 5
    if d["M2"] != d["M1"]:
        assert d["e_O"] == pytest.approx(abs(d["M2"] - d["M1"]) / d["M1"] / 4)
        assert d["e_R"] == pytest.approx(d["e_O"] * 3)
    json.dumps(d)
    assert "| N1 | N2 | N+ |" in report.to_markdown()


def test_custom_predicate_and_window() -> None:
    def three_rights(states: np.ndarray, actions: np.ndarray) -> bool:
        return len(actions) == 3 and bool(np.all(actions == 1))

    found = run_detector(OscillationDetector(), context(window=3, predicate=three_rights))
    visits = found.data["visits"]
    assert found.nodes == (TAGS["right"],)
    assert np.all(visits.actions[visits.oscillating] == 1)
    assert found.summary["n_flagged"] == 1


def test_mark_windows_matches_the_queue_of_algorithm_4() -> None:
    actions = np.array([1, 1, 3, 5, 5, 2, 2, 1, 1, 2, 5, 5])
    states = np.zeros((actions.size, 1))
    got = mark_windows(states, actions, TurnReversal(EXPANDED_ACTIONS), 5)
    np.testing.assert_array_equal(got, oscillation_mask(ANGULAR[actions]))
    assert got[:5].all() and not got[5:7].any()
    pairs = mark_windows(states, actions, lambda s, a: len(a) == 2 and a[0] == a[1], 2)
    expected = np.zeros(actions.size, bool)
    for t in range(1, actions.size):
        if actions[t] == actions[t - 1]:
            expected[t - 1 : t + 1] = True
    np.testing.assert_array_equal(pairs, expected)


def test_the_reversal_predicate_by_name() -> None:
    """``predicate="reversal"``: the back-and-forth rule; full-speed right-right-left-left
    turning is caught by it as by the sign rule, and each hit marks its whole window."""
    found = run_detector(OscillationDetector(), context(predicate="reversal", window=10))
    assert set(found.nodes) == {TAGS["left"], TAGS["right"]}
    assert found.summary["predicate"] == "AngularReversal()"
    visits = found.data["visits"]
    for k in range(4):
        at = visits.episode == k
        metric = reversal_mask(ANGULAR[visits.actions[at]])
        assert metric.any() and np.all(visits.oscillating[at][metric])  # a superset
    assert run_detector(OscillationDetector(), context(predicate="sign")).nodes == \
        run_detector(OscillationDetector(), context()).nodes
    with pytest.raises(OptionError, match=r"predicate 'reversl'.*Did you mean 'reversal'"):
        run_detector(OscillationDetector(), context(predicate="reversl"))


def test_angular_reversal_ignores_gentle_turning_and_reads_magnitudes() -> None:
    f_o = AngularReversal(EXPANDED_ACTIONS)
    states = np.zeros((6, 1))
    assert f_o(states, np.array([1, 5, 1, 5, 1, 5]))  # strict full-speed alternation
    assert not TurnReversal(EXPANDED_ACTIONS)(states, np.array([1, 5, 1, 5, 1, 5]))
    assert not f_o(states, np.array([7, 8, 7, 8, 7, 8]))  # the same, slowed to 0.4
    assert not f_o(states, np.array([1, 1, 3, 7, 7, 1]))  # right turns only
    assert not f_o(states[:2], np.array([1, 5]))  # too short for two reversals


def test_bad_input_is_named(findings: Findings) -> None:
    with pytest.raises(MissingEnvError, match="oscillation"):
        run_detector(OscillationDetector(), DetectionContext.for_tree(TREE))
    with pytest.raises(OptionError, match="window"):
        run_detector(OscillationDetector(), context(window=3))
    with pytest.raises(FindingsError, match="visited states"):
        apply_modifier(OscillationModifier(), Findings("freezing", list(findings)), context())


@pytest.mark.slow
def test_indoor_doorway_oscillation_is_found_and_reduced() -> None:
    """A hysteresis controller on the goal angle oscillates in MSViper/Indoor-v0's doorway."""
    layout = FeatureLayout.navigation()
    spec = (
        "goal_angle", -0.2, 0,
        ("goal_angle", 0.2, ("prev_action", 2.5, 0, 4), 4),
    )
    tree, _ = build_tree(layout, spec)
    report = fix_tree(tree, "oscillation", make_env="MSViper/Indoor-v0", scenario="doorway",
                      n_episodes=4, seed=0)
    assert len(report.findings) >= 2
    assert report.findings.summary["oscillation_rate"] > 0.3
    assert report.after["oscillation_rate"] < report.before["oscillation_rate"]
    assert report.e_o is not None and report.e_o > 0
    report.tree.validate()
