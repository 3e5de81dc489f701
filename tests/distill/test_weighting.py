"""Sample weighting: none, Q-gap (VIPER), the log-probability gaps, the epsilon floor, names."""

from __future__ import annotations

import numpy as np
import pytest
from hypothesis import given, settings
from hypothesis import strategies as st

from msviper_gym.distill.weighting import (
    UnknownWeightingError,
    WeightingError,
    check_weighting,
    expert_gap,
    resolve_weighting,
    weights_from_gap,
)
from msviper_gym.errors import MsviperError
from msviper_gym.experts import as_expert

Q = np.array([[1.0, 3.0, 2.0], [5.0, 5.0, 5.0], [-1.0, 0.5, 4.0]])


def q_expert():
    return as_expert(lambda obs: Q[: len(obs)].argmax(1), q_values=lambda obs: Q[: len(obs)])


def pi_expert():
    return as_expert(lambda obs: Q[: len(obs)].argmax(1), log_probs=lambda obs: Q[: len(obs)])


def test_q_gap_is_max_minus_min_q() -> None:
    gap = expert_gap(q_expert(), np.zeros((3, 1)), "q_gap")
    np.testing.assert_allclose(gap, [2.0, 0.0, 5.0])


def test_logprob_range_uses_normalised_log_probabilities() -> None:
    gap = expert_gap(pi_expert(), np.zeros((3, 1)), "logprob_range")
    # a shift of all logits leaves log-probability differences unchanged
    np.testing.assert_allclose(gap, [2.0, 0.0, 5.0], rtol=1e-6)
    # the former name is the same weighting
    np.testing.assert_array_equal(expert_gap(pi_expert(), np.zeros((3, 1)), "logprob_gap"), gap)
    assert check_weighting("logprob_gap") == "logprob_range"


def test_logprob_top2_is_the_gap_between_the_two_most_likely_actions() -> None:
    gap = expert_gap(pi_expert(), np.zeros((3, 1)), "logprob_top2")
    # rows of Q as log-probabilities: [1, 3, 2] -> 3 - 2; [5, 5, 5] -> 0; [-1, 0.5, 4] -> 3.5
    np.testing.assert_allclose(gap, [1.0, 0.0, 3.5], rtol=1e-6)
    # an unlikely third action does not make the expert look confident (unlike the range)
    lp = np.log(np.array([[0.5, 0.49, 0.01]]))
    sure = as_expert(lambda obs: np.zeros(len(obs), int), log_probs=lambda obs: lp[: len(obs)])
    assert expert_gap(sure, np.zeros((1, 1)), "logprob_top2")[0] < 0.03
    assert expert_gap(sure, np.zeros((1, 1)), "logprob_range")[0] > 3.9


def test_weighting_names_import_from_the_rollouts_layer_too() -> None:
    from msviper_gym.rollouts import labels

    assert labels.expert_gap is expert_gap and labels.resolve_weighting is resolve_weighting


def test_none_gives_no_gap_and_uniform_weights() -> None:
    assert expert_gap(q_expert(), np.zeros((3, 1)), "none") is None
    assert weights_from_gap(None, 3, 1e-3) is None


def test_epsilon_floor_keeps_every_state_in_play() -> None:
    w = weights_from_gap(np.array([2.0, 0.0, 5.0, np.nan]), 4, 0.01)
    np.testing.assert_allclose(w, [2.0, 0.01, 5.0, 0.01])
    with pytest.raises(ValueError, match="weight_epsilon must be > 0"):
        weights_from_gap(np.zeros(2), 2, 0.0)
    with pytest.raises(ValueError, match="expected 3 gaps"):
        weights_from_gap(np.zeros(2), 3, 0.1)


@settings(max_examples=50, deadline=None)
@given(
    st.lists(st.floats(0, 1e6, allow_nan=False), min_size=1, max_size=50),
    st.floats(1e-6, 1.0),
)
def test_weights_are_positive_and_equal_large_gaps(gaps: list[float], eps: float) -> None:
    w = weights_from_gap(np.array(gaps), len(gaps), eps)
    assert (w >= eps).all()
    big = np.array(gaps) >= eps
    np.testing.assert_allclose(w[big], np.array(gaps)[big])


def test_unknown_weighting_lists_valid_names_and_suggests() -> None:
    with pytest.raises(UnknownWeightingError) as info:
        check_weighting("q-gap")
    message = str(info.value)
    assert message.startswith("unknown weighting 'q-gap'; expected one of")
    assert "'q_gap'" in message and "Did you mean 'q_gap'" in message and "logprob_top2" in message
    assert isinstance(info.value, MsviperError) and isinstance(info.value, ValueError)


def test_auto_picks_from_the_expert_capability() -> None:
    assert resolve_weighting("auto", q_expert()) == "q_gap"
    assert resolve_weighting("auto", pi_expert()) == "logprob_top2"
    with pytest.raises(WeightingError, match="neither"):
        resolve_weighting("auto", as_expert(lambda obs: np.zeros(len(obs), int)))


def test_weighting_the_expert_cannot_supply_is_refused_with_a_hint() -> None:
    with pytest.raises(WeightingError, match="use 'logprob_top2'"):
        resolve_weighting("q_gap", pi_expert())
    with pytest.raises(WeightingError, match="use 'q_gap'"):
        resolve_weighting("logprob_gap", q_expert())
    assert resolve_weighting("none", as_expert(lambda obs: obs)) == "none"
