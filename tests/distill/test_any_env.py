"""Distilling any Gymnasium env: CartPole-v1 with a hand-written expert, feature names from the
user, flattened Dict observations, and the one-line errors before any rollout."""

from __future__ import annotations

import gymnasium as gym
import numpy as np
import pytest
from gymnasium import spaces

from msviper_gym.distill import Distiller
from msviper_gym.errors import SpaceMismatchError
from msviper_gym.evaluation import evaluate
from msviper_gym.experts import as_expert
from msviper_gym.rollouts import (
    ExpertActor,
    FlatInputExpert,
    GymEnvFactory,
    ScenarioSetFactory,
    adapt_expert,
)

NAMES = ["cart_x", "cart_v", "pole_angle", "pole_omega"]


def balance(obs: np.ndarray) -> np.ndarray:
    """The CartPole expert: a linear rule on the pole, push right (1) when the pole falls right,
    i.e. when angle + 0.5 x angular velocity > 0. It holds the pole for all 500 steps."""
    obs = np.asarray(obs)
    return (obs[:, 2] + 0.5 * obs[:, 3] > 0).astype(np.int64)


def small(**kw) -> Distiller:
    base = dict(
        n_iter=2, n_trajectories=3, n_eval_episodes=3, max_leaf_nodes=16, sample_size=None,
        rollout_policy="student", seed=0,
    )
    base.update(kw)
    return Distiller(**base)


def test_cartpole_tree_of_at_most_31_nodes_reaches_the_expert_return(tmp_path) -> None:
    d = small(n_trajectories=10, run_dir=str(tmp_path / "run")).fit(
        balance, env_id="CartPole-v1", feature_names=NAMES
    )
    assert d.tree_.node_count <= 31
    assert list(d.tree_.feature_names) == NAMES
    assert [f["name"] for f in d.tree_.layout] == NAMES  # the layout travels in the tree file
    # the same 20 held-out episodes (seeds 10000-10019) for the tree and the expert
    factory = GymEnvFactory("CartPole-v1")
    tree = evaluate(d.policy_, factory, None, 20, 10_000).summary["mean_reward"]
    expert = evaluate(ExpertActor(as_expert(balance)), factory, None, 20, 10_000).summary["mean_reward"]
    assert expert == 500.0
    assert tree >= expert


def test_without_names_features_are_x_i() -> None:
    d = small(n_iter=1, n_eval_episodes=1, trajectory_length=20, eval_max_steps=20).fit(
        balance, env_id="CartPole-v1"
    )
    assert list(d.tree_.feature_names) == ["x[0]", "x[1]", "x[2]", "x[3]"]


def test_bad_feature_names_fail_before_any_rollout(tmp_path) -> None:
    with pytest.raises(SpaceMismatchError, match="expected 4 distinct names"):
        small(run_dir=str(tmp_path / "r")).fit(balance, env_id="CartPole-v1", feature_names=["a"])
    assert not (tmp_path / "r" / "history.jsonl").exists()


def test_a_box_action_space_is_refused_in_one_line() -> None:
    with pytest.raises(SpaceMismatchError) as err:
        small().fit(lambda obs: np.zeros(len(obs), np.int64), env_id="Pendulum-v1")
    assert "Discrete action space" in str(err.value) and "Box" in str(err.value)
    assert "\n" not in str(err.value)


class DictEnv(gym.Env):
    """A Dict observation: a Box "pos" and a Discrete "mode"; reward 1 when the action is the
    sign of pos[0] (0 negative, 1 positive)."""

    observation_space = spaces.Dict(
        {"pos": spaces.Box(-1.0, 1.0, (2,), np.float32), "mode": spaces.Discrete(3)}
    )
    action_space = spaces.Discrete(2)

    def reset(self, *, seed=None, options=None):
        super().reset(seed=seed)
        self.t = 0
        return self._obs(), {}

    def _obs(self):
        self.pos = self.np_random.uniform(-1, 1, 2).astype(np.float32)
        return {"pos": self.pos, "mode": int(self.np_random.integers(3))}

    def step(self, action):
        reward = float(int(action) == int(self.pos[0] > 0))
        self.t += 1
        return self._obs(), reward, False, self.t >= 20, {}


class SequenceEnv(DictEnv):
    observation_space = spaces.Dict({"points": spaces.Sequence(spaces.Box(-1.0, 1.0, (2,)))})


for _name, _cls in (("Dict", DictEnv), ("Sequence", SequenceEnv)):
    if f"AnyEnvTest/{_name}-v0" not in gym.registry:
        gym.register(f"AnyEnvTest/{_name}-v0", entry_point=_cls, max_episode_steps=20)


def test_a_flattenable_dict_observation_is_distilled_on_flat_vectors() -> None:
    # flattened in Gymnasium's (sorted) key order: mode one-hot (3), then pos (2); the expert
    # reads the flat vector: pos[0] is entry 3
    d = small(n_iter=1, n_eval_episodes=2, max_leaf_nodes=4).fit(
        lambda obs: (np.asarray(obs)[:, 3] > 0).astype(np.int64), env_id="AnyEnvTest/Dict-v0"
    )
    assert d.tree_.n_features == 2 + 3
    # named after the Dict's keys: entry i of a key's flattened part is key[i]
    assert list(d.tree_.feature_names) == ["mode[0]", "mode[1]", "mode[2]", "pos[0]", "pos[1]"]
    assert d.history_[0]["mean_reward"] == 20.0


def test_an_expert_of_a_2d_box_is_fed_its_own_shape() -> None:
    seen = []

    def table_expert(obs):
        seen.append(np.asarray(obs).shape[1:])
        return (np.asarray(obs)[:, 0, 1] > 0).astype(np.int64)

    expert = as_expert(table_expert, observation_space=spaces.Box(-1, 1, (2, 2), np.float32),
                       action_space=spaces.Discrete(2))
    adapted = adapt_expert(expert, spaces.Box(-1, 1, (4,), np.float32))
    assert isinstance(adapted, FlatInputExpert)
    assert adapted.act(np.array([[0, 1, 0, 0], [0, -1, 0, 0]], np.float32)).tolist() == [1, 0]
    assert seen == [(2, 2)]
    assert adapt_expert(expert, spaces.Box(-1, 1, (5,), np.float32)) is expert  # no fit: as is


def test_an_unflattenable_dict_observation_is_one_line() -> None:
    with pytest.raises(SpaceMismatchError) as err:
        small().fit(balance, env_id="AnyEnvTest/Sequence-v0")
    assert "cannot be flattened" in str(err.value) and "Sequence" in str(err.value)
    assert "\n" not in str(err.value)


def test_a_scenario_set_with_different_spaces_is_refused_before_any_rollout(tmp_path) -> None:
    factory = ScenarioSetFactory([("CartPole-v1", {}), ("Acrobot-v1", {})])
    with pytest.raises(SpaceMismatchError) as err:
        small(run_dir=str(tmp_path / "r")).fit(balance, factory)
    message = str(err.value)
    assert "'Acrobot-v1'" in message and "'CartPole-v1'" in message and "\n" not in message
    assert not (tmp_path / "r" / "history.jsonl").exists()
    with pytest.raises(SpaceMismatchError, match="stage 'Acrobot-v1' has observation space"):
        factory.check_spaces()


def test_a_scenario_set_of_cartpole_variants_is_a_curriculum() -> None:
    factory = ScenarioSetFactory(
        [("CartPole-v1", {"max_episode_steps": 30}), ("CartPole-v1", {"max_episode_steps": 60})]
    )
    d = small(n_iter=1, n_eval_episodes=2).fit(balance, factory, feature_names=NAMES)
    assert d.scenarios_ == ["CartPole-v1#0", "CartPole-v1#1"]
    assert [row["scenario"] for row in d.history_] == d.scenarios_
    assert d.trajectory_length_ == [30, 60]
