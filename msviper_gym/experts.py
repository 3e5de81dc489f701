"""Experts: the policies that distillation imitates and asks for labels (DESIGN.md §1, item 3).

An :class:`Expert` answers, for a batch of observations, which action it takes (:meth:`act`) and,
where the underlying model allows it, how sure it is: normalised log-probabilities of every
action (:meth:`log_probs`, PPO and A2C) or Q-values (:meth:`q_values`, DQN). The Q-DAgger
weighting of VIPER reads those (:mod:`msviper_gym.distill.weighting`).

Experts always receive the env's *original* observations. An expert trained behind SB3's
``VecNormalize`` normalises internally with the saved statistics, so the dataset, and therefore
every split of the distilled tree, is in readable units (metres, radians) rather than z-scores.

>>> expert = as_expert(lambda obs: (obs[:, 2] > 0).astype(int))   # any batched callable
>>> expert = load_expert("ppo_indoor.zip", vec_normalize="vecnormalize.pkl")  # doctest: +SKIP

torch is imported only when an SB3 expert is built or used.
"""

from __future__ import annotations

import hashlib
import json
import pickle
import zipfile
from collections.abc import Callable
from dataclasses import dataclass
from pathlib import Path
from typing import Any

import numpy as np
from gymnasium import spaces
from numpy.typing import ArrayLike, NDArray

from msviper_gym.errors import MsviperError, did_you_mean

__all__ = [
    "ALGORITHMS",
    "CallableExpert",
    "Expert",
    "ExpertCapabilityError",
    "ExpertError",
    "ObsNormalizer",
    "SB3Expert",
    "SpaceMismatchError",
    "as_expert",
    "load_expert",
    "load_policy",
]

#: SB3 algorithms :func:`load_expert` knows, in the order it tries them.
ALGORITHMS = ("PPO", "A2C", "DQN")

# Rows per forward pass; keeps memory flat on large datasets and makes results independent of
# how many observations a caller passes at once (the same rows always meet the same batch).
_BATCH = 4096
# Log-probabilities are clipped here so that an action with probability ~0 gives a finite gap.
LOG_PROB_FLOOR = float(np.log(1e-12))


class ExpertError(MsviperError, ValueError):
    """An object cannot be used as an expert, or an expert file cannot be loaded."""


class SpaceMismatchError(MsviperError, ValueError):
    """The expert's observation or action space does not match the env's."""


class ExpertCapabilityError(MsviperError, NotImplementedError):
    """The expert cannot give what was asked (log-probabilities or Q-values)."""


# --------------------------------------------------------------------------- normalisation
@dataclass(frozen=True)
class ObsNormalizer:
    """Observation normalisation of SB3's ``VecNormalize``, detached from its env.

    ``normalize(obs) = clip((obs - mean) / sqrt(var + epsilon), -clip_obs, clip_obs)``, exactly
    :meth:`stable_baselines3.common.vec_env.VecNormalize.normalize_obs`.
    """

    mean: NDArray[np.float64]
    var: NDArray[np.float64]
    clip_obs: float
    epsilon: float

    def __call__(self, obs: NDArray[Any]) -> NDArray[np.float32]:
        out = np.clip(
            (obs - self.mean) / np.sqrt(self.var + self.epsilon), -self.clip_obs, self.clip_obs
        )
        return out.astype(np.float32)

    @classmethod
    def from_vec_normalize(cls, source: Any) -> ObsNormalizer | None:
        """Build from a ``VecNormalize`` object or the path of its saved statistics.

        Returns ``None`` when the ``VecNormalize`` does not normalise observations
        (``norm_obs=False``).
        """
        if isinstance(source, str | Path):
            path = Path(source)
            if not path.is_file():
                raise ExpertError(f"VecNormalize statistics file {str(path)!r} does not exist")
            try:
                with path.open("rb") as fh:
                    # SB3 saves VecNormalize with pickle (VecNormalize.save); this is that format.
                    source = pickle.load(fh)
            except Exception as exc:
                raise ExpertError(
                    f"cannot read VecNormalize statistics from {str(path)!r}: {exc}; expected a "
                    "file written by VecNormalize.save()"
                ) from exc
        if not all(hasattr(source, a) for a in ("obs_rms", "norm_obs", "clip_obs", "epsilon")):
            raise ExpertError(
                f"expected a VecNormalize (or the path of its saved statistics), got "
                f"{type(source).__name__}"
            )
        if not source.norm_obs:
            return None
        rms = source.obs_rms
        if isinstance(rms, dict):
            raise ExpertError(
                "VecNormalize with dict observations is not supported: decision trees need a "
                "flat (Box) observation"
            )
        return cls(
            mean=np.asarray(rms.mean, dtype=np.float64).copy(),
            var=np.asarray(rms.var, dtype=np.float64).copy(),
            clip_obs=float(source.clip_obs),
            epsilon=float(source.epsilon),
        )

    def fingerprint(self) -> str:
        """A short digest of the statistics (used to pin an expert in a run directory)."""
        h = hashlib.sha256()
        for arr in (self.mean, self.var, np.array([self.clip_obs, self.epsilon])):
            h.update(np.ascontiguousarray(arr, dtype=np.float64).tobytes())
        return h.hexdigest()[:16]


# --------------------------------------------------------------------------- the contract
class Expert:
    """The policy that distillation imitates.

    Subclasses implement :meth:`act` and, where they can, :meth:`log_probs` and
    :meth:`q_values`. All methods take a batch ``(n, *obs_shape)`` of original (not normalised)
    observations; a single observation is accepted too and treated as a batch of one.

    Attributes
    ----------
    observation_space, action_space:
        The spaces the expert was trained on, or ``None`` when unknown (plain callables).
    name:
        A readable description (``"PPO"``, ``"callable my_module.my_expert"``).
    """

    observation_space: spaces.Space[Any] | None = None
    action_space: spaces.Space[Any] | None = None
    name: str = "expert"

    def act(self, obs: ArrayLike) -> NDArray[np.int64]:
        """Return the expert's (deterministic) action for each observation, shape ``(n,)``."""
        raise NotImplementedError

    def log_probs(self, obs: ArrayLike) -> NDArray[np.float64]:
        """Return normalised log-probabilities of every action, shape ``(n, n_actions)``."""
        raise ExpertCapabilityError(
            f"{self.name} gives no action probabilities; log_probs needs a PPO/A2C expert or a "
            "callable expert built with log_probs=..."
        )

    def q_values(self, obs: ArrayLike) -> NDArray[np.float64]:
        """Return the Q-value of every action, shape ``(n, n_actions)``."""
        raise ExpertCapabilityError(
            f"{self.name} gives no Q-values; q_values needs a DQN expert or a callable expert "
            "built with q_values=..."
        )

    @property
    def has_log_probs(self) -> bool:
        """Whether :meth:`log_probs` is available."""
        return False

    @property
    def has_q_values(self) -> bool:
        """Whether :meth:`q_values` is available."""
        return False

    def fingerprint(self) -> str:
        """A string that changes when the expert changes (pinned in a run's ``config.json``)."""
        return self.name

    def __call__(self, obs: ArrayLike) -> NDArray[np.int64]:
        return self.act(obs)

    def check_spaces(
        self, observation_space: spaces.Space[Any], action_space: spaces.Space[Any]
    ) -> None:
        """Raise :class:`SpaceMismatchError` when the expert does not fit an env's spaces.

        Observation spaces must be Boxes of the same shape; action spaces Discrete with the same
        number of actions. Spaces the expert does not know are not checked.
        """
        if not isinstance(action_space, spaces.Discrete):
            raise SpaceMismatchError(
                f"the env's action space is {action_space}; distillation into a decision tree "
                "needs a Discrete action space"
            )
        if not isinstance(observation_space, spaces.Box):
            raise SpaceMismatchError(
                f"the env's observation space is {observation_space}; decision trees need a Box "
                "observation (flatten dict observations with a wrapper first)"
            )
        mine_obs, mine_act = self.observation_space, self.action_space
        if mine_obs is not None and getattr(mine_obs, "shape", None) != observation_space.shape:
            raise SpaceMismatchError(
                f"{self.name} expects observation space {mine_obs}, but the env's is "
                f"{observation_space}; was the expert trained on this env (and with the same "
                "wrappers)?"
            )
        if mine_act is not None and (
            not isinstance(mine_act, spaces.Discrete) or int(mine_act.n) != int(action_space.n)
        ):
            raise SpaceMismatchError(
                f"{self.name} expects action space {mine_act}, but the env's is {action_space}; "
                "was the expert trained with the same action set?"
            )


def _as_batch(obs: ArrayLike, observation_space: spaces.Space[Any] | None) -> NDArray[Any]:
    arr = np.asarray(obs)
    shape = getattr(observation_space, "shape", None)
    if shape is not None and arr.shape == tuple(shape):
        return arr[None]
    if shape is None and arr.ndim == 1:
        return arr[None]
    return arr


def _log_softmax(logits: NDArray[np.float64]) -> NDArray[np.float64]:
    z = logits - logits.max(axis=1, keepdims=True)
    return z - np.log(np.exp(z).sum(axis=1, keepdims=True))


# --------------------------------------------------------------------------- callables
class CallableExpert(Expert):
    """An expert given as a function ``f(obs_batch) -> actions``.

    Parameters
    ----------
    fn:
        Batched policy: ``(n, *obs_shape)`` array in, ``(n,)`` integer actions out.
    log_probs, q_values:
        Optional batched functions returning ``(n, n_actions)`` arrays; ``log_probs`` results
        are re-normalised (log-softmax), so unnormalised logits are fine.
    normalizer:
        Applied to observations before every call (see :class:`ObsNormalizer`).
    observation_space, action_space:
        Optional spaces to check against an env.
    """

    def __init__(
        self,
        fn: Callable[[NDArray[Any]], ArrayLike],
        *,
        log_probs: Callable[[NDArray[Any]], ArrayLike] | None = None,
        q_values: Callable[[NDArray[Any]], ArrayLike] | None = None,
        normalizer: ObsNormalizer | None = None,
        observation_space: spaces.Space[Any] | None = None,
        action_space: spaces.Space[Any] | None = None,
        name: str | None = None,
    ) -> None:
        self.fn = fn
        self.log_probs_fn = log_probs
        self.q_values_fn = q_values
        self.normalizer = normalizer
        self.observation_space = observation_space
        self.action_space = action_space
        qual = getattr(fn, "__qualname__", type(fn).__name__)
        self.name = name or f"callable {getattr(fn, '__module__', '?')}.{qual}"

    def _prepare(self, obs: ArrayLike) -> NDArray[Any]:
        batch = _as_batch(obs, self.observation_space)
        return self.normalizer(batch) if self.normalizer is not None else batch

    def act(self, obs: ArrayLike) -> NDArray[np.int64]:
        batch = self._prepare(obs)
        actions = np.asarray(self.fn(batch)).reshape(-1)
        if actions.shape[0] != batch.shape[0]:
            raise ExpertError(
                f"{self.name} returned {actions.shape[0]} actions for {batch.shape[0]} "
                "observations; an expert callable must be batched: f(obs[n, ...]) -> actions[n]"
            )
        return actions.astype(np.int64)

    def log_probs(self, obs: ArrayLike) -> NDArray[np.float64]:
        if self.log_probs_fn is None:
            return super().log_probs(obs)
        out = np.asarray(self.log_probs_fn(self._prepare(obs)), dtype=np.float64)
        return np.maximum(_log_softmax(out), LOG_PROB_FLOOR)

    def q_values(self, obs: ArrayLike) -> NDArray[np.float64]:
        if self.q_values_fn is None:
            return super().q_values(obs)
        return np.asarray(self.q_values_fn(self._prepare(obs)), dtype=np.float64)

    @property
    def has_log_probs(self) -> bool:
        return self.log_probs_fn is not None

    @property
    def has_q_values(self) -> bool:
        return self.q_values_fn is not None

    def fingerprint(self) -> str:
        norm = self.normalizer.fingerprint() if self.normalizer is not None else "-"
        return f"{self.name}|norm={norm}"


# --------------------------------------------------------------------------- stable-baselines3
class SB3Expert(Expert):
    """An expert backed by a stable-baselines3 policy (PPO, A2C or DQN).

    Only the policy network is kept (not the algorithm object with its buffers and env), which
    keeps the expert small and picklable for the multi-process and Ray rollout backends.

    Parameters
    ----------
    policy:
        ``model.policy`` of a PPO/A2C (an ``ActorCriticPolicy`` with a categorical
        distribution) or of a DQN (a ``DQNPolicy`` with ``q_net``).
    algo:
        Name for messages and fingerprints (``"PPO"``...).
    normalizer:
        ``VecNormalize`` statistics; observations are normalised before the network sees them.
    """

    def __init__(
        self, policy: Any, *, algo: str = "SB3", normalizer: ObsNormalizer | None = None
    ) -> None:
        self.policy = policy
        self.algo = algo
        self.normalizer = normalizer
        self.observation_space = policy.observation_space
        self.action_space = policy.action_space
        self.name = algo
        self._kind = "q" if hasattr(policy, "q_net") else "pi"
        if self._kind == "pi" and not hasattr(policy, "get_distribution"):
            raise ExpertError(
                f"unsupported SB3 policy {type(policy).__name__}: expected an ActorCriticPolicy "
                "(PPO, A2C) or a DQNPolicy"
            )
        if not isinstance(self.action_space, spaces.Discrete):
            raise ExpertError(
                f"{algo} expert has action space {self.action_space}; decision-tree distillation "
                "needs a Discrete action space"
            )

    def _scores(self, obs: ArrayLike) -> NDArray[np.float64]:
        """Logits (normalised log-probabilities) or Q-values, shape ``(n, n_actions)``."""
        import torch

        batch = _as_batch(obs, self.observation_space)
        if self.normalizer is not None:
            batch = self.normalizer(batch)
        outs = []
        self.policy.set_training_mode(False)
        with torch.no_grad():
            for start in range(0, batch.shape[0], _BATCH):
                tensor, _ = self.policy.obs_to_tensor(batch[start : start + _BATCH])
                if self._kind == "q":
                    out = self.policy.q_net(tensor)
                else:
                    dist = self.policy.get_distribution(tensor).distribution
                    if not hasattr(dist, "logits"):
                        raise ExpertError(
                            f"{self.algo} policy has a {type(dist).__name__} distribution; only "
                            "categorical (Discrete) policies can be distilled"
                        )
                    # Normalised in numpy: torch's log_softmax on small batches can stall for
                    # milliseconds in its thread pool when the CPUs are busy.
                    out = dist.logits
                outs.append(out.cpu().numpy().astype(np.float64))
        if not outs:
            return np.zeros((0, int(self.action_space.n)), dtype=np.float64)
        scores = np.concatenate(outs, axis=0)
        return scores if self._kind == "q" else _log_softmax(scores)

    def act(self, obs: ArrayLike) -> NDArray[np.int64]:
        return np.argmax(self._scores(obs), axis=1).astype(np.int64)

    def log_probs(self, obs: ArrayLike) -> NDArray[np.float64]:
        if self._kind != "pi":
            return super().log_probs(obs)
        return np.maximum(self._scores(obs), LOG_PROB_FLOOR)

    def q_values(self, obs: ArrayLike) -> NDArray[np.float64]:
        if self._kind != "q":
            return super().q_values(obs)
        return self._scores(obs)

    @property
    def has_log_probs(self) -> bool:
        return self._kind == "pi"

    @property
    def has_q_values(self) -> bool:
        return self._kind == "q"

    def fingerprint(self) -> str:
        h = hashlib.sha256()
        for key, tensor in sorted(self.policy.state_dict().items()):
            h.update(key.encode())
            h.update(tensor.detach().cpu().numpy().tobytes())
        norm = self.normalizer.fingerprint() if self.normalizer is not None else "-"
        return f"{self.algo}|params={h.hexdigest()[:16]}|norm={norm}"


# --------------------------------------------------------------------------- constructors
def _is_sb3_model(obj: Any) -> bool:
    return hasattr(obj, "policy") and hasattr(obj, "learn") and hasattr(obj, "predict")


def _is_sb3_policy(obj: Any) -> bool:
    return hasattr(obj, "obs_to_tensor") and hasattr(obj, "set_training_mode")


def as_expert(
    obj: Any,
    *,
    vec_normalize: Any = None,
    observation_space: spaces.Space[Any] | None = None,
    action_space: spaces.Space[Any] | None = None,
    log_probs: Callable[[NDArray[Any]], ArrayLike] | None = None,
    q_values: Callable[[NDArray[Any]], ArrayLike] | None = None,
    algo: str | None = None,
) -> Expert:
    """Turn ``obj`` into an :class:`Expert`.

    ``obj`` may be an :class:`Expert` (returned as is), an SB3 model (PPO, A2C, DQN), an SB3
    policy (``model.policy``), the path of an SB3 ``.zip`` (see :func:`load_expert`), or a
    batched callable ``f(obs_batch) -> actions``.

    ``vec_normalize`` is a ``VecNormalize`` (or the path of its saved statistics) the expert was
    trained behind; the expert then takes original observations and normalises them itself.
    ``observation_space``/``action_space``/``log_probs``/``q_values`` describe a callable.
    """
    if isinstance(obj, Expert):
        if vec_normalize is not None:
            raise ExpertError(
                "vec_normalize= cannot be added to an existing Expert; build it from the model"
            )
        return obj
    normalizer = (
        ObsNormalizer.from_vec_normalize(vec_normalize) if vec_normalize is not None else None
    )
    if isinstance(obj, str | Path):
        return load_expert(obj, algo=algo, vec_normalize=vec_normalize)
    if _is_sb3_model(obj):
        return SB3Expert(obj.policy, algo=algo or type(obj).__name__, normalizer=normalizer)
    if _is_sb3_policy(obj):
        return SB3Expert(obj, algo=algo or type(obj).__name__, normalizer=normalizer)
    if callable(obj):
        return CallableExpert(
            obj,
            log_probs=log_probs,
            q_values=q_values,
            normalizer=normalizer,
            observation_space=observation_space,
            action_space=action_space,
        )
    raise ExpertError(
        f"cannot use a {type(obj).__name__} as an expert; expected an SB3 model (PPO, A2C, DQN), "
        "the path of its .zip, or a callable f(obs_batch) -> actions"
    )


def detect_algorithm(path: str | Path) -> str | None:
    """Guess the SB3 algorithm of a saved ``.zip`` from its ``data`` entry (``None`` if unsure).

    DQN is recognised by its policy module (``stable_baselines3.dqn``); PPO and A2C share
    ``ActorCriticPolicy`` and are told apart by PPO-only hyper-parameters (``clip_range``).
    """
    try:
        with zipfile.ZipFile(path) as archive:
            data = json.loads(archive.read("data"))
    except (KeyError, zipfile.BadZipFile, json.JSONDecodeError, OSError) as exc:
        raise ExpertError(
            f"{str(path)!r} is not a stable-baselines3 model file ({exc}); expected a .zip written "
            "by model.save()"
        ) from exc
    policy_class = data.get("policy_class", {})
    module = policy_class.get("__module__", "") if isinstance(policy_class, dict) else ""
    if ".dqn" in module:
        return "DQN"
    if "clip_range" in data or "n_epochs" in data:
        return "PPO"
    if "policies" in module and "gae_lambda" in data:
        return "A2C"
    return None


def load_expert(
    path: str | Path, algo: str | None = None, *, vec_normalize: Any = None, device: str = "cpu"
) -> Expert:
    """Load an SB3 model ``.zip`` as an :class:`Expert`.

    ``algo`` (``"PPO"``, ``"A2C"``, ``"DQN"``, any case) is detected from the file when omitted;
    when detection is unsure each algorithm is tried in turn. ``vec_normalize`` is a
    ``VecNormalize`` or the path of its saved statistics.
    """
    path = Path(path)
    if not path.is_file():
        raise ExpertError(f"expert file {str(path)!r} does not exist; expected an SB3 model .zip")
    if algo is not None:
        upper = algo.upper()
        if upper not in ALGORITHMS:
            raise ExpertError(
                f"unknown algorithm {algo!r}; expected one of {list(ALGORITHMS)}."
                + did_you_mean(upper, ALGORITHMS)
            )
        candidates: tuple[str, ...] = (upper,)
    else:
        detected = detect_algorithm(path)
        candidates = (detected,) if detected else ALGORITHMS
    import stable_baselines3

    errors = []
    for name in candidates:
        cls = getattr(stable_baselines3, name)
        try:
            model = cls.load(str(path), device=device)
        except Exception as exc:  # try the next algorithm, report all failures at the end
            errors.append(f"{name}: {exc}")
            continue
        return as_expert(model, vec_normalize=vec_normalize, algo=name)
    raise ExpertError(
        f"cannot load {str(path)!r} as any of {list(candidates)}: " + "; ".join(errors)
    )


def load_policy(path: str | Path, *, vec_normalize: Any = None) -> Any:
    """Load a policy file: a tree ``.json`` (a :class:`~msviper_gym.tree.DecisionTree`, which
    acts as a student) or an SB3 ``.zip`` (an :class:`Expert`)."""
    p = Path(path)
    if not p.is_file():
        raise ExpertError(f"no such policy file: {str(p)!r}; expected a tree .json or an SB3 .zip")
    if zipfile.is_zipfile(p):
        return load_expert(p, vec_normalize=vec_normalize)
    if vec_normalize is not None:
        raise ExpertError("vec_normalize applies to SB3 .zip policies, not to trees")
    from msviper_gym.tree import DecisionTree

    return DecisionTree.load(p)
