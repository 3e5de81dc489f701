"""TreePolicy: a DecisionTree as a stable-baselines3 policy, and the benchmarks
runner that measures it."""

from __future__ import annotations

import io
import warnings
from pathlib import Path

import gymnasium as gym
import numpy as np
import pytest
import torch as th
from gymnasium import spaces
from hypothesis import given, settings
from hypothesis import strategies as st
from sklearn.tree import DecisionTreeClassifier
from stable_baselines3 import A2C, DQN, PPO
from stable_baselines3.common.evaluation import evaluate_policy
from stable_baselines3.common.monitor import Monitor
from stable_baselines3.common.vec_env import DummyVecEnv

from msviper_gym.errors import MsviperError
from msviper_gym.policy import (
    ObservationError,
    SpaceMismatchError,
    TreePolicy,
    TreeStateError,
    TreeTrainingError,
    attach_tree,
)
from msviper_gym.tree import LEAF, DecisionTree

N_FEATURES = 6
N_ACTIONS = 4
OBS_SPACE = spaces.Box(-5.0, 5.0, (N_FEATURES,), np.float32)
ACT_SPACE = spaces.Discrete(N_ACTIONS)


def _random_data(n: int, seed: int) -> tuple[np.ndarray, np.ndarray]:
    rng = np.random.default_rng(seed)
    X = rng.normal(size=(n, N_FEATURES))
    y = (np.floor(X[:, 0] * 1.5 + X[:, 1] * X[:, 2]) % N_ACTIONS).astype(np.int64)
    return X, y


@pytest.fixture(scope="module")
def clf() -> DecisionTreeClassifier:
    X, y = _random_data(3000, 0)
    return DecisionTreeClassifier(max_depth=8, random_state=0).fit(X, y)


@pytest.fixture
def tree(clf: DecisionTreeClassifier) -> DecisionTree:
    return DecisionTree.from_sklearn(
        clf,
        feature_names=[f"f{i}" for i in range(N_FEATURES)],
        action_names=["a", "b", "c", "d"],
        layout=[{"name": f"f{i}", "group": "goal"} for i in range(N_FEATURES)],
        metadata={"source": "test", "seed": np.int64(0)},
    )


@pytest.fixture
def policy(tree: DecisionTree) -> TreePolicy:
    return TreePolicy.from_tree(tree, (OBS_SPACE, ACT_SPACE))


def _stump(n_features: int, action_left: int, action_right: int, feature: int = 0) -> DecisionTree:
    """A depth-1 tree: ``x[feature] <= 0`` -> ``action_left`` else ``action_right``."""
    return DecisionTree(
        feature=[feature, LEAF, LEAF],
        threshold=[0.0, 0.0, 0.0],
        left=[1, LEAF, LEAF],
        right=[2, LEAF, LEAF],
        action=[action_left, action_left, action_right],
        n_node_samples=[10, 6, 4],
        n_features=n_features,
    )


# --------------------------------------------------------------------------- CartPole heuristic
def _cartpole_tree() -> DecisionTree:
    """A tree fitted to ``action = int(pole_angle + 0.5 * angular_velocity > 0)``."""
    rng = np.random.default_rng(1)
    X = rng.uniform(-1.0, 1.0, (6000, 4)) * np.array([2.4, 2.0, 0.21, 2.0])
    y = (X[:, 2] + 0.5 * X[:, 3] > 0).astype(np.int64)
    clf = DecisionTreeClassifier(max_depth=8, random_state=0).fit(X.astype(np.float32), y)
    return DecisionTree.from_sklearn(clf, feature_names=["x", "x_dot", "theta", "theta_dot"])


@pytest.fixture(scope="module")
def cartpole_tree() -> DecisionTree:
    return _cartpole_tree()


def _cartpole() -> gym.Env:
    return Monitor(gym.make("CartPole-v1"))


class TestConstruction:
    def test_sb3_positional_signature(self, tree: DecisionTree) -> None:
        # How SB3 algorithms build a policy: (obs_space, act_space, lr_schedule, **kwargs).
        policy = TreePolicy(OBS_SPACE, ACT_SPACE, lambda _: 3e-4, tree=tree, use_sde=False)
        assert policy.tree is tree
        assert policy.optimizer.param_groups[0]["lr"] == pytest.approx(3e-4)
        assert list(policy.parameters()) == []

    @pytest.mark.parametrize("kind", ["env", "vecenv", "pair", "model"])
    def test_from_tree_accepts_env_vecenv_pair_and_model(
        self, cartpole_tree: DecisionTree, kind: str
    ) -> None:
        env = gym.make("CartPole-v1")
        source = {
            "env": lambda: env,
            "vecenv": lambda: DummyVecEnv([lambda: env]),
            "pair": lambda: (env.observation_space, env.action_space),
            "model": lambda: PPO(
                "MlpPolicy", env, policy_kwargs={"net_arch": [4]}, n_steps=16, batch_size=16
            ),
        }[kind]()
        policy = TreePolicy.from_tree(cartpole_tree, source)
        assert policy.observation_space == env.observation_space
        assert policy.action_space == env.action_space

    def test_from_tree_rejects_something_without_spaces(self, tree: DecisionTree) -> None:
        with pytest.raises(TypeError, match="observation_space, action_space"):
            TreePolicy.from_tree(tree, 42)

    def test_rejects_network_kwargs_and_names_the_fix(self, tree: DecisionTree) -> None:
        with pytest.raises(TypeError, match=r"net_arch.*attach_tree"):
            TreePolicy(OBS_SPACE, ACT_SPACE, None, tree=tree, net_arch=[64, 64])

    def test_rejects_use_sde(self, tree: DecisionTree) -> None:
        with pytest.raises(ValueError, match="use_sde"):
            TreePolicy(OBS_SPACE, ACT_SPACE, None, tree=tree, use_sde=True)

    def test_rejects_non_tree(self) -> None:
        with pytest.raises(TypeError, match=r"DecisionTree.*from_sklearn"):
            TreePolicy(OBS_SPACE, ACT_SPACE, tree="not a tree")  # type: ignore[arg-type]

    def test_placeholder_refuses_to_predict(self) -> None:
        policy = TreePolicy(OBS_SPACE, ACT_SPACE)
        assert policy.is_placeholder
        assert policy.tree.node_count == 1
        with pytest.raises(TreeStateError, match="no tree yet"):
            policy.predict(np.zeros(N_FEATURES, np.float32))


class TestSpaces:
    def test_box_action_space_is_refused_with_reason(self, tree: DecisionTree) -> None:
        box = spaces.Box(-1.0, 1.0, (2,), np.float32)
        with pytest.raises(SpaceMismatchError, match=r"Box\(.*discrete action ids") as info:
            TreePolicy(OBS_SPACE, box, tree=tree)
        assert isinstance(info.value, ValueError)
        assert isinstance(info.value, MsviperError)

    def test_box_action_space_refused_without_tree_too(self) -> None:
        with pytest.raises(SpaceMismatchError, match="discrete action ids"):
            TreePolicy(OBS_SPACE, spaces.Box(-1.0, 1.0, (2,)))

    def test_discrete_must_start_at_zero(self, tree: DecisionTree) -> None:
        with pytest.raises(SpaceMismatchError, match="starting at 0"):
            TreePolicy(OBS_SPACE, spaces.Discrete(N_ACTIONS, start=1), tree=tree)

    @pytest.mark.parametrize(
        "obs_space",
        [
            spaces.Box(0.0, 1.0, (2, 3), np.float32),
            spaces.Dict({"a": spaces.Box(0.0, 1.0, (6,))}),
            spaces.Discrete(6),
        ],
        ids=["2d-box", "dict", "discrete"],
    )
    def test_observation_space_must_be_flat_box(
        self, tree: DecisionTree, obs_space: spaces.Space
    ) -> None:
        with pytest.raises(SpaceMismatchError, match=r"flat Box .*\(6,\).*FlattenObservation"):
            TreePolicy(obs_space, ACT_SPACE, tree=tree)

    def test_observation_width_must_match_tree(self, tree: DecisionTree) -> None:
        with pytest.raises(SpaceMismatchError, match=r"splits on 6 features.*expected \(6,\)"):
            TreePolicy(spaces.Box(0.0, 1.0, (5,)), ACT_SPACE, tree=tree)

    def test_leaf_actions_must_fit_action_space(self) -> None:
        with pytest.raises(SpaceMismatchError, match=r"action ids \[7\].*valid ids 0\.\.3"):
            TreePolicy(OBS_SPACE, ACT_SPACE, tree=_stump(N_FEATURES, 1, 7))

    def test_inner_node_action_is_not_checked(self) -> None:
        # Only leaves act; an inner node's majority label is what a prune would turn it into.
        stump = DecisionTree(
            feature=[0, LEAF, LEAF],
            threshold=[0.0, 0.0, 0.0],
            left=[1, LEAF, LEAF],
            right=[2, LEAF, LEAF],
            action=[7, 1, 2],
            n_features=N_FEATURES,
            action_names=[str(a) for a in range(8)],
        )
        TreePolicy(OBS_SPACE, ACT_SPACE, tree=stump)
        stump.prune(0)  # now the root is a leaf returning 7
        with pytest.raises(SpaceMismatchError, match=r"action ids \[7\]"):
            TreePolicy(OBS_SPACE, ACT_SPACE, tree=stump)


class TestPredict:
    def test_single_observation_matches_sklearn(
        self, policy: TreePolicy, clf: DecisionTreeClassifier
    ) -> None:
        X, _ = _random_data(200, 5)
        for row in X.astype(np.float32):
            action, state = policy.predict(row)
            assert state is None
            assert isinstance(action, np.ndarray)
            assert action.shape == ()
            assert action.dtype == np.int64
            assert int(action) == clf.predict(row[None])[0]

    def test_batch_matches_sklearn(self, policy: TreePolicy, clf: DecisionTreeClassifier) -> None:
        X, _ = _random_data(500, 6)
        for data in (X, X.astype(np.float32)):
            actions, state = policy.predict(data)
            assert state is None
            assert actions.shape == (500,)
            assert actions.dtype == np.int64
            np.testing.assert_array_equal(actions, clf.predict(data))

    def test_single_row_batch_keeps_batch_dimension(self, policy: TreePolicy) -> None:
        actions, _ = policy.predict(np.zeros((1, N_FEATURES), np.float32))
        assert actions.shape == (1,)

    def test_lists_ints_and_float64_are_accepted(
        self, policy: TreePolicy, clf: DecisionTreeClassifier
    ) -> None:
        row = [0.5, -1.0, 2.0, 0.0, 1.0, -0.25]
        expected = clf.predict(np.array([row]))[0]
        assert int(policy.predict(row)[0]) == expected
        assert int(policy.predict(np.array(row, np.float64))[0]) == expected
        ints = np.array([1, -1, 2, 0, 1, 0])
        assert int(policy.predict(ints)[0]) == clf.predict(ints[None])[0]
        assert policy.predict(ints[None].repeat(3, 0))[0].shape == (3,)

    def test_state_and_deterministic_are_passed_through(self, policy: TreePolicy) -> None:
        obs = np.ones(N_FEATURES, np.float32)
        marker = (np.zeros(3),)
        a1, s1 = policy.predict(obs, state=marker, episode_start=np.ones(1), deterministic=False)
        a2, _ = policy.predict(obs, deterministic=True)
        assert s1 is marker
        assert a1 == a2

    def test_float32_rounding_matches_sklearn_at_thresholds(
        self, policy: TreePolicy, clf: DecisionTreeClassifier
    ) -> None:
        # Values at and one float64 ulp around each threshold: sklearn compares in float32.
        t = clf.tree_
        inner = np.flatnonzero(t.children_left != -1)
        rows = []
        for node in inner:
            for value in (
                t.threshold[node],
                np.nextafter(t.threshold[node], np.inf),
                np.nextafter(t.threshold[node], -np.inf),
            ):
                row = np.zeros(N_FEATURES)
                row[t.feature[node]] = value
                rows.append(row)
        X = np.array(rows)
        single = np.array([int(policy.predict(row)[0]) for row in X])
        np.testing.assert_array_equal(single, clf.predict(X))
        np.testing.assert_array_equal(policy.predict(X)[0], clf.predict(X))

    @settings(max_examples=60, deadline=None)
    @given(
        st.lists(
            st.floats(-10.0, 10.0, allow_nan=False, width=32),
            min_size=N_FEATURES,
            max_size=N_FEATURES,
        )
    )
    def test_single_and_batch_agree(self, row: list[float]) -> None:
        # A module-level tree: hypothesis does not mix with function-scoped fixtures.
        policy = _HYPOTHESIS_POLICY
        x = np.array(row, np.float32)
        single = int(policy.predict(x)[0])
        assert single == int(policy.predict(x[None])[0][0])
        assert single == int(policy.tree.predict(x[None])[0])

    @pytest.mark.parametrize("bad", [np.nan, np.inf, -np.inf])
    @pytest.mark.parametrize("index", [0, N_FEATURES - 1])
    def test_non_finite_single_observation(
        self, policy: TreePolicy, bad: float, index: int
    ) -> None:
        obs = np.zeros(N_FEATURES, np.float32)
        obs[index] = bad
        with pytest.raises(ObservationError, match=rf"NaN or infinity.*index {index}") as info:
            policy.predict(obs)
        assert isinstance(info.value, ValueError)

    @pytest.mark.parametrize("dtype", [np.float32, np.float64])
    def test_non_finite_in_batch_names_row_and_column(
        self, policy: TreePolicy, dtype: type
    ) -> None:
        X = np.zeros((10, N_FEATURES), dtype)
        X[7, 3] = np.nan
        with pytest.raises(ObservationError, match=r"index \(7, 3\)"):
            policy.predict(X)

    def test_float64_beyond_float32_range_is_refused_for_one_observation(
        self, policy: TreePolicy
    ) -> None:
        obs = np.zeros(N_FEATURES)
        obs[2] = 1e300
        with pytest.raises(ObservationError, match="NaN or infinity"):
            policy.predict(obs)

    def test_huge_finite_values_are_not_mistaken_for_infinity(
        self, policy: TreePolicy, clf: DecisionTreeClassifier
    ) -> None:
        # Their sum overflows float32, which only triggers the exact check.
        obs = np.full(N_FEATURES, 3e38, np.float32)
        assert int(policy.predict(obs)[0]) == clf.predict(obs[None])[0]
        batch = np.stack([obs, -obs])
        with np.errstate(over="ignore", invalid="ignore"):  # sklearn's own finiteness check
            expected = clf.predict(batch)
        np.testing.assert_array_equal(policy.predict(batch)[0], expected)

    @pytest.mark.parametrize("shape", [(5,), (N_FEATURES + 1,), (2, 5), (2, 3, N_FEATURES), ()])
    def test_wrong_shape_names_expected_shape(
        self, policy: TreePolicy, shape: tuple[int, ...]
    ) -> None:
        with pytest.raises(ObservationError, match=r"expected .*\(6,\).*\(n_envs, 6\)") as info:
            policy.predict(np.zeros(shape, np.float32))
        assert str(shape) in str(info.value)

    def test_gym_reset_tuple_is_explained(self, policy: TreePolicy) -> None:
        with pytest.raises(ObservationError, match=r"\(observation, info\) tuple"):
            policy.predict((np.zeros(N_FEATURES, np.float32), {}))  # type: ignore[arg-type]

    @pytest.mark.parametrize("shape", [(N_FEATURES,), (2, N_FEATURES)])
    def test_non_numeric_observation_is_refused(
        self, policy: TreePolicy, shape: tuple[int, ...]
    ) -> None:
        with pytest.raises(ObservationError, match="real numbers, got an array of dtype <U1"):
            policy.predict(np.full(shape, "a"))
        with pytest.raises(ObservationError, match="dtype complex128"):
            policy.predict(np.zeros(shape, complex))

    def test_ragged_list_is_refused(self, policy: TreePolicy) -> None:
        with pytest.raises(ObservationError, match="could not be read as an array"):
            policy.predict([[0.0] * N_FEATURES, [0.0]])

    def test_dict_observation_is_refused(self, policy: TreePolicy) -> None:
        with pytest.raises(ObservationError, match="dict observation"):
            policy.predict({"obs": np.zeros(N_FEATURES)})


class TestTorchPath:
    def test_predict_and_forward_on_tensors(
        self, policy: TreePolicy, clf: DecisionTreeClassifier
    ) -> None:
        X, _ = _random_data(64, 9)
        obs = th.as_tensor(X, dtype=th.float32)
        for out in (policy._predict(obs), policy(obs), policy.forward(obs, deterministic=False)):
            assert isinstance(out, th.Tensor)
            assert out.dtype == th.int64
            assert out.shape == (64,)
            np.testing.assert_array_equal(out.numpy(), clf.predict(X.astype(np.float32)))

    def test_one_dimensional_tensor_gives_scalar_tensor(self, policy: TreePolicy) -> None:
        out = policy(th.zeros(N_FEATURES))
        assert out.shape == ()
        assert int(out) == int(policy.predict(np.zeros(N_FEATURES))[0])

    def test_tensor_observation_to_predict(self, policy: TreePolicy) -> None:
        obs = th.zeros((3, N_FEATURES))
        np.testing.assert_array_equal(policy.predict(obs)[0], policy.predict(obs.numpy())[0])

    def test_nan_tensor_is_refused(self, policy: TreePolicy) -> None:
        obs = th.zeros((2, N_FEATURES))
        obs[1, 0] = float("nan")
        with pytest.raises(ObservationError):
            policy(obs)


_HYPOTHESIS_POLICY = TreePolicy.from_tree(
    DecisionTree.from_sklearn(
        DecisionTreeClassifier(max_depth=6, random_state=3).fit(*_random_data(1000, 3))
    ),
    (OBS_SPACE, ACT_SPACE),
)


class TestStateDict:
    def test_holds_only_typed_tensors(self, policy: TreePolicy, tree: DecisionTree) -> None:
        sd = policy.state_dict()
        assert set(sd) == {
            "tree_feature",
            "tree_threshold",
            "tree_left",
            "tree_right",
            "tree_action",
            "tree_n_node_samples",
            "tree_detached",
            "tree_info",
        }
        assert all(isinstance(v, th.Tensor) for v in sd.values())
        assert sd["tree_threshold"].dtype == th.float64
        assert sd["tree_info"].dtype == th.uint8
        assert sd["tree_detached"].dtype == th.bool
        for key in ("feature", "left", "right", "action", "n_node_samples"):
            assert sd[f"tree_{key}"].dtype == th.int64
            np.testing.assert_array_equal(sd[f"tree_{key}"].numpy(), getattr(tree, key))
        np.testing.assert_array_equal(sd["tree_threshold"].numpy(), tree.threshold)

    def test_weights_only_round_trip(self, policy: TreePolicy) -> None:
        buffer = io.BytesIO()
        th.save(policy.state_dict(), buffer)
        buffer.seek(0)
        loaded = th.load(buffer, weights_only=True)
        fresh = TreePolicy(OBS_SPACE, ACT_SPACE)
        fresh.load_state_dict(loaded)
        assert not fresh.is_placeholder
        X, _ = _random_data(300, 11)
        np.testing.assert_array_equal(fresh.predict(X)[0], policy.predict(X)[0])
        assert fresh.tree.feature_names == policy.tree.feature_names
        assert fresh.tree.action_names == ("a", "b", "c", "d")
        assert fresh.tree.layout == policy.tree.layout
        assert fresh.tree.metadata == {"source": "test", "seed": 0}
        np.testing.assert_array_equal(fresh.tree.n_node_samples, policy.tree.n_node_samples)

    def test_load_resizes_buffers_both_ways(self, policy: TreePolicy) -> None:
        small = TreePolicy.from_tree(_stump(N_FEATURES, 0, 3), (OBS_SPACE, ACT_SPACE))
        big_nodes = policy.tree.node_count
        small.load_state_dict(policy.state_dict())
        assert small.tree_feature.shape == (big_nodes,)
        assert small.tree.node_count == big_nodes
        policy.load_state_dict(TreePolicy.from_tree(_stump(N_FEATURES, 0, 3), small).state_dict())
        assert policy.tree_action.shape == (3,)
        assert int(policy.predict(np.full(N_FEATURES, -1.0))[0]) == 0
        assert int(policy.predict(np.full(N_FEATURES, 1.0))[0]) == 3

    def test_loaded_tree_must_fit_spaces(self, policy: TreePolicy) -> None:
        wide = TreePolicy.from_tree(
            _stump(N_FEATURES + 2, 0, 1), (spaces.Box(-1, 1, (N_FEATURES + 2,)), ACT_SPACE)
        )
        with pytest.raises(SpaceMismatchError, match="splits on 8 features"):
            policy.load_state_dict(wide.state_dict())
        many = TreePolicy.from_tree(_stump(N_FEATURES, 0, 9), (OBS_SPACE, spaces.Discrete(10)))
        with pytest.raises(SpaceMismatchError, match=r"action ids \[9\]"):
            policy.load_state_dict(many.state_dict())
        # the refused loads left the policy as it was
        assert policy.tree.node_count == policy.tree_feature.shape[0] > 3

    def test_corrupt_info_is_refused(self, policy: TreePolicy) -> None:
        sd = policy.state_dict()
        sd["tree_info"] = th.tensor(list(b"{not json"), dtype=th.uint8)
        with pytest.raises(TreeStateError, match="JSON"):
            policy.load_state_dict(sd)
        sd["tree_info"] = th.tensor(list(b'{"format": "other"}'), dtype=th.uint8)
        with pytest.raises(TreeStateError, match="'other'"):
            policy.load_state_dict(sd)

    def test_corrupt_structure_is_refused(self, policy: TreePolicy) -> None:
        sd = policy.state_dict()
        sd["tree_left"] = sd["tree_left"].clone()
        sd["tree_left"][0] = 10_000
        with pytest.raises(TreeStateError, match="does not hold a valid tree") as info:
            policy.load_state_dict(sd)
        assert isinstance(info.value, ValueError)
        sd = policy.state_dict()
        sd["tree_action"] = sd["tree_action"][:-1]
        with pytest.raises(TreeStateError, match="needs the same"):
            policy.load_state_dict(sd)

    def test_wrong_dtype_is_refused(self, policy: TreePolicy) -> None:
        sd = policy.state_dict()
        sd["tree_threshold"] = sd["tree_threshold"].float()
        with pytest.raises(TreeStateError, match=r"tree_threshold.*torch\.float64"):
            policy.load_state_dict(sd)

    def test_missing_key_is_reported_by_torch(self, policy: TreePolicy) -> None:
        sd = policy.state_dict()
        del sd["tree_action"]
        with pytest.raises(RuntimeError, match="tree_action"):
            policy.load_state_dict(sd)

    def test_edits_are_predicted_and_saved_with_their_log(self, policy: TreePolicy) -> None:
        obs = np.zeros(N_FEATURES, np.float32)
        leaf = int(policy.tree.apply(obs[None])[0])
        new_action = (int(policy.tree.action[leaf]) + 1) % N_ACTIONS
        policy.tree.set_leaf_action(leaf, new_action)
        assert int(policy.predict(obs)[0]) == new_action
        assert int(policy.predict(obs[None])[0][0]) == new_action
        assert int(policy.state_dict()["tree_action"][leaf]) == new_action
        fresh = TreePolicy(OBS_SPACE, ACT_SPACE)
        fresh.load_state_dict(policy.state_dict())
        assert int(fresh.predict(obs)[0]) == new_action
        assert len(fresh.tree.edit_log) == 1
        assert fresh.tree.n_plus() == policy.tree.n_plus() == 1

    def test_prune_changes_node_rows_and_loads(self, policy: TreePolicy) -> None:
        tree = policy.tree
        inner = int(np.flatnonzero(~tree.is_leaf)[1])
        tree.prune(inner)
        assert tree.detached.any()
        fresh = TreePolicy(OBS_SPACE, ACT_SPACE)
        fresh.load_state_dict(policy.state_dict())
        np.testing.assert_array_equal(fresh.tree.detached, tree.detached)
        X, _ = _random_data(300, 13)
        np.testing.assert_array_equal(fresh.predict(X)[0], tree.predict(X))
        tree.compact()  # fewer rows: the next load shrinks the buffers
        fresh.load_state_dict(policy.state_dict())
        assert fresh.tree_feature.shape == (tree.node_count,)
        np.testing.assert_array_equal(fresh.predict(X)[0], tree.predict(X))

    def test_edit_to_an_action_outside_the_space_is_caught(self, policy: TreePolicy) -> None:
        obs = np.zeros(N_FEATURES, np.float32)
        leaf = int(policy.tree.apply(obs[None])[0])
        extra = policy.tree.add_action("extra")
        assert extra == N_ACTIONS
        policy.tree.set_leaf_action(leaf, extra)
        with pytest.raises(SpaceMismatchError, match=r"action 4, outside the action space"):
            policy.predict(obs)
        with pytest.raises(SpaceMismatchError, match="outside the action space"):
            policy.predict(obs[None].repeat(2, 0))
        with pytest.raises(SpaceMismatchError, match="outside the action space"):
            policy.state_dict()

    def test_tree_setter_swaps_and_validates(self, policy: TreePolicy) -> None:
        policy.tree = _stump(N_FEATURES, 2, 1)
        assert policy.tree_feature.shape == (3,)
        assert int(policy.predict(np.full(N_FEATURES, -1.0))[0]) == 2
        with pytest.raises(SpaceMismatchError):
            policy.tree = _stump(N_FEATURES - 1, 0, 1)
        with pytest.raises(TypeError):
            policy.tree = None  # type: ignore[assignment]

    def test_to_device_keeps_predicting(self, policy: TreePolicy) -> None:
        moved = policy.to("cpu")
        assert moved.device == th.device("cpu")
        assert moved.predict(np.zeros(N_FEATURES))[0].shape == ()


class TestFiles:
    def test_save_load_round_trip(self, policy: TreePolicy, tmp_path: Path) -> None:
        path = tmp_path / "policy.pt"
        policy.save(str(path))
        loaded = TreePolicy.load(str(path))
        assert loaded.observation_space == OBS_SPACE
        assert loaded.action_space == ACT_SPACE
        X, _ = _random_data(300, 12)
        np.testing.assert_array_equal(loaded.predict(X)[0], policy.predict(X)[0])
        assert loaded.tree.metadata == {"source": "test", "seed": 0}

    def test_saved_file_needs_no_pickle(self, policy: TreePolicy, tmp_path: Path) -> None:
        path = tmp_path / "policy.pt"
        policy.save(str(path))
        saved = th.load(path, weights_only=True)  # raises if anything would need unpickling
        assert saved["data"]["format"] == "msviper-gym/tree-policy"
        assert saved["data"]["action_space"] == {"type": "Discrete", "n": N_ACTIONS, "start": 0}

    def test_load_rejects_other_files(self, tmp_path: Path) -> None:
        path = tmp_path / "other.pt"
        th.save({"weights": th.zeros(3)}, path)
        with pytest.raises(TreeStateError, match="not a TreePolicy file"):
            TreePolicy.load(str(path))
        pickled = tmp_path / "pickled.pt"
        th.save({"data": {"space": OBS_SPACE}}, pickled)
        with pytest.raises(TreeStateError, match="not a TreePolicy file"):
            TreePolicy.load(str(pickled))


class TestWithSB3:
    def test_evaluate_policy_reaches_high_reward(self, cartpole_tree: DecisionTree) -> None:
        env = _cartpole()
        env.reset(seed=0)
        policy = TreePolicy.from_tree(cartpole_tree, env)
        mean, _ = evaluate_policy(policy, env, n_eval_episodes=5)
        assert mean > 150.0

    def test_evaluate_policy_on_vecenv(self, cartpole_tree: DecisionTree) -> None:
        vec = DummyVecEnv([_cartpole, _cartpole])
        vec.seed(0)
        policy = TreePolicy.from_tree(cartpole_tree, vec)
        rewards, lengths = evaluate_policy(
            policy, vec, n_eval_episodes=4, return_episode_rewards=True
        )
        assert len(rewards) == 4
        assert np.mean(rewards) > 150.0
        assert lengths == [int(r) for r in rewards]  # CartPole pays 1 per step

    def test_a_constant_tree_scores_low(self) -> None:
        # The reward assertion above is real: a tree that always pushes left fails fast.
        env = _cartpole()
        env.reset(seed=0)
        policy = TreePolicy.from_tree(_stump(4, 0, 0), env)
        mean, _ = evaluate_policy(policy, env, n_eval_episodes=3)
        assert mean < 50.0

    def test_ppo_policy_swap_predicts_with_tree(self, cartpole_tree: DecisionTree) -> None:
        env = gym.make("CartPole-v1")
        model = PPO(
            "MlpPolicy", env, policy_kwargs={"net_arch": [8]}, n_steps=16, batch_size=16, seed=0
        )
        model.policy = TreePolicy.from_tree(cartpole_tree, model)
        X = np.random.default_rng(2).uniform(-0.2, 0.2, (50, 4)).astype(np.float32)
        np.testing.assert_array_equal(model.predict(X)[0], cartpole_tree.predict(X))
        action, state = model.predict(X[0], deterministic=True)
        assert action.shape == () and state is None
        assert int(action) == cartpole_tree.predict(X[:1])[0]

    @pytest.mark.parametrize("algo", [PPO, A2C, DQN], ids=lambda a: a.__name__)
    def test_save_load_keeps_the_tree(
        self, cartpole_tree: DecisionTree, tmp_path: Path, algo: type
    ) -> None:
        env = gym.make("CartPole-v1")
        extra = {"buffer_size": 100} if algo is DQN else {"n_steps": 16}
        with warnings.catch_warnings():
            warnings.simplefilter("ignore")
            model = algo("MlpPolicy", env, policy_kwargs={"net_arch": [64, 64]}, seed=0, **extra)
        assert attach_tree(model, cartpole_tree) is model
        assert model.policy_class is TreePolicy and model.policy_kwargs == {}
        path = tmp_path / "model_tree.zip"
        model.save(path)
        X = np.random.default_rng(3).uniform(-0.2, 0.2, (100, 4)).astype(np.float32)
        expected = cartpole_tree.predict(X)
        for loaded in (algo.load(path), algo.load(path, env=env)):
            assert isinstance(loaded.policy, TreePolicy)
            assert not loaded.policy.is_placeholder
            np.testing.assert_array_equal(loaded.predict(X, deterministic=True)[0], expected)
            assert loaded.policy.tree.feature_names == ("x", "x_dot", "theta", "theta_dot")
        mean, _ = evaluate_policy(loaded, _cartpole(), n_eval_episodes=2)
        assert mean > 150.0

    def test_dqn_learn_is_refused_clearly(self, cartpole_tree: DecisionTree) -> None:
        # DQN collects steps with predict(), then asks for training mode: refused by name.
        env = DummyVecEnv([_cartpole])
        with warnings.catch_warnings():
            warnings.simplefilter("ignore")
            model = DQN(
                "MlpPolicy",
                env,
                policy_kwargs={"net_arch": [4]},
                buffer_size=100,
                learning_starts=0,
                train_freq=1,
                seed=0,
            )
        attach_tree(model, cartpole_tree)
        with pytest.raises(TreeTrainingError, match="distillation"):
            model.learn(total_timesteps=16)

    @pytest.mark.parametrize("algo", [PPO, A2C])
    def test_on_policy_learn_is_refused_clearly(self, algo, cartpole_tree: DecisionTree) -> None:
        """PPO/A2C used to fail with 'too many values to unpack' (or, with 3 envs, unpack the
        actions as values and log-probabilities)."""
        for n_envs in (1, 3):
            env = DummyVecEnv([_cartpole] * n_envs)
            model = algo("MlpPolicy", env, n_steps=8, seed=0, device="cpu",
                         **({"batch_size": 8} if algo is PPO else {}))  # fmt: skip
            attach_tree(model, cartpole_tree)
            with pytest.raises(TreeTrainingError, match=r"PPO/A2C learn\(\) cannot train"):
                model.learn(total_timesteps=16)
            obs = th.zeros((2, 4))
            assert model.policy(obs).shape == (2,)  # called directly, it still acts

    def test_space_mismatch_messages_are_short(self, cartpole_tree: DecisionTree) -> None:
        wide = gym.spaces.Box(-np.inf, np.inf, (213,), np.float32)
        with pytest.raises(SpaceMismatchError) as info:
            TreePolicy.from_tree(cartpole_tree, (wide, gym.spaces.Discrete(2)))
        message = str(info.value)
        assert "Box(shape=(213,), dtype=float32)" in message and len(message) < 300
        with pytest.raises(SpaceMismatchError) as info:
            TreePolicy.from_tree(cartpole_tree, (wide, gym.spaces.Box(-1, 1, (3,))))
        assert len(str(info.value)) < 400 and "Box(shape=(3,), dtype=float32)" in str(info.value)

    def test_training_mode_is_refused_eval_mode_is_fine(self, policy: TreePolicy) -> None:
        policy.set_training_mode(False)
        assert not policy.training
        with pytest.raises(TreeTrainingError, match="no gradients"):
            policy.set_training_mode(True)

    def test_dqn_q_net_alias_argmax_is_the_tree(self, cartpole_tree: DecisionTree) -> None:
        policy = TreePolicy.from_tree(cartpole_tree, gym.make("CartPole-v1"))
        X = np.random.default_rng(5).uniform(-0.2, 0.2, (20, 4)).astype(np.float32)
        q = policy.q_net(th.as_tensor(X))
        assert q.shape == (20, 2) and q.dtype == th.float32
        np.testing.assert_array_equal(q.argmax(dim=1).numpy(), cartpole_tree.predict(X))
        assert policy.q_net.state_dict() == {}
        assert list(policy.state_dict()) == list(policy.state_dict())  # no q_net.* entries
        assert not any(k.startswith("q_net") for k in policy.state_dict())

    def test_attach_tree_accepts_a_policy_and_checks_spaces(
        self, cartpole_tree: DecisionTree, tree: DecisionTree
    ) -> None:
        env = gym.make("CartPole-v1")
        model = PPO("MlpPolicy", env, policy_kwargs={"net_arch": [4]}, n_steps=16, batch_size=16)
        tp = TreePolicy.from_tree(cartpole_tree, env)
        assert attach_tree(model, tp).policy is tp
        other = TreePolicy.from_tree(tree, (OBS_SPACE, ACT_SPACE))
        with pytest.raises(SpaceMismatchError, match="expected the same"):
            attach_tree(model, other)
        with pytest.raises(SpaceMismatchError):
            attach_tree(model, tree)  # 6 features, CartPole has 4

    def test_dqn_deterministic_predict_uses_the_tree(self, cartpole_tree: DecisionTree) -> None:
        env = gym.make("CartPole-v1")
        with warnings.catch_warnings():
            warnings.simplefilter("ignore")
            model = DQN("MlpPolicy", env, policy_kwargs={"net_arch": [8]}, buffer_size=100, seed=0)
        model.policy = TreePolicy.from_tree(cartpole_tree, model)
        X = np.random.default_rng(4).uniform(-0.2, 0.2, (60, 4)).astype(np.float32)
        expected = cartpole_tree.predict(X)
        model.exploration_rate = 1.0  # every non-deterministic call would explore
        np.random.seed(0)
        model.action_space.seed(0)
        det = np.array([int(model.predict(x, deterministic=True)[0]) for x in X])
        np.testing.assert_array_equal(det, expected)
        np.testing.assert_array_equal(model.predict(X, deterministic=True)[0], expected)
        explored = np.array([int(model.predict(x, deterministic=False)[0]) for x in X])
        assert (explored != expected).any()  # random actions, not the tree's
        batch, _ = model.predict(X, deterministic=False)
        assert batch.shape == (60,)
        model.exploration_rate = 0.0
        greedy = np.array([int(model.predict(x, deterministic=False)[0]) for x in X])
        np.testing.assert_array_equal(greedy, expected)


class TestBenchmarksRunner:
    def test_discovers_bench_modules(self) -> None:
        import benchmarks

        assert "tree" in benchmarks.available()

    def test_unknown_name_suggests_nearest(self, capsys: pytest.CaptureFixture[str]) -> None:
        from benchmarks.__main__ import main

        assert main(["tre"]) == 2
        assert "Did you mean 'tree'?" in capsys.readouterr().err
        assert main(["--list"]) == 0
        assert "tree" in capsys.readouterr().out.split()

    def test_benchmark_tree_is_paper_sized(self) -> None:
        from benchmarks.bench_tree import N_FEATURES as WIDTH
        from benchmarks.bench_tree import fit_tree

        clf = fit_tree(0, n_samples=20_000)
        assert clf.n_features_in_ == WIDTH == 213
        assert clf.get_depth() == 16
        assert 350 <= clf.tree_.node_count <= 411

    @pytest.mark.slow
    def test_bench_tree_quick_run_prints_figures(self, capsys: pytest.CaptureFixture[str]) -> None:
        from benchmarks.__main__ import main

        assert main(["bench_tree", "--quick"]) == 0
        out = capsys.readouterr().out
        assert "predictions equal sklearn's: True" in out
        assert out.count("µs") >= 3 and "ms" in out
        assert "PASS" in out or "SHORT" in out
