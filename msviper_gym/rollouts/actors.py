"""Acting policies for rollouts: the expert, the student tree, or a β-mixture of both (DAgger).

Whoever acts, the *label* stored with a state is always the expert's action (DAgger); the actor
only decides which states get visited. Every actor takes a batch of observations and one
random generator per episode in the batch; only :class:`BetaMixture` draws from them, one draw
per episode step, so its choices depend on the episode's seed and nothing else (not on the
backend or on how episodes are batched).
"""

from __future__ import annotations

from collections.abc import Sequence
from typing import Any

import numpy as np
from numpy.typing import NDArray

from msviper_gym.errors import MsviperError
from msviper_gym.experts import Expert, as_expert

__all__ = ["Actor", "BetaMixture", "ExpertActor", "StudentActor", "as_actor"]


class ActorError(MsviperError, TypeError):
    """An object that cannot act in an env."""


class Actor:
    """Base class: ``act(obs_batch, rngs) -> actions``."""

    name = "actor"

    def act(self, obs: NDArray[Any], rngs: Sequence[np.random.Generator]) -> NDArray[np.int64]:
        """Return one action per row of ``obs``; ``rngs[i]`` belongs to row ``i``'s episode."""
        raise NotImplementedError


class ExpertActor(Actor):
    """The expert acts (MSVIPER's rollouts, VIPER's first iteration)."""

    def __init__(self, expert: Expert) -> None:
        self.expert = expert
        self.name = "expert"

    def act(self, obs: NDArray[Any], rngs: Sequence[np.random.Generator]) -> NDArray[np.int64]:
        return self.expert.act(obs)


def _tree_of(obj: Any) -> Any:
    """The :class:`~msviper_gym.tree.DecisionTree` inside ``obj`` (itself, or a TreePolicy's)."""
    if hasattr(obj, "apply") and hasattr(obj, "node_count"):
        return obj
    inner = getattr(obj, "tree", None)
    if inner is not None and hasattr(inner, "apply") and hasattr(inner, "node_count"):
        return inner
    return None


class StudentActor(Actor):
    """The student acts: a DecisionTree, a TreePolicy, or anything with SB3's ``predict``.

    A TreePolicy is unwrapped to its DecisionTree, which predicts a batch with numpy and pickles
    without torch.
    """

    def __init__(self, policy: Any) -> None:
        tree = _tree_of(policy)
        if tree is None and not hasattr(policy, "predict"):
            raise ActorError(
                f"cannot act with a {type(policy).__name__}: expected a DecisionTree, a "
                "TreePolicy, or an object with predict(obs)"
            )
        self.tree = tree
        self.policy = policy if tree is None else None
        self.name = "student"

    def act(self, obs: NDArray[Any], rngs: Sequence[np.random.Generator]) -> NDArray[np.int64]:
        if self.tree is not None:
            return np.asarray(self.tree.predict(obs), dtype=np.int64)
        out = self.policy.predict(obs, deterministic=True)
        actions = out[0] if isinstance(out, tuple) else out
        return np.asarray(actions, dtype=np.int64).reshape(-1)


class BetaMixture(Actor):
    """DAgger's mixture: at each step the expert acts with probability ``beta``, else the student.

    The choice is drawn from the episode's own generator, so it is reproducible per seed.
    """

    def __init__(self, expert: Expert, student: Any, beta: float) -> None:
        if not 0.0 <= beta <= 1.0:
            raise ValueError(f"beta must be a probability in [0, 1], got {beta}")
        self.expert = ExpertActor(expert)
        self.student = student if isinstance(student, Actor) else StudentActor(student)
        self.beta = float(beta)
        self.name = f"beta={self.beta:g}"

    def act(self, obs: NDArray[Any], rngs: Sequence[np.random.Generator]) -> NDArray[np.int64]:
        use_expert = np.array([rng.random() < self.beta for rng in rngs], dtype=bool)
        actions = np.empty(obs.shape[0], dtype=np.int64)
        if use_expert.any():
            actions[use_expert] = self.expert.act(obs[use_expert], [])
        if (~use_expert).any():
            actions[~use_expert] = self.student.act(obs[~use_expert], [])
        return actions


def as_actor(obj: Any) -> Actor:
    """Turn ``obj`` into an :class:`Actor`.

    Actors are returned as they are; DecisionTrees, TreePolicies and objects with ``predict`` but
    no SB3 training API act as students; experts, SB3 models and callables act as experts.
    """
    if isinstance(obj, Actor):
        return obj
    if isinstance(obj, Expert):
        return ExpertActor(obj)
    if _tree_of(obj) is not None:
        return StudentActor(obj)
    is_model = hasattr(obj, "learn") and hasattr(obj, "policy")
    if hasattr(obj, "predict") and not is_model and not hasattr(obj, "obs_to_tensor"):
        return StudentActor(obj)
    return ExpertActor(as_expert(obj))
