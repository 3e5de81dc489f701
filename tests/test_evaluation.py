"""Episode metrics: reward/ts, success, collision, timeout, freezing, oscillation, |Δω|."""

from __future__ import annotations

import gymnasium as gym
import numpy as np
import pytest
from hypothesis import given, settings
from hypothesis import strategies as st

from msviper_gym.actions import STANDARD_ACTIONS
from msviper_gym.evaluation import (
    angular_fractions,
    episode_metrics,
    evaluate,
    oscillation_mask,
    summarize,
)
from msviper_gym.rollouts import Episode


class Corridor(gym.Env):
    """Forward actions move 0.5 towards the goal at 10, stop moves 1 back towards the wall at 0,
    turning on the spot does not move (see tests/test_rollouts.py)."""

    observation_space = gym.spaces.Box(-5.0, 15.0, (2,), np.float32)
    action_space = gym.spaces.Discrete(6)
    action_table = STANDARD_ACTIONS
    dt = 0.1

    def __init__(self, limit: int = 20, report_velocity: bool = True) -> None:
        self.limit, self.report_velocity = limit, report_velocity

    def reset(self, *, seed=None, options=None):
        super().reset(seed=seed)
        self.x, self.t = 3.0 + self.np_random.uniform(0, 1), 0
        return np.array([self.x, 0.0], np.float32), {}

    def step(self, action):
        lin, ang = STANDARD_ACTIONS.fractions[int(action)]
        self.x += 0.5 * lin if lin else (-1.0 if ang == 0 else 0.0)
        self.t += 1
        success, collision = self.x >= 10, self.x <= 0
        truncated = self.t >= self.limit and not (success or collision)
        info = {"is_success": success, "collision": collision, "timeout": truncated}
        if self.report_velocity:
            info["executed_velocity"] = np.array([0.5 * lin, 1.5 * ang])
        reward = 20.0 if success else (-20.0 if collision else 0.1 * lin)
        return np.array([self.x, self.t], np.float32), reward, success or collision, truncated, info


def make_corridor(scenario, seed):
    return Corridor(report_velocity=scenario != "no-velocity")


def constant(action):
    def policy(obs):
        return np.full(len(obs), action)

    return policy


def zigzag(obs):
    """Turn right three steps, left three, ...: oscillation by the authors' rule (time in obs)."""
    return np.where((obs[:, 1].astype(int) // 3) % 2 == 0, 1, 5)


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
def episode(actions, rewards, **kw) -> Episode:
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
        episode([1, 1, 3, 5, 5, 2], [0, 0, 0, 0, 0, 3]), angular_fractions(STANDARD_ACTIONS)
    )
    assert m["length"] == 6 and m["reward"] == 3.0 and m["reward_per_timestep"] == 0.5
    assert m["freezing"] is True and m["timeout"] is True
    assert m["episode_time"] == pytest.approx(0.6) and m["time_unit"] == "s"
    assert m["oscillating_steps"] == 5 and m["oscillation"] == pytest.approx(5 / 6)
    # |Δω| over turns -1,-1,0,1,1,0
    assert m["mean_abs_delta_omega"] == pytest.approx((0 + 1 + 1 + 0 + 1) / 5)


def test_success_is_not_freezing_and_unknown_flags_stay_unknown() -> None:
    assert episode_metrics(episode([2], [20], success=True, timeout=False))["freezing"] is False
    m = episode_metrics(
        episode([2, 2], [1, 1], success=None, collision=None, timeout=None, dt=None)
    )
    assert m["success"] is None and m["freezing"] is None and m["time_unit"] == "steps"
    assert m["oscillation"] is None and m["mean_abs_delta_omega"] is None
    assert m["timeout"] is True  # truncated


def test_summary_rates() -> None:
    a = episode_metrics(episode([2] * 4, [1] * 4, success=True, timeout=False), np.zeros(6))
    b = episode_metrics(episode([2] * 6, [0] * 6), np.zeros(6))
    s = summarize([a, b])
    assert s["reward_per_timestep"] == pytest.approx(4 / 10)
    assert s["mean_reward"] == 2.0 and s["success_rate"] == 0.5 and s["freezing_rate"] == 0.5
    assert s["oscillation_rate"] == 0.0 and s["oscillating_episode_rate"] == 0.0
    assert summarize([]) == {"n_episodes": 0}


# ---------------------------------------------------------------------------- evaluate
def test_evaluate_measures_behaviours() -> None:
    go = evaluate(constant(2), make_corridor, None, 4, seed=0).summary
    assert go["success_rate"] == 1.0 and go["collision_rate"] == 0.0 and go["freezing_rate"] == 0.0
    assert go["time_unit"] == "s" and go["mean_episode_time"] == pytest.approx(
        0.1 * go["mean_length"]
    )
    back = evaluate(constant(3), make_corridor, None, 4, seed=0).summary
    assert back["collision_rate"] == 1.0 and back["freezing_rate"] == 0.0
    osc = evaluate(zigzag, make_corridor, None, 3, seed=0)
    s = osc.summary
    assert s["timeout_rate"] == 1.0 and s["freezing_rate"] == 1.0
    turns = np.where((np.arange(20) // 3) % 2 == 0, -1.0, 1.0)
    assert s["oscillation_rate"] == pytest.approx(oscillation_mask(turns).mean())
    assert s["oscillation_rate"] > 0.9 and s["oscillating_episode_rate"] == 1.0
    # executed angular velocity (rad/s) is used for |Δω| when the env reports it: 6 switches of
    # 2 x 1.5 rad/s over 19 step changes; without it, the table's fractions
    assert s["mean_abs_delta_omega"] == pytest.approx(1.5 * 2 * 6 / 19)
    no_vel = evaluate(zigzag, make_corridor, "no-velocity", 3, seed=0).summary
    assert no_vel["mean_abs_delta_omega"] == pytest.approx(2 * 6 / 19)
    assert len(osc.episodes) == 3 and [e["seed"] for e in osc.episodes] == [0, 1, 2]


def test_evaluate_is_deterministic_and_works_without_an_action_table() -> None:
    def balance(obs):
        return (obs[:, 2] + 0.5 * obs[:, 3] > 0).astype(int)

    a = evaluate(balance, "CartPole-v1", None, 3, seed=4, max_steps=100)
    b = evaluate(
        balance, "CartPole-v1", None, 3, seed=4, max_steps=100, backend="process", n_workers=2
    )
    assert a.to_dict()["episodes"] == b.to_dict()["episodes"]
    assert a.summary["oscillation_rate"] is None and a.summary["success_rate"] is None
    assert a.info["max_steps"] == 100
    assert evaluate(balance, "CartPole-v1", None, 1, seed=4).info["max_steps"] == 500


def test_evaluate_a_tree_policy() -> None:
    from msviper_gym.policy import TreePolicy
    from msviper_gym.tree import DecisionTree

    tree = DecisionTree(
        feature=[-1], threshold=[0.0], left=[-1], right=[-1], action=[2], n_features=2
    )
    env = Corridor()
    policy = TreePolicy.from_tree(tree, env)
    s = evaluate(policy, make_corridor, None, 2, seed=0).summary
    assert s["success_rate"] == 1.0
    with pytest.raises(ValueError, match="n_episodes"):
        evaluate(policy, make_corridor, None, 0)
