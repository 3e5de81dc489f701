"""The pure metric functions (msviper_gym.metrics): the oscillation rule, per-episode metrics and
their summary, the target metrics, vibration and the tree-modification efficiencies."""

from __future__ import annotations

import math

import numpy as np
import pytest
from hypothesis import given, settings
from hypothesis import strategies as st

from msviper_gym.actions import EXPANDED_ACTIONS, STANDARD_ACTIONS
from msviper_gym.layout import FeatureLayout
from msviper_gym.metrics import (
    REVERSAL_WINDOW,
    STALL_SECONDS,
    MetricError,
    angular_fractions,
    efficiency,
    episode_metrics,
    freezing_rate,
    mean_abs_delta_omega,
    measure,
    objective_efficiency,
    oscillation_mask,
    oscillation_rate,
    relative_efficiency,
    reversal_mask,
    reversal_oscillation_rate,
    reversal_steps,
    stall_mask,
    stall_rate,
    summarize,
    vibration_features,
    vibration_of_states,
    vibration_series,
)
from msviper_gym.rollouts import Episode
from msviper_gym.testing import SyntheticNavEnv, synthetic_layout, synthetic_tree


def episode(actions, *, success=False, collision=False, timeout=False, omega=None,
            dt=None) -> Episode:
    a = np.asarray(actions, dtype=np.int64)
    return Episode(
        index=0, seed=0, obs=None, actions=a, rewards=np.zeros(a.size), terminated=False,
        truncated=timeout, cut=False, success=success, collision=collision, timeout=timeout,
        omega=None if omega is None else np.asarray(omega, dtype=np.float64), dt=dt,
    )


# ---------------------------------------------------------------------------- the rule
@pytest.mark.parametrize(
    "turns, expected",
    [
        ([1, 1, 0, -1, -1], [1, 1, 1, 1, 1]),
        ([-1, -1, 1, 1, 1], [1, 1, 1, 1, 1]),  # the middle turn is free
        ([1, 1, 0, 1, 1], [0, 0, 0, 0, 0]),  # same direction: no oscillation
        ([1, 0, 0, -1, -1], [0, 0, 0, 0, 0]),  # first pair not both turning
        ([1, 1, 0, -1, 0], [0, 0, 0, 0, 0]),
        ([0, 0, 0, 0, 0], [0, 0, 0, 0, 0]),
        ([1, 1, -1, -1], [0, 0, 0, 0]),  # shorter than a window
        ([0, 0.4, 0.4, 0, -1, -1, 0], [0, 1, 1, 1, 1, 1, 0]),  # magnitudes do not matter
    ],
)
def test_oscillation_rule(turns, expected) -> None:
    np.testing.assert_array_equal(oscillation_mask(np.array(turns)), np.array(expected, bool))


@settings(max_examples=100, deadline=None)
@given(st.lists(st.sampled_from([-1.0, -0.4, 0.0, 0.4, 1.0]), min_size=0, max_size=40))
def test_oscillation_is_symmetric_and_only_marks_windows(turns: list[float]) -> None:
    w = np.array(turns)
    mask = oscillation_mask(w)
    np.testing.assert_array_equal(mask, oscillation_mask(-w))  # mirror image
    s = np.sign(w)
    for t in np.flatnonzero(mask):  # every marked step lies in some oscillating window
        starts = range(max(0, t - 4), min(t, len(w) - 5) + 1)
        assert any(
            s[i] != 0
            and s[i] == s[i + 1]
            and s[i + 3] != 0
            and s[i + 3] == s[i + 4]
            and s[i] == -s[i + 3]
            for i in starts
        )


def test_angular_fractions_from_a_table() -> None:
    np.testing.assert_array_equal(angular_fractions(STANDARD_ACTIONS), [-1, -1, 0, 0, 1, 1])
    assert angular_fractions(None) is None
    np.testing.assert_array_equal(angular_fractions(np.array([[1, 0.5], [0, -1]])), [0.5, -1])


# ---------------------------------------------------------------------------- per episode
def recorded(actions, rewards, **kw) -> Episode:
    defaults = dict(
        index=0,
        seed=0,
        obs=None,
        terminated=False,
        truncated=True,
        cut=False,
        success=False,
        collision=False,
        timeout=True,
        dt=0.1,
    )
    defaults.update(kw)
    return Episode(actions=np.array(actions), rewards=np.array(rewards, float), **defaults)


def test_episode_metrics_of_an_oscillating_freezing_episode() -> None:
    m = episode_metrics(
        recorded([1, 1, 3, 5, 5, 2], [0, 0, 0, 0, 0, 3]), angular_fractions(STANDARD_ACTIONS)
    )
    assert m["length"] == 6 and m["reward"] == 3.0 and m["reward_per_timestep"] == 0.5
    assert m["freezing"] is True and m["timeout"] is True
    assert m["episode_time"] == pytest.approx(0.6) and m["time_unit"] == "s"
    assert m["oscillating_steps"] == 5 and m["oscillation"] == pytest.approx(5 / 6)
    # |Δω| over turns -1,-1,0,1,1,0
    assert m["mean_abs_delta_omega"] == pytest.approx((0 + 1 + 1 + 0 + 1) / 5)


def test_success_is_not_freezing_and_unknown_flags_stay_unknown() -> None:
    assert episode_metrics(recorded([2], [20], success=True, timeout=False))["freezing"] is False
    m = episode_metrics(
        recorded([2, 2], [1, 1], success=None, collision=None, timeout=None, dt=None)
    )
    assert m["success"] is None and m["freezing"] is None and m["time_unit"] == "steps"
    assert m["oscillation"] is None and m["mean_abs_delta_omega"] is None
    assert m["timeout"] is True  # truncated


def test_summary_rates() -> None:
    a = episode_metrics(recorded([2] * 4, [1] * 4, success=True, timeout=False), np.zeros(6))
    b = episode_metrics(recorded([2] * 6, [0] * 6), np.zeros(6))
    s = summarize([a, b])
    assert s["reward_per_timestep"] == pytest.approx(4 / 10)
    assert s["mean_reward"] == 2.0 and s["success_rate"] == 0.5 and s["freezing_rate"] == 0.5
    assert s["oscillation_rate"] == 0.0 and s["oscillating_episode_rate"] == 0.0
    assert summarize([]) == {"n_episodes": 0}


# ---------------------------------------------------------------------------- efficiencies
def test_table_ii_efficiencies_are_reproduced() -> None:
    """Table II: freezing 100 % -> 5 % with N+ = 12 of N1 = 319; oscillation 96 % -> 6 % with
    N+ = 11 of N1 = 1429. The paper prints e_O 0.079 / 0.085 and e_R 25.25 / 121.7."""
    e_o, e_r = efficiency(100.0, 5.0, 12, 319)
    assert round(e_o, 3) == 0.079
    assert round(e_r, 2) == 25.25
    e_o, e_r = efficiency(96.0, 6.0, 11, 1429)
    assert round(e_o, 3) == 0.085
    # 121.79..., which the table prints truncated to one decimal
    assert math.floor(e_r * 10) / 10 == 121.7
    # the metric's unit does not matter: shares give the same efficiencies as percentages
    assert efficiency(1.0, 0.05, 12, 319) == pytest.approx(efficiency(100.0, 5.0, 12, 319))


def test_efficiencies_reject_undefined_inputs() -> None:
    assert objective_efficiency(0.5, 0.25, 5) == pytest.approx(0.1)
    assert relative_efficiency(0.5, 0.25, 5, 50) == pytest.approx(5.0)
    assert objective_efficiency(0.5, 0.75, 5) == pytest.approx(0.1)  # |M2 - M1|
    with pytest.raises(MetricError, match="M1 = 0"):
        objective_efficiency(0.0, 0.5, 3)
    with pytest.raises(MetricError, match="N\\+"):
        objective_efficiency(0.5, 0.1, 0)
    with pytest.raises(MetricError, match="N1"):
        relative_efficiency(0.5, 0.1, 1, 0)


def test_freezing_rate_counts_timeouts_without_success_or_collision() -> None:
    eps = [
        episode([3] * 4, timeout=True),
        episode([2] * 4, success=True),
        episode([2] * 4, collision=True),
        episode([3] * 4, timeout=True),
    ]
    assert freezing_rate(eps) == 0.5


def test_both_oscillation_measures() -> None:
    # right, right, stop, left, left: one oscillating window covering all five steps
    wobble = episode([1, 1, 3, 5, 5])
    straight = episode([2, 2, 2, 2, 2])
    assert oscillation_rate([wobble, straight], EXPANDED_ACTIONS) == 0.5
    # angular fractions -1, -1, 0, 1, 1: |Δω| = 0, 1, 1, 0 -> 0.5; straight: 0
    assert mean_abs_delta_omega([wobble, straight], EXPANDED_ACTIONS) == pytest.approx(0.25)
    # the executed angular velocity wins over the table when the env reports it
    measured = episode([1, 1, 3, 5, 5], omega=[0.0, 2.0, 0.0, 2.0, 0.0])
    assert mean_abs_delta_omega([measured], EXPANDED_ACTIONS) == pytest.approx(2.0)


def test_vibration_series_follows_the_definition() -> None:
    roll = np.array([1.0, -2.0, 0.0, 3.0, 1.0])
    pitch = np.array([0.0, 1.0, -1.0, 0.0, 0.0])
    g = 0.5
    w = np.abs(roll) + np.abs(pitch)
    expected = [sum(g**k * w[t - k] for k in range(4) if t - k >= 0) for t in range(5)]
    np.testing.assert_allclose(vibration_series(roll, pitch, gamma=g), expected)
    with pytest.raises(MetricError):
        vibration_series(roll, pitch[:3])


@settings(max_examples=50, deadline=None, derandomize=True)
@given(
    rates=st.lists(st.tuples(st.floats(-3, 3), st.floats(-3, 3)), min_size=4, max_size=12),
    gamma=st.floats(0.1, 1.0),
)
def test_observation_form_equals_time_series_form(rates, gamma) -> None:
    """V_b from the lagged IMU features of one observation equals V_b of the time series."""
    layout = FeatureLayout.from_names(["roll_rate", "pitch_rate"], "imu").stacked(4)
    feats = vibration_features(layout)
    roll = np.array([r for r, _ in rates])
    pitch = np.array([p for _, p in rates])
    series = vibration_series(roll, pitch, gamma=gamma)
    t = len(rates) - 1
    obs = np.concatenate([[roll[t - k], pitch[t - k]] for k in range(4)])
    assert vibration_of_states(obs, feats, gamma)[0] == pytest.approx(series[t])


def test_measure_reports_every_target_metric() -> None:
    layout = synthetic_layout()
    tree = synthetic_tree(layout, seed=1)

    def make_env(scenario, seed):
        return SyntheticNavEnv(layout)

    out = measure(tree, make_env, n_episodes=3, seed=5, layout=layout)
    assert out["seeds"] == [5, 6, 7] and out["n_episodes"] == 3
    for key in ("freezing_rate", "oscillation_rate", "mean_abs_delta_omega", "vibration",
                "collision_rate", "success_rate"):
        assert out[key] is not None, key
    assert out["vibration"] > 0
    assert measure(tree, make_env, n_episodes=3, seed=5, layout=layout) == out
    plain = measure(tree, make_env, n_episodes=3, seed=5)  # no IMU layout: evaluate()'s run
    assert plain["vibration"] is None
    assert {k: v for k, v in plain.items() if k != "vibration"} == {
        k: v for k, v in out.items() if k != "vibration"
    }


# ---------------------------------------------------------------------------- back and forth
#: Angular speeds of the Indoor robot (rad/s; ω_max = 1.5): full turns and gentle (0.4) ones.
W_MAX = 1.5


def test_strict_left_right_alternation_is_oscillation() -> None:
    turns = np.array([1.0, -1.0] * 6) * W_MAX
    assert reversal_mask(turns, W_MAX).all()
    assert not oscillation_mask(turns / W_MAX).any()  # the sign rule misses it
    steps, previous = reversal_steps(turns, W_MAX)
    np.testing.assert_array_equal(steps, np.arange(1, 12))
    np.testing.assert_array_equal(previous, np.arange(0, 11))


@pytest.mark.parametrize("size", [0.4, 1.0])
def test_same_sign_turns_never_oscillate(size: float) -> None:
    turns = np.array([size, size, 0.0, size, size * 0.4, size] * 3) * W_MAX
    assert not reversal_mask(turns, W_MAX).any()
    assert not reversal_mask(-turns, W_MAX).any()


def test_gentle_drift_is_not_oscillation_but_the_sign_rule_counts_it() -> None:
    drift = np.array([0.4, 0.4, 0.4, -0.4, -0.4, -0.4] * 4)
    assert oscillation_mask(drift).mean() > 0.5  # the authors' rule: mostly "oscillating"
    assert not reversal_mask(drift * W_MAX, W_MAX).any()
    assert not reversal_mask(np.array([0.4, -0.4] * 8)).any()  # |Δω| = 0.8 ω_max < ω_max


def test_a_gentle_and_a_full_turn_reverse_and_slowing_both_sides_stops_it() -> None:
    mixed = np.array([1.0, -0.4, 1.0, -0.4, 1.0])  # |Δω| = 1.4 ω_max
    assert reversal_mask(mixed).all()
    slowed = np.array([0.4, -0.4, 0.4, -0.4, 0.4])  # Algorithm 5 on every leaf: same signs
    np.testing.assert_array_equal(oscillation_mask(slowed), oscillation_mask(mixed))
    assert not reversal_mask(slowed).any()


def test_one_reversal_is_a_correction_two_within_the_window_oscillate() -> None:
    assert not reversal_mask(np.array([1.0] * 4 + [-1.0] * 4)).any()
    swing = np.array([0.0] + [1.0] * 3 + [-1.0] * 3 + [1.0] * 3 + [0.0])
    np.testing.assert_array_equal(reversal_mask(swing), [0, 0, 0, 1, 1, 1, 1, 1, 0, 0, 0])
    # straight steps between the turns count towards the span, not as turns
    assert reversal_mask(np.array([1.0, 0, 0, -1.0, 0, 0, 1.0])).all()
    slow = np.array([1.0] * 10 + [-1.0] * 10 + [1.0] * 10)  # span 12 steps > the window
    assert REVERSAL_WINDOW == 10 and not reversal_mask(slow).any()
    assert reversal_mask(slow, window=12).sum() == 12


def test_reversal_rule_options_and_errors() -> None:
    alt = np.array([0.4, -0.4] * 3)
    assert reversal_mask(alt, min_delta=0.8).all()
    assert reversal_mask(np.array([1.0, -1.0]), reversals=1).all()
    assert not reversal_mask(np.array([0.04, -0.04] * 4), min_delta=0.01).any()  # dead band
    assert reversal_mask(np.zeros(0)).shape == (0,)
    with pytest.raises(MetricError, match="reversals"):
        reversal_mask(alt, reversals=0)
    with pytest.raises(MetricError, match="window"):
        reversal_mask(alt, window=1)
    with pytest.raises(MetricError, match="max_angular"):
        reversal_mask(alt, 0.0)


@given(st.lists(st.sampled_from([-1.0, -0.4, 0.0, 0.4, 1.0]), max_size=40))
@settings(max_examples=80, deadline=None, derandomize=True)
def test_reversal_rule_is_mirror_symmetric_and_needs_full_speed(turns: list[float]) -> None:
    w = np.array(turns)
    mask = reversal_mask(w)
    np.testing.assert_array_equal(mask, reversal_mask(-w))
    np.testing.assert_array_equal(mask, reversal_mask(w * W_MAX, W_MAX))
    assert not reversal_mask(np.clip(w, -0.4, 0.4)).any()  # gentle turns only: never
    if mask.any():
        assert np.any(np.abs(w[mask]) == 1.0)


def test_stall_is_no_translation_for_three_seconds() -> None:
    need = round(STALL_SECONDS / 0.1)
    lin = np.r_[np.ones(5), np.zeros(need), np.ones(3), np.zeros(need - 1), np.ones(2)]
    mask = stall_mask(lin, 0.1)
    assert mask.sum() == need and mask[5 : 5 + need].all()
    assert stall_mask(lin, 0.1, seconds=2.0).sum() == 2 * need - 1
    assert not stall_mask(np.full(100, 0.4), 0.1).any()
    with pytest.raises(MetricError, match="dt"):
        stall_mask(lin, 0.0)


def test_episode_rows_and_summary_carry_the_new_measures() -> None:
    table = EXPANDED_ACTIONS
    lin, ang = table.fractions[:, 0], table.fractions[:, 1]
    # spin right-left on the spot for 4 s (ids 1 and 5), then drive straight (id 2)
    spin = episode([1, 5] * 20 + [2] * 10, timeout=True, dt=0.1)
    m = episode_metrics(spin, ang, lin)
    assert m["reversal_steps"] == 40 and m["reversal_oscillation"] == pytest.approx(0.8)
    assert m["oscillating_steps"] == 0  # the sign rule sees none of it
    assert m["stalled"] is True and m["longest_stall"] == pytest.approx(4.0)
    drive = episode([2] * 50, success=True, dt=0.1)
    s = summarize([m, episode_metrics(drive, ang, lin)])
    assert s["reversal_oscillation_rate"] == pytest.approx(40 / 100)
    assert s["reversal_oscillating_episode_rate"] == 0.5 and s["stall_rate"] == 0.5
    assert reversal_oscillation_rate([spin, drive], table) == s["reversal_oscillation_rate"]
    assert stall_rate([spin, drive], table) == 0.5
    # without dt or linear speeds the stall is unknown, never guessed
    assert episode_metrics(episode([1, 5] * 20), ang, lin)["stalled"] is None
    assert summarize([episode_metrics(spin, ang)])["stall_rate"] is None
