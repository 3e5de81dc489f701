"""Sample weighting: none, Q-gap (VIPER), log-probability gap, the epsilon floor, names."""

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


def test_logprob_gap_uses_normalised_log_probabilities() -> None:
    gap = expert_gap(pi_expert(), np.zeros((3, 1)), "logprob_gap")
    # a shift of all logits leaves log-probability differences unchanged
    np.testing.assert_allclose(gap, [2.0, 0.0, 5.0], rtol=1e-6)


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
    assert "'q_gap'" in message and "Did you mean 'q_gap'" in message and "logprob_gap" in message
    assert isinstance(info.value, MsviperError) and isinstance(info.value, ValueError)


def test_auto_picks_from_the_expert_capability() -> None:
    assert resolve_weighting("auto", q_expert()) == "q_gap"
    assert resolve_weighting("auto", pi_expert()) == "logprob_gap"
    with pytest.raises(WeightingError, match="neither"):
        resolve_weighting("auto", as_expert(lambda obs: np.zeros(len(obs), int)))


def test_weighting_the_expert_cannot_supply_is_refused_with_a_hint() -> None:
    with pytest.raises(WeightingError, match="use 'logprob_gap'"):
        resolve_weighting("q_gap", pi_expert())
    with pytest.raises(WeightingError, match="use 'q_gap'"):
        resolve_weighting("logprob_gap", q_expert())
    assert resolve_weighting("none", as_expert(lambda obs: obs)) == "none"
