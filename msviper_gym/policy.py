"""``TreePolicy``: a distilled :class:`~msviper_gym.tree.DecisionTree` as an SB3 policy.

A :class:`TreePolicy` is a :class:`stable_baselines3.common.policies.BasePolicy`, so existing SB3
code runs a tree where it ran a network::

    from stable_baselines3.common.evaluation import evaluate_policy
    from msviper_gym.policy import TreePolicy

    policy = TreePolicy.from_tree(tree, env)          # env, VecEnv, model or (obs_space, act_space)
    action, _ = policy.predict(obs)                   # shape () for one observation, (n,) for n
    mean, std = evaluate_policy(policy, env, n_eval_episodes=10)
    policy.save("tree_policy.pt"); policy = TreePolicy.load("tree_policy.pt")

The tree lives in two synchronised forms: the :class:`DecisionTree` itself (``policy.tree``),
which :meth:`TreePolicy.predict` walks without touching torch, and registered torch buffers
(``tree_feature``, ``tree_threshold``, ``tree_left``, ``tree_right``, ``tree_action``,
``tree_n_node_samples``, ``tree_detached``, and ``tree_info``: the rest of the tree's JSON form —
names, layout, metadata, edit log — as UTF-8 bytes), so that ``state_dict()`` holds only tensors
and SB3's ``weights_only=True`` loading accepts it. The policy holds the tree object itself, not a
copy: an edit made through ``policy.tree`` (``set_leaf_action``, ``prune``, ...) acts at the next
prediction, and ``state_dict()`` re-reads the tree, so a saved policy is the edited one, edit log
included. Loading a state dict whose tree has another node count resizes the buffers; the loaded
tree is checked by :meth:`DecisionTree.from_dict` and against the policy's spaces.

Putting a tree into an SB3 model
--------------------------------
For prediction alone, ``model.policy = TreePolicy.from_tree(tree, model)`` is enough:
``model.predict(obs)`` then calls the tree (for DQN, ``model.predict(obs, deterministic=True)``
does; with ``deterministic=False`` DQN still draws a random action with probability
``model.exploration_rate`` before asking the policy, as it does for its own network).

To make the model survive ``model.save(path)`` and ``PPO.load(path)`` (also A2C, DQN), three
attributes must change together, which :func:`attach_tree` does::

    model.policy = TreePolicy.from_tree(tree, model).to(model.device)
    model.policy_class = TreePolicy   # PPO.load rebuilds the policy from this class ...
    model.policy_kwargs = {}          # ... with these kwargs (an MlpPolicy's net_arch would fail)

    attach_tree(model, tree)          # the same three lines (and DQN's q_net aliases)
    model.save("ppo_tree.zip")
    model = PPO.load("ppo_tree.zip")  # model.policy is a TreePolicy predicting the same actions

``PPO.load`` builds a placeholder ``TreePolicy`` from the saved spaces and then loads the saved
state dict into it, which restores the tree (buffers resized to its node count). The optimizer an
SB3 model saves as ``policy.optimizer`` is an empty Adam: a tree has no parameters. A model with a
tree predicts and evaluates, but cannot ``learn()``: trees are grown by distillation, not gradients
(``learn()`` raises :class:`TreeTrainingError`: DQN's when SB3 switches the policy to training
mode, PPO's and A2C's when their rollout collection asks the policy for values and
log-probabilities).
The same recipe works for DQN: ``DQN.load`` also asks the policy for ``q_net``/``q_net_target``,
which a TreePolicy answers with a parameter-free module of one-hot "Q-values" whose argmax is the
tree's action.
"""

from __future__ import annotations

import json
import pickle
import sys
from collections.abc import Callable
from typing import Any, TypeVar

import numpy as np
import torch as th
from gymnasium import spaces
from numpy.typing import NDArray
from stable_baselines3.common.policies import BasePolicy
from stable_baselines3.common.utils import get_device

from msviper_gym.errors import MsviperError, SpaceMismatchError, short_repr
from msviper_gym.experts import space_summary
from msviper_gym.tree import LEAF, DecisionTree
from msviper_gym.tree.errors import TreeFormatError

__all__ = [
    "ObservationError",
    "SpaceMismatchError",
    "TreePolicy",
    "TreeStateError",
    "TreeTrainingError",
    "attach_tree",
]

SelfTreePolicy = TypeVar("SelfTreePolicy", bound="TreePolicy")

#: Name and version of the file that :meth:`TreePolicy.save` writes and of the ``tree_info`` JSON.
FORMAT_NAME = "msviper-gym/tree-policy"
FORMAT_VERSION = 1

# (buffer name, DecisionTree attribute, torch dtype) of the per-node arrays.
_ARRAY_BUFFERS: tuple[tuple[str, str, th.dtype], ...] = (
    ("tree_feature", "feature", th.int64),
    ("tree_threshold", "threshold", th.float64),
    ("tree_left", "left", th.int64),
    ("tree_right", "right", th.int64),
    ("tree_action", "action", th.int64),
    ("tree_n_node_samples", "n_node_samples", th.int64),
    ("tree_detached", "detached", th.bool),
)
# Keys of DecisionTree.to_dict() that the per-node buffers hold instead of tree_info.
_NODE_KEYS = ("nodes", "detached", "node_count")
_INFO_BUFFER = "tree_info"
_BUFFER_NAMES = (*(name for name, _, _ in _ARRAY_BUFFERS), _INFO_BUFFER)

# Keyword arguments of SB3's BaseModel/BasePolicy that a TreePolicy accepts (and mostly ignores:
# a tree has no features extractor and no parameters to optimise).
_SB3_KWARGS = frozenset(
    {
        "features_extractor_class",
        "features_extractor_kwargs",
        "normalize_images",
        "optimizer_class",
        "optimizer_kwargs",
        "squash_output",
    }
)


class ObservationError(MsviperError, ValueError):
    """An observation has the wrong shape or contains NaN or infinity."""


class TreeStateError(MsviperError, ValueError):
    """A state dict or policy file does not hold a well-formed tree."""


class TreeTrainingError(MsviperError, RuntimeError):
    """SB3 tried to train a TreePolicy by gradients (``model.learn()``)."""


# ---------------------------------------------------------------------------------------- helpers
# SB3's on-policy training loop, which calls ``policy(obs)`` for (actions, values, log_probs).
_SB3_TRAINING_FRAMES = (
    ("stable_baselines3.common.on_policy_algorithm", "collect_rollouts"),
    ("stable_baselines3.common.on_policy_algorithm", "train"),
    ("stable_baselines3.ppo.ppo", "train"),
    ("stable_baselines3.a2c.a2c", "train"),
)


def _called_by_sb3_training(max_depth: int = 6) -> bool:
    """Whether a caller a few frames up is SB3's on-policy training loop."""
    frame = sys._getframe(2)
    for _ in range(max_depth):
        if frame is None:
            return False
        if (frame.f_globals.get("__name__"), frame.f_code.co_name) in _SB3_TRAINING_FRAMES:
            return True
        frame = frame.f_back
    return False


def _encode_info(tree: DecisionTree, placeholder: bool) -> th.Tensor:
    """``tree_info``: the tree's JSON form without the per-node arrays, as uint8 bytes."""
    data = tree.to_dict()  # validates the tree
    for key in _NODE_KEYS:
        data.pop(key, None)
    info = {
        "format": FORMAT_NAME,
        "version": FORMAT_VERSION,
        "placeholder": placeholder,
        "tree": data,
    }
    raw = json.dumps(info, allow_nan=False, separators=(",", ":")).encode("utf-8")
    return th.from_numpy(np.frombuffer(raw, dtype=np.uint8).copy())


def _decode_info(tensor: Any, key: str) -> dict[str, Any]:
    if not isinstance(tensor, th.Tensor) or tensor.dtype != th.uint8 or tensor.dim() != 1:
        got = (
            f"dtype {tensor.dtype} and shape {tuple(tensor.shape)}"
            if isinstance(tensor, th.Tensor)
            else type(tensor).__name__
        )
        raise TreeStateError(f"state dict entry {key!r} must be a 1-D uint8 tensor, got {got}")
    try:
        info = json.loads(tensor.detach().cpu().numpy().tobytes().decode("utf-8"))
    except (UnicodeDecodeError, json.JSONDecodeError) as exc:
        raise TreeStateError(f"state dict entry {key!r} does not hold UTF-8 JSON: {exc}") from exc
    if not isinstance(info, dict) or info.get("format") != FORMAT_NAME:
        got = info.get("format") if isinstance(info, dict) else type(info).__name__
        raise TreeStateError(
            f"state dict entry {key!r} has format {got!r}, expected {FORMAT_NAME!r}"
        )
    version = info.get("version")
    if type(version) is not int or not 1 <= version <= FORMAT_VERSION:
        raise TreeStateError(
            f"state dict entry {key!r} has version {version!r}; this msviper-gym reads versions "
            f"1..{FORMAT_VERSION} (upgrade msviper-gym to load a newer policy)"
        )
    if not isinstance(info.get("tree"), dict):
        raise TreeStateError(f"state dict entry {key!r} lacks the tree description")
    return info


def _placeholder_tree(n_features: int) -> DecisionTree:
    """The single-leaf tree a TreePolicy holds before a state dict is loaded into it."""
    return DecisionTree(
        feature=[LEAF],
        threshold=[0.0],
        left=[LEAF],
        right=[LEAF],
        action=[0],
        n_node_samples=[0],
        n_features=n_features,
    )


def _check_spaces(
    tree: DecisionTree | None, observation_space: spaces.Space, action_space: spaces.Space
) -> tuple[int, ...]:
    """Check that ``tree`` can act in these spaces (only the kinds of space when ``tree`` is
    None); return the observation shape."""
    width = "n_features" if tree is None else str(tree.n_features)
    if not isinstance(action_space, spaces.Discrete):
        raise SpaceMismatchError(
            f"TreePolicy needs a Discrete action space, got {space_summary(action_space)}: "
            "decision-tree leaves "
            "output discrete action ids. Discretise the actions (e.g. a table of motion "
            "primitives, see msviper_gym.actions) and distil against the Discrete env."
        )
    if int(action_space.start) != 0:
        raise SpaceMismatchError(
            f"TreePolicy needs a Discrete action space starting at 0, got "
            f"{space_summary(action_space)}: "
            "leaves hold action ids 0..n-1"
        )
    if not isinstance(observation_space, spaces.Box) or len(observation_space.shape) != 1:
        raise SpaceMismatchError(
            f"TreePolicy needs a flat Box observation space of shape ({width},), got "
            f"{space_summary(observation_space)}; flatten structured observations first "
            "(gymnasium.wrappers.FlattenObservation)"
        )
    if tree is None:
        return (int(observation_space.shape[0]),)
    if observation_space.shape != (tree.n_features,):
        raise SpaceMismatchError(
            f"the tree splits on {tree.n_features} features but the observation space "
            f"{space_summary(observation_space)} has shape {observation_space.shape}; expected "
            f"({tree.n_features},)"
        )
    leaf_actions = tree.action[tree.is_leaf]
    bad = leaf_actions[(leaf_actions < 0) | (leaf_actions >= action_space.n)]
    if bad.size:
        raise SpaceMismatchError(
            f"the tree's leaves return action ids {short_repr(sorted(set(bad.tolist())))}, "
            f"outside the action space {space_summary(action_space)} (valid ids "
            f"0..{int(action_space.n) - 1})"
        )
    return (int(tree.n_features),)


def _spaces_of(env_or_spaces: Any) -> tuple[spaces.Space, spaces.Space]:
    if isinstance(env_or_spaces, (tuple, list)) and len(env_or_spaces) == 2:
        return env_or_spaces[0], env_or_spaces[1]
    obs = getattr(env_or_spaces, "observation_space", None)
    act = getattr(env_or_spaces, "action_space", None)
    if obs is None or act is None:
        raise TypeError(
            "expected an env, a VecEnv, an SB3 model or an (observation_space, action_space) "
            f"pair, got {type(env_or_spaces).__name__}"
        )
    return obs, act


def _encode_space(space: spaces.Space) -> dict[str, Any]:
    """A weights-only-loadable description of a Box or Discrete space."""
    if isinstance(space, spaces.Discrete):
        return {"type": "Discrete", "n": int(space.n), "start": int(space.start)}
    if isinstance(space, spaces.Box):
        return {
            "type": "Box",
            "low": th.from_numpy(np.array(space.low, copy=True)),
            "high": th.from_numpy(np.array(space.high, copy=True)),
            "dtype": np.dtype(space.dtype).name,
        }
    raise SpaceMismatchError(
        f"TreePolicy can save Box and Discrete spaces only, got {space_summary(space)}"
    )


def _decode_space(data: Any) -> spaces.Space:
    kind = data.get("type") if isinstance(data, dict) else None
    if kind == "Discrete":
        return spaces.Discrete(int(data["n"]), start=int(data["start"]))
    if kind == "Box":
        dtype = np.dtype(data["dtype"])
        return spaces.Box(data["low"].numpy(), data["high"].numpy(), dtype=dtype)
    raise TreeStateError(f"unknown space record {data!r}; expected a Box or Discrete record")


# ---------------------------------------------------------------------------------------- policy
class TreePolicy(BasePolicy):
    """A decision tree acting as a stable-baselines3 policy over a Discrete action space.

    Parameters
    ----------
    observation_space:
        A flat :class:`gymnasium.spaces.Box` of shape ``(tree.n_features,)``.
    action_space:
        A :class:`gymnasium.spaces.Discrete` (starting at 0) containing every leaf action.
    lr_schedule:
        Accepted because SB3 algorithms pass it; only sets the learning rate of the empty
        optimizer SB3 expects a policy to have. ``None`` means 0.
    tree:
        The tree to act with. ``None`` gives a placeholder single-leaf tree (always action 0),
        which is what SB3 builds before it loads a saved state dict; predicting with a
        placeholder raises :class:`TreeStateError`.
    use_sde:
        Passed by SB3's on-policy algorithms; must be False (a tree has no noise to explore with).
    **kwargs:
        SB3's ``BaseModel`` options (``normalize_images``, ``optimizer_class``,
        ``optimizer_kwargs``, ...). Network options such as ``net_arch`` are refused.

    Raises
    ------
    SpaceMismatchError
        If the action space is not Discrete, the observation space is not a flat Box of the
        tree's width, or a leaf returns an action outside the action space.
    """

    def __init__(
        self,
        observation_space: spaces.Space,
        action_space: spaces.Space,
        lr_schedule: Callable[[float], float] | None = None,
        *,
        tree: DecisionTree | None = None,
        use_sde: bool = False,
        **kwargs: Any,
    ) -> None:
        unknown = sorted(set(kwargs) - _SB3_KWARGS)
        if unknown:
            raise TypeError(
                f"TreePolicy got unexpected keyword arguments {unknown}; these configure a "
                "neural network, and a tree has none. If they come from a model's "
                "policy_kwargs, put the tree in with msviper_gym.policy.attach_tree(model, tree), "
                "which also resets model.policy_kwargs."
            )
        if use_sde:
            raise ValueError("TreePolicy got use_sde=True; a decision tree is deterministic")
        if kwargs.get("squash_output"):
            raise ValueError("TreePolicy got squash_output=True; it outputs discrete action ids")
        optimizer_class = kwargs.pop("optimizer_class", th.optim.Adam)
        optimizer_kwargs = kwargs.pop("optimizer_kwargs", None) or {}
        super().__init__(
            observation_space,
            action_space,
            optimizer_class=optimizer_class,
            optimizer_kwargs=optimizer_kwargs,
            **kwargs,
        )
        placeholder = tree is None
        if tree is None:
            (n_features,) = _check_spaces(None, observation_space, action_space)
            tree = _placeholder_tree(n_features)
        elif not isinstance(tree, DecisionTree):
            raise TypeError(
                f"tree must be a msviper_gym.tree.DecisionTree, got {type(tree).__name__}; "
                "convert a fitted DecisionTreeClassifier with DecisionTree.from_sklearn(clf)"
            )
        for name, _, dtype in _ARRAY_BUFFERS:
            self.register_buffer(name, th.zeros(0, dtype=dtype))
        self.register_buffer(_INFO_BUFFER, th.zeros(0, dtype=th.uint8))
        self._tree: DecisionTree = _placeholder_tree(1)
        self._placeholder = True
        self._obs_shape: tuple[int, ...] = (0,)
        self._n_actions = 0
        self._set_tree(tree, placeholder=placeholder)
        lr = float(lr_schedule(1.0)) if lr_schedule is not None else 0.0
        # SB3 saves and restores ``policy.optimizer``; a tree has no parameters, so it is empty.
        self.optimizer = self.optimizer_class([{"params": []}], lr=lr, **self.optimizer_kwargs)

    # ------------------------------------------------------------------ construction
    @classmethod
    def from_tree(
        cls: type[SelfTreePolicy], tree: DecisionTree, env_or_spaces: Any
    ) -> SelfTreePolicy:
        """Build a policy for ``tree`` in the spaces of an env, a VecEnv, an SB3 model, or an
        ``(observation_space, action_space)`` pair."""
        observation_space, action_space = _spaces_of(env_or_spaces)
        return cls(observation_space, action_space, tree=tree)

    @property
    def tree(self) -> DecisionTree:
        """The tree the policy acts with (the object itself: edits to it take effect)."""
        return self._tree

    @tree.setter
    def tree(self, tree: DecisionTree) -> None:
        if not isinstance(tree, DecisionTree):
            raise TypeError(
                f"tree must be a msviper_gym.tree.DecisionTree, got {type(tree).__name__}"
            )
        self._set_tree(tree, placeholder=False)

    @property
    def is_placeholder(self) -> bool:
        """True while the policy holds the single-leaf tree it was built with for loading."""
        return self._placeholder

    @property
    def device(self) -> th.device:
        """The device of the tree buffers (a tree has no parameters to ask)."""
        return self.tree_feature.device

    def _set_tree(self, tree: DecisionTree, *, placeholder: bool) -> None:
        self._obs_shape = _check_spaces(tree, self.observation_space, self.action_space)
        self._n_actions = int(self.action_space.n)  # type: ignore[attr-defined]
        info = _encode_info(tree, placeholder)  # validates the tree before anything changes
        self._tree = tree
        self._placeholder = placeholder
        self._write_buffers(info)

    def _write_buffers(self, info: th.Tensor | None = None) -> None:
        """Copy the tree into the buffers (replacing only those whose content changed)."""
        if info is None:
            _check_spaces(self._tree, self.observation_space, self.action_space)
            info = _encode_info(self._tree, self._placeholder)
        device = self.tree_feature.device
        for name, attr, dtype in _ARRAY_BUFFERS:
            array = getattr(self._tree, attr)
            current = self._buffers[name]
            if (
                current is not None
                and current.shape == array.shape
                and np.array_equal(current.cpu().numpy(), array)
            ):
                continue
            self._buffers[name] = th.as_tensor(
                np.array(array, copy=True), dtype=dtype, device=device
            )
        current = self._buffers[_INFO_BUFFER]
        if current is None or not th.equal(current.cpu(), info):
            self._buffers[_INFO_BUFFER] = info.to(device)

    def _save_to_state_dict(
        self, destination: dict[str, Any], prefix: str, keep_vars: bool
    ) -> None:
        # Re-read the tree first, so that edits made through ``policy.tree`` are saved.
        self._write_buffers()
        super()._save_to_state_dict(destination, prefix, keep_vars)

    def _tree_from_state(
        self, state_dict: dict[str, Any], prefix: str
    ) -> tuple[DecisionTree, bool]:
        """Build and check the tree held by the ``prefix`` entries of a state dict."""
        info = _decode_info(state_dict[prefix + _INFO_BUFFER], prefix + _INFO_BUFFER)
        arrays: dict[str, NDArray[Any]] = {}
        n_nodes = None
        for name, attr, dtype in _ARRAY_BUFFERS:
            tensor = state_dict[prefix + name]
            if not isinstance(tensor, th.Tensor) or tensor.dtype != dtype or tensor.dim() != 1:
                got = (
                    f"{tensor.dtype} tensor of shape {tuple(tensor.shape)}"
                    if isinstance(tensor, th.Tensor)
                    else type(tensor).__name__
                )
                raise TreeStateError(
                    f"state dict entry {prefix + name!r} must be a 1-D {dtype} tensor, got {got}"
                )
            if n_nodes is None:
                n_nodes = int(tensor.shape[0])
            elif tensor.shape[0] != n_nodes:
                raise TreeStateError(
                    f"state dict entry {prefix + name!r} has {tensor.shape[0]} rows; "
                    f"{prefix}tree_feature has {n_nodes}; every per-node entry needs the same"
                )
            arrays[attr] = tensor.detach().cpu().numpy()
        data = dict(info["tree"])
        data["node_count"] = n_nodes
        data["nodes"] = {attr: a.tolist() for attr, a in arrays.items() if attr != "detached"}
        data["detached"] = np.flatnonzero(arrays["detached"]).tolist()
        try:
            tree = DecisionTree.from_dict(data)
        except TreeFormatError as exc:
            raise TreeStateError(f"the state dict does not hold a valid tree: {exc}") from exc
        _check_spaces(tree, self.observation_space, self.action_space)
        return tree, bool(info.get("placeholder", False))

    def _load_from_state_dict(
        self,
        state_dict: dict[str, Any],
        prefix: str,
        local_metadata: dict[str, Any],
        strict: bool,
        missing_keys: list[str],
        unexpected_keys: list[str],
        error_msgs: list[str],
    ) -> None:
        if not all(prefix + name in state_dict for name in _BUFFER_NAMES):
            # Let torch report what is missing; the tree stays as it is.
            super()._load_from_state_dict(
                state_dict,
                prefix,
                local_metadata,
                strict,
                missing_keys,
                unexpected_keys,
                error_msgs,
            )
            return
        tree, placeholder = self._tree_from_state(state_dict, prefix)
        # Resize the buffers to the incoming tree so torch's shape check passes.
        for name in _BUFFER_NAMES:
            incoming = state_dict[prefix + name]
            current = self._buffers[name]
            if current is not None and current.shape != incoming.shape:
                self._buffers[name] = th.empty(
                    incoming.shape, dtype=current.dtype, device=current.device
                )
        n_errors = len(error_msgs)
        super()._load_from_state_dict(
            state_dict, prefix, local_metadata, strict, missing_keys, unexpected_keys, error_msgs
        )
        if len(error_msgs) == n_errors:
            self._tree = tree
            self._placeholder = placeholder
            self._obs_shape = (tree.n_features,)

    def _get_constructor_parameters(self) -> dict[str, Any]:
        data = super()._get_constructor_parameters()
        data.update(
            lr_schedule=self._dummy_schedule,
            optimizer_class=self.optimizer_class,
            optimizer_kwargs=self.optimizer_kwargs,
        )
        return data

    # ------------------------------------------------------------------ prediction
    def _not_finite(self, x: NDArray[np.floating[Any]], offset: int = 0) -> ObservationError:
        bad = np.argwhere(~np.isfinite(x))[0]
        index = int(bad[0]) if x.ndim == 1 else (int(bad[0]) + offset, int(bad[1]))
        return ObservationError(
            f"the observation contains NaN or infinity: value {x[tuple(bad)]} at index {index} "
            f"({x.dtype}); expected finite values. Check the env or wrapper that produced it."
        )

    def _bad_action(self, action: int) -> SpaceMismatchError:
        return SpaceMismatchError(
            f"the tree returned action {action}, outside the action space "
            f"{space_summary(self.action_space)}; "
            "an edit gave a leaf an action the env does not have"
        )

    def _wrong_shape(self, shape: tuple[int, ...]) -> ObservationError:
        n = self._obs_shape[0]
        return ObservationError(
            f"expected an observation of shape ({n},) or a batch of shape (n_envs, {n}), "
            f"got shape {shape}"
        )

    def _as_array(self, observation: Any) -> NDArray[Any]:
        """Anything but an ndarray: explain the common mistakes, else convert."""
        if (
            isinstance(observation, tuple)
            and len(observation) == 2
            and isinstance(observation[1], dict)
        ):
            raise ObservationError(
                "predict() got an (observation, info) tuple; pass the observation only: "
                "`obs, info = env.reset()` (Gymnasium) vs `obs = vec_env.reset()` (SB3 VecEnv)"
            )
        if isinstance(observation, dict):
            raise ObservationError(
                "predict() got a dict observation; TreePolicy takes flat arrays of shape "
                f"{self._obs_shape} (flatten with gymnasium.wrappers.FlattenObservation)"
            )
        if isinstance(observation, th.Tensor):
            observation = observation.detach().cpu().numpy()
        try:
            return np.asarray(observation)
        except (TypeError, ValueError) as exc:
            raise ObservationError(
                f"the observation could not be read as an array ({exc}); expected an array of "
                f"shape {self._obs_shape} or (n_envs, {self._obs_shape[0]})"
            ) from exc

    def _to_float32(self, x: NDArray[Any]) -> NDArray[np.float32]:
        if x.dtype.kind not in "biuf":
            raise ObservationError(
                f"observations must be real numbers, got an array of dtype {x.dtype}; expected "
                f"float32 values of shape {self._obs_shape}"
            )
        with np.errstate(over="ignore", invalid="ignore"):
            return x.astype(np.float32)

    def _predict_numpy(self, observation: Any) -> tuple[NDArray[np.int64], bool]:
        """Actions for one observation (shape ``()``) or a batch (``(n,)``), and if batched."""
        if self._placeholder:
            raise TreeStateError(
                "this TreePolicy holds no tree yet (it was built with tree=None); pass tree=..., "
                "use TreePolicy.from_tree(tree, env), or load a saved state dict into it"
            )
        x = observation if type(observation) is np.ndarray else self._as_array(observation)
        if x.shape == self._obs_shape:
            # The tree compares in float32 (as scikit-learn does), so cast first: a float64 value
            # beyond float32's range is then infinite and refused.
            if x.dtype != np.float32:
                x = self._to_float32(x)
            if not np.isfinite(x).all():
                raise self._not_finite(x)
            action = self._tree.predict_one(x)
            if action >= self._n_actions:
                raise self._bad_action(action)
            return np.array(action, dtype=np.int64), False
        if x.ndim != 2 or x.shape[1:] != self._obs_shape:
            raise self._wrong_shape(x.shape)
        if x.dtype != np.float32 and x.dtype != np.float64:
            x = self._to_float32(x)
        # float64 batches go to the tree as they are (it compares in float32 without a copy).
        # Every value is checked for NaN/infinity in the pass that routes the rows (each block
        # of rows is checked while it is read into the cache), split across threads.
        actions, bad = self._tree._route_checked(x, True, True)
        if bad >= 0:
            raise self._not_finite(x[bad : bad + 1], offset=bad)
        if actions.size and actions.max() >= self._n_actions:
            raise self._bad_action(int(actions.max()))
        return actions, True

    def predict(
        self,
        observation: NDArray[Any] | dict[str, NDArray[Any]],
        state: tuple[NDArray[Any], ...] | None = None,
        episode_start: NDArray[Any] | None = None,
        deterministic: bool = True,
    ) -> tuple[NDArray[np.int64], tuple[NDArray[Any], ...] | None]:
        """Return ``(actions, state)`` as SB3's ``BasePolicy.predict`` does.

        One observation of shape ``(n_features,)`` gives an int64 array of shape ``()``; a batch
        (a VecEnv's observations) of shape ``(n, n_features)`` gives shape ``(n,)``. ``state`` is
        returned unchanged (``None`` for a tree) and ``deterministic`` has no effect: a tree
        always acts the same way. The tree compares observations in float32, as scikit-learn
        does, and they must be finite. (A single float64 observation is cast first, so a value
        beyond float32's range counts as infinite; a float64 batch is read without a copy, and
        such a value routes as infinity would.)

        A single observation costs about as much as :meth:`DecisionTree.predict_one` plus a
        finiteness check (a few µs); batches use the tree's compiled kernel, with every value
        checked for NaN/infinity chunk by chunk just before the chunk is routed, and large
        batches are split across threads.

        Raises
        ------
        ObservationError
            On a wrong shape, NaN or infinity, or an ``(obs, info)`` tuple.
        SpaceMismatchError
            If an edit made the tree return an action outside the action space.
        TreeStateError
            If the policy still holds the placeholder tree (built with ``tree=None``).
        """
        actions, _ = self._predict_numpy(observation)
        return actions, state

    def _predict(self, observation: th.Tensor, deterministic: bool = True) -> th.Tensor:
        """The actions (int64 tensor on the observation's device) for a tensor of observations."""
        actions, _ = self._predict_numpy(observation)
        return th.as_tensor(actions, device=observation.device)

    def forward(self, obs: th.Tensor, deterministic: bool = True) -> th.Tensor:
        """Same as :meth:`_predict`: the action ids for a tensor of observations.

        PPO's and A2C's rollout collection (``model.learn()``) calls the policy expecting a
        network's ``(actions, values, log_probs)``; there it raises :class:`TreeTrainingError`
        (instead of letting the actions be unpacked as three values).
        """
        if _called_by_sb3_training():
            raise TreeTrainingError(
                "PPO/A2C learn() cannot train a TreePolicy: their rollouts need a network's "
                "values and log-probabilities, and a decision tree has no gradients. Trees are "
                "fitted by distillation (msviper_gym.distill) and changed by tree edits; use a "
                "model with a tree for predict() and evaluate_policy()."
            )
        return self._predict(obs, deterministic=deterministic)

    def set_training_mode(self, mode: bool) -> None:
        """SB3 switches a policy to training mode only to update it by gradient steps, which a
        tree cannot take: ``mode=True`` raises :class:`TreeTrainingError`."""
        if mode:
            raise TreeTrainingError(
                "SB3 tried to train a TreePolicy (model.learn()); a decision tree has no "
                "gradients. Trees are fitted by distillation (msviper_gym.distill) and changed "
                "by tree edits; use the model with a tree for predict() and evaluate_policy()."
            )
        super().set_training_mode(False)

    # ------------------------------------------------------------------ files
    def save(self, path: str) -> None:
        """Save the policy to ``path`` with ``torch.save``, in a form ``torch.load`` reads with
        ``weights_only=True`` (tensors, spaces as plain records, no pickled classes)."""
        state_dict = {key: value.detach().cpu() for key, value in self.state_dict().items()}
        data = {
            "format": FORMAT_NAME,
            "version": FORMAT_VERSION,
            "observation_space": _encode_space(self.observation_space),
            "action_space": _encode_space(self.action_space),
        }
        th.save({"state_dict": state_dict, "data": data}, path)

    @classmethod
    def load(
        cls: type[SelfTreePolicy], path: str, device: th.device | str = "auto"
    ) -> SelfTreePolicy:
        """Load a policy written by :meth:`save` (read with ``weights_only=True``)."""
        device = get_device(device)
        try:
            saved = th.load(path, map_location=device, weights_only=True)
        except (RuntimeError, pickle.UnpicklingError) as exc:
            raise TreeStateError(
                f"{path!s} is not a TreePolicy file written by TreePolicy.save: {exc}"
            ) from exc
        data = saved.get("data") if isinstance(saved, dict) else None
        if not isinstance(data, dict) or data.get("format") != FORMAT_NAME:
            raise TreeStateError(
                f"{path!s} is not a TreePolicy file (expected format {FORMAT_NAME!r}, got "
                f"{data.get('format') if isinstance(data, dict) else type(saved).__name__!r})"
            )
        policy = cls(_decode_space(data["observation_space"]), _decode_space(data["action_space"]))
        policy.load_state_dict(saved["state_dict"])
        return policy.to(device)

    # ------------------------------------------------------------------ DQN
    @property
    def q_net(self) -> _TreeQNetwork:
        """What DQN expects at ``policy.q_net`` (and ``q_net_target``): a module giving
        "Q-values" whose argmax is the tree's action (1 there, 0 elsewhere). It lets
        ``DQN.load`` rebuild a model that holds a tree; it is no value function to train."""
        return _TreeQNetwork(self)

    @property
    def q_net_target(self) -> _TreeQNetwork:
        """The same as :attr:`q_net` (a tree has no separate target network)."""
        return _TreeQNetwork(self)

    def __repr__(self) -> str:
        return (
            f"TreePolicy({self._tree!r}, observation_space={self.observation_space}, "
            f"action_space={self.action_space})"
        )


class _TreeQNetwork(th.nn.Module):
    """One-hot "Q-values" of a TreePolicy's actions, for SB3's DQN plumbing."""

    def __init__(self, policy: TreePolicy) -> None:
        super().__init__()
        # Not a registered submodule: the policy's state dict must not list it twice.
        object.__setattr__(self, "_policy", policy)

    def forward(self, obs: th.Tensor) -> th.Tensor:
        policy: TreePolicy = self._policy
        actions = policy._predict(obs.reshape(-1, *policy.observation_space.shape))
        return th.nn.functional.one_hot(actions, int(policy.action_space.n)).to(th.float32)

    def _predict(self, observation: th.Tensor, deterministic: bool = True) -> th.Tensor:
        return self._policy._predict(observation, deterministic)


def attach_tree(model: Any, tree_or_policy: DecisionTree | TreePolicy) -> Any:
    """Make ``model`` (an SB3 algorithm such as PPO) act with a tree, and save/load with it.

    Sets ``model.policy`` to a :class:`TreePolicy` on the model's device, ``model.policy_class``
    to :class:`TreePolicy` and ``model.policy_kwargs`` to ``{}`` — what ``PPO.load`` (or
    ``A2C.load``, ``DQN.load``) needs to rebuild the policy — and, for DQN, its ``q_net`` and
    ``q_net_target`` aliases. Returns the model (changed in place).

    Raises
    ------
    SpaceMismatchError
        If a given policy's spaces differ from the model's.
    """
    if isinstance(tree_or_policy, TreePolicy):
        policy = tree_or_policy
        if (
            policy.observation_space != model.observation_space
            or policy.action_space != model.action_space
        ):
            raise SpaceMismatchError(
                f"the TreePolicy acts in {space_summary(policy.observation_space)} -> "
                f"{space_summary(policy.action_space)}, the model in "
                f"{space_summary(model.observation_space)} -> {space_summary(model.action_space)}"
                "; expected the same"
            )
    else:
        policy = TreePolicy.from_tree(tree_or_policy, model)
    model.policy = policy.to(model.device)
    model.policy_class = TreePolicy
    model.policy_kwargs = {}
    if hasattr(model, "q_net"):  # DQN keeps aliases of its policy's networks
        model.q_net = policy.q_net
        model.q_net_target = policy.q_net_target
    return model
