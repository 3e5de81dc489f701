"""Target metrics and the tree-modification efficiencies (msviper_gym.metrics)."""

from __future__ import annotations

import math

import numpy as np
import pytest
from hypothesis import given, settings
from hypothesis import strategies as st

from msviper_gym.actions import EXPANDED_ACTIONS
from msviper_gym.layout import FeatureLayout
from msviper_gym.metrics import (
    MetricError,
    efficiency,
    freezing_rate,
    mean_abs_delta_omega,
    measure,
    objective_efficiency,
    oscillation_rate,
    relative_efficiency,
    vibration_features,
    vibration_of_states,
    vibration_series,
)
from msviper_gym.rollouts import Episode
from msviper_gym.testing import SyntheticNavEnv, synthetic_layout, synthetic_tree


def episode(actions, *, success=False, collision=False, timeout=False, omega=None) -> Episode:
    a = np.asarray(actions, dtype=np.int64)
    return Episode(
        index=0, seed=0, obs=None, actions=a, rewards=np.zeros(a.size), terminated=False,
        truncated=timeout, cut=False, success=success, collision=collision, timeout=timeout,
        omega=None if omega is None else np.asarray(omega, dtype=np.float64),
    )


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
