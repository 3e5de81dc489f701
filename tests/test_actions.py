"""The shared motion-primitive table (the paper's Expanded Action Space 2)."""

from __future__ import annotations

import numpy as np
import pytest

from msviper_gym.actions import (
    EXPANDED_ACTIONS,
    STANDARD_ACTIONS,
    STOP_ACTION,
    UnknownActionSetError,
    action_table,
)

PAPER_TABLE = [
    (1, -1), (0, -1), (1, 0), (0, 0), (1, 1), (0, 1), (0.4, 0), (0, -0.4), (0, 0.4),
    (1, -0.4), (1, 0.4), (0.4, -1), (0.4, 1), (0.4, -0.4), (0.4, 0.4),
]  # fmt: skip


def test_expanded_table_is_the_papers_and_standard_is_its_prefix() -> None:
    np.testing.assert_array_equal(EXPANDED_ACTIONS.fractions, np.array(PAPER_TABLE, float))
    assert EXPANDED_ACTIONS.n == 15 and STANDARD_ACTIONS.n == 6
    np.testing.assert_array_equal(STANDARD_ACTIONS.fractions, EXPANDED_ACTIONS.fractions[:6])
    assert STANDARD_ACTIONS.names == EXPANDED_ACTIONS.names[:6]
    assert len(set(EXPANDED_ACTIONS.names)) == 15  # every name tells its action apart


def test_names_say_direction_right_is_negative() -> None:
    names = EXPANDED_ACTIONS.names
    assert names[STOP_ACTION] == "stop"
    assert names[0] == "fwd+right" and names[4] == "fwd+left"
    assert names[1] == "spin+right" and names[5] == "spin+left"
    assert names[13] == "slow+right-gentle"


def test_stop_and_rotation_predicates() -> None:
    assert [a for a in range(15) if EXPANDED_ACTIONS.is_stop(a)] == [3]
    assert [a for a in range(15) if EXPANDED_ACTIONS.is_rotation(a)] == [1, 5, 7, 8]


def test_reduced_counterparts_keep_direction_and_lower_magnitude() -> None:
    table = EXPANDED_ACTIONS
    for a in range(table.n):
        r = table.reduced(a)
        lin, ang = table.fractions[a]
        rlin, rang = table.fractions[r]
        assert np.sign(rang) == np.sign(ang) and np.sign(rlin) == np.sign(lin)
        assert rlin <= lin and abs(rang) <= abs(ang)
        assert table.reduced(r) == r  # reduced twice changes nothing
    assert [table.reduced(a) for a in (0, 1, 2, 4, 5)] == [13, 7, 6, 14, 8]


def test_velocities_scale_by_the_robots_max_speeds() -> None:
    v = EXPANDED_ACTIONS.velocities(0.5, 1.5)
    assert v.shape == (15, 2)
    np.testing.assert_allclose(v[0], [0.5, -1.5])
    np.testing.assert_allclose(v[13], [0.2, -0.6])


def test_action_table_by_name() -> None:
    assert action_table("standard") is STANDARD_ACTIONS
    assert action_table("expanded") is EXPANDED_ACTIONS
    with pytest.raises(UnknownActionSetError, match="Did you mean 'expanded'"):
        action_table("expandd")
