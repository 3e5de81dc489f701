"""Experts: the policies that distillation imitates and asks for labels.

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

Trust boundary
--------------
An SB3 ``.zip`` stores some entries of its ``data`` as pickled Python objects, and SB3's
``VecNormalize.save`` writes a pickle: unpickling a file can run any code its author put in it.
By default nothing from a file is unpickled. An expert is rebuilt from the zip's plain JSON
entries (the policy's keyword arguments, the readable description of its spaces, or the env's
spaces when given), a known SB3 policy class (``ActorCriticPolicy`` for PPO/A2C, ``DQNPolicy``
for DQN) and the weights, which torch reads in its weights-only mode. VecNormalize statistics
are read by an unpickler that builds only arrays and plain records of the known SB3 classes
and refuses every other global. A file that needs more (a custom policy class, pickled
``policy_kwargs``) is refused with an error naming ``trust=True`` (``--trust-pickle`` on the
command line); pass it only for files you made or trust as you would trust code.
"""

from __future__ import annotations

import hashlib
import io
import json
import pickle
import re
import zipfile
from collections.abc import Callable
from dataclasses import dataclass
from pathlib import Path
from types import SimpleNamespace
from typing import Any

import numpy as np
from gymnasium import spaces
from numpy.typing import ArrayLike, NDArray

from msviper_gym.errors import (
    MsviperError,
    SpaceMismatchError,
    short_repr,
    unknown_name_message,
)

__all__ = [
    "ALGORITHMS",
    "CallableExpert",
    "Expert",
    "ExpertCapabilityError",
    "ExpertError",
    "ObsNormalizer",
    "PickleTrustError",
    "SB3Expert",
    "SpaceMismatchError",
    "as_expert",
    "load_expert",
    "load_policy",
    "space_summary",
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


class ExpertCapabilityError(MsviperError, NotImplementedError):
    """The expert cannot give what was asked (log-probabilities or Q-values)."""


class PickleTrustError(ExpertError):
    """A file could be loaded only by unpickling it, which the caller has not allowed."""


_TRUST_HINT = (
    "unpickling runs code stored in the file; pass trust=True (on the command line "
    "--trust-pickle) only for a file you trust as you would trust code"
)


# --------------------------------------------------------------------------- safe unpickling
class _Record:
    """What the safe VecNormalize reader builds instead of an SB3 or Gymnasium object: the
    constructor arguments and the pickled state, nothing else (no class code runs)."""

    def __init__(self, *args: Any, **kwargs: Any) -> None:
        self.args = args
        self.state: Any = kwargs or None

    def __setstate__(self, state: Any) -> None:
        self.state = state


# Globals a file written by VecNormalize.save() refers to. numpy's array rebuilders are the real
# ones (they build arrays from bytes, as torch's weights-only unpickler allows); every SB3 and
# Gymnasium class becomes a _Record.
_NUMPY_GLOBALS = {
    ("numpy", "ndarray"),
    ("numpy", "dtype"),
    ("numpy.core.multiarray", "_reconstruct"),
    ("numpy._core.multiarray", "_reconstruct"),
    ("numpy.core.multiarray", "scalar"),
    ("numpy._core.multiarray", "scalar"),
}
_RECORD_MODULES = (
    "stable_baselines3.common.vec_env.vec_normalize",
    "stable_baselines3.common.running_mean_std",
)
_RECORD_PACKAGES = ("gymnasium.spaces.", "numpy.random.")  # the spaces and their generators


class _SafeUnpickler(pickle.Unpickler):
    def find_class(self, module: str, name: str) -> Any:
        if (module, name) in _NUMPY_GLOBALS:
            return super().find_class(module, name)
        if module in _RECORD_MODULES or module.startswith(_RECORD_PACKAGES):
            return _Record
        raise PickleTrustError(
            f"the file refers to {module}.{name}, which a VecNormalize statistics file does not "
            f"contain; refusing to unpickle it: {_TRUST_HINT}"
        )


def _safe_vec_normalize(raw: bytes) -> Any:
    """Read a ``VecNormalize.save()`` pickle without running code: a namespace with
    ``obs_rms``, ``norm_obs``, ``clip_obs``, ``epsilon``."""
    obj = _SafeUnpickler(io.BytesIO(raw)).load()
    state = obj.state if isinstance(obj, _Record) else None
    if not isinstance(state, dict):
        raise ExpertError(f"expected a pickled VecNormalize, found {type(obj).__name__}")
    rms = state.get("obs_rms")
    if isinstance(rms, _Record) and isinstance(rms.state, dict):
        rms = SimpleNamespace(**rms.state)
    elif isinstance(rms, dict):  # dict observations: refused by the caller
        pass
    else:
        raise ExpertError("the VecNormalize has no observation statistics (obs_rms)")
    return SimpleNamespace(
        obs_rms=rms,
        norm_obs=state.get("norm_obs", True),
        clip_obs=state.get("clip_obs", 10.0),
        epsilon=state.get("epsilon", 1e-8),
    )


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
    def from_vec_normalize(cls, source: Any, *, trust: bool = False) -> ObsNormalizer | None:
        """Build from a ``VecNormalize`` object or the path of its saved statistics.

        A file (SB3's ``VecNormalize.save`` writes a pickle) is read without running code: only
        arrays and the known SB3/Gymnasium classes are rebuilt, as plain records. ``trust=True``
        unpickles it as SB3 does, which runs whatever code the file holds.

        Returns ``None`` when the ``VecNormalize`` does not normalise observations
        (``norm_obs=False``).
        """
        if isinstance(source, str | Path):
            path = Path(source)
            if not path.is_file():
                raise ExpertError(f"VecNormalize statistics file {str(path)!r} does not exist")
            try:
                raw = path.read_bytes()
                # SB3 saves VecNormalize with pickle (VecNormalize.save); this is that format.
                source = pickle.loads(raw) if trust else _safe_vec_normalize(raw)
            except PickleTrustError as exc:
                raise PickleTrustError(f"{str(path)!r}: {exc}") from None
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
                f"the env's action space is {space_summary(action_space)}; distillation into a "
                "decision tree needs a Discrete action space"
            )
        if not isinstance(observation_space, spaces.Box):
            raise SpaceMismatchError(
                f"the env's observation space is {space_summary(observation_space)}; decision "
                "trees need a Box observation (flatten dict observations with a wrapper first)"
            )
        mine_obs, mine_act = self.observation_space, self.action_space
        if mine_obs is not None and getattr(mine_obs, "shape", None) != observation_space.shape:
            raise SpaceMismatchError(
                f"{self.name} expects observations {space_summary(mine_obs)}, but the env's are "
                f"{space_summary(observation_space)}; was the expert trained on this env (and "
                "with the same wrappers)?"
            )
        if mine_act is not None and (
            not isinstance(mine_act, spaces.Discrete) or int(mine_act.n) != int(action_space.n)
        ):
            raise SpaceMismatchError(
                f"{self.name} expects actions {space_summary(mine_act)}, but the env's are "
                f"{space_summary(action_space)}; was the expert trained with the same action set?"
            )


def space_summary(space: Any) -> str:
    """A space in a few words for error messages: its kind, shape and dtype, not its bounds
    (a Box's bounds printed in full run to thousands of characters)."""
    if isinstance(space, spaces.Discrete):
        start = f", start={int(space.start)}" if int(space.start) != 0 else ""
        return f"Discrete({int(space.n)}{start})"
    if isinstance(space, spaces.Box):
        return f"Box(shape={space.shape}, dtype={space.dtype})"
    if isinstance(space, spaces.Space):
        shape = getattr(space, "shape", None)
        return f"{type(space).__name__}" + (f"(shape={shape})" if shape else "")
    return short_repr(space, 80)


def _as_batch(obs: ArrayLike, observation_space: spaces.Space[Any] | None) -> NDArray[Any]:
    if isinstance(observation_space, spaces.Dict) and isinstance(obs, dict):
        # a Dict observation: a batch per key (one observation becomes a batch of one)
        return {  # type: ignore[return-value]
            key: _as_batch(obs[key], sub) for key, sub in observation_space.spaces.items()
        }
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
                f"{algo} expert has action space {space_summary(self.action_space)}; "
                "decision-tree distillation needs a Discrete action space"
            )

    def _scores(self, obs: ArrayLike) -> NDArray[np.float64]:
        """Logits (normalised log-probabilities) or Q-values, shape ``(n, n_actions)``."""
        import torch

        batch = _as_batch(obs, self.observation_space)
        if self.normalizer is not None:
            batch = self.normalizer(batch)
        if isinstance(batch, dict):  # a Dict observation (a MultiInputPolicy): rows per key
            n_rows = int(np.asarray(next(iter(batch.values()))).shape[0]) if batch else 0

            def rows(a: int, b: int) -> Any:
                return {key: np.asarray(value)[a:b] for key, value in batch.items()}
        else:
            n_rows = int(batch.shape[0])

            def rows(a: int, b: int) -> Any:
                return batch[a:b]

        outs = []
        self.policy.set_training_mode(False)
        with torch.no_grad():
            for start in range(0, n_rows, _BATCH):
                tensor, _ = self.policy.obs_to_tensor(rows(start, start + _BATCH))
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
    trust: bool = False,
) -> Expert:
    """Turn ``obj`` into an :class:`Expert`.

    ``obj`` may be an :class:`Expert` (returned as is), an SB3 model (PPO, A2C, DQN), an SB3
    policy (``model.policy``), the path of an SB3 ``.zip`` (see :func:`load_expert`), or a
    batched callable ``f(obs_batch) -> actions``.

    ``vec_normalize`` is a ``VecNormalize`` (or the path of its saved statistics) the expert was
    trained behind; the expert then takes original observations and normalises them itself.
    ``observation_space``/``action_space``/``log_probs``/``q_values`` describe a callable.
    ``trust=True`` allows unpickling the files (see the module's trust boundary).
    """
    if isinstance(obj, Expert):
        if vec_normalize is not None:
            raise ExpertError(
                "vec_normalize= cannot be added to an existing Expert; build it from the model"
            )
        return obj
    if isinstance(obj, str | Path):
        return load_expert(
            obj, algo=algo, vec_normalize=vec_normalize, trust=trust,
            observation_space=observation_space, action_space=action_space,
        )
    normalizer = (
        ObsNormalizer.from_vec_normalize(vec_normalize, trust=trust)
        if vec_normalize is not None
        else None
    )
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


def _read_data(path: str | Path) -> dict[str, Any]:
    """The JSON ``data`` entry of an SB3 ``.zip``, as plain JSON (nothing deserialised)."""
    try:
        with zipfile.ZipFile(path) as archive:
            raw = archive.read("data")
    except zipfile.BadZipFile as exc:
        raise ExpertError(
            f"{str(path)!r} is a corrupt zip file ({exc}); expected a .zip written by "
            "model.save()"
        ) from None
    except KeyError:
        raise ExpertError(
            f"{str(path)!r} is a zip file without a 'data' entry, so not a stable-baselines3 "
            "model; expected a .zip written by model.save()"
        ) from None
    except (OSError, RuntimeError, ValueError) as exc:  # unreadable, encrypted, bad compression
        raise ExpertError(f"cannot read {str(path)!r} as a zip file: {exc}") from None
    try:
        data = json.loads(raw)
    except (UnicodeDecodeError, json.JSONDecodeError) as exc:
        raise ExpertError(
            f"{str(path)!r}: the 'data' entry is not JSON ({type(exc).__name__}), so this is not "
            "a stable-baselines3 model; expected a .zip written by model.save()"
        ) from None
    if not isinstance(data, dict):
        raise ExpertError(f"{str(path)!r}: the 'data' entry is not a JSON object")
    return data


def _first_line(exc: BaseException) -> str:
    text = str(exc).strip()
    line = text.splitlines()[0] if text else type(exc).__name__
    return line if len(line) <= 300 else f"{line[:300]}... ({len(line)} chars)"


def _is_serialized(item: Any) -> bool:
    return isinstance(item, dict) and ":serialized:" in item


# The policy classes the safe loader builds, by algorithm: (module, class) as SB3 records them.
_SAFE_POLICIES = {
    "PPO": ("stable_baselines3.common.policies", "ActorCriticPolicy"),
    "A2C": ("stable_baselines3.common.policies", "ActorCriticPolicy"),
    "DQN": ("stable_baselines3.dqn.policies", "DQNPolicy"),
}
# ... and for a Dict observation ("MultiInputPolicy"), which SB3 records under these classes.
_SAFE_MULTI_INPUT = {
    "PPO": ("stable_baselines3.common.policies", "MultiInputActorCriticPolicy"),
    "A2C": ("stable_baselines3.common.policies", "MultiInputActorCriticPolicy"),
    "DQN": ("stable_baselines3.dqn.policies", "MultiInputPolicy"),
}


def _refuse(path: Path, what: str) -> PickleTrustError:
    return PickleTrustError(f"cannot load {str(path)!r} without unpickling: {what}; {_TRUST_HINT}")


# Classes a policy_kwargs entry may name (SB3 pickles the whole dict when one is a class, and
# records each entry's ``str``): torch's activations and optimizers, SB3's feature extractors.
_KWARG_CLASS_MODULES = (
    "torch.nn.modules.activation",
    "torch.optim.",
    "stable_baselines3.common.torch_layers",
)
_CLASS_REPR = re.compile(r"<class '([\w.]+)\.(\w+)'>")


def _known_class(text: str) -> type | None:
    import importlib

    match = _CLASS_REPR.fullmatch(text)
    if match is None:
        return None
    module, name = match.groups()
    if not any(module == m or module.startswith(m) for m in _KWARG_CLASS_MODULES):
        return None
    try:
        obj = getattr(importlib.import_module(module), name)
    except (ImportError, AttributeError):
        return None
    return obj if isinstance(obj, type) else None


def _readable_kwargs(path: Path, item: Any) -> dict[str, Any]:
    """``policy_kwargs`` from ``data`` without unpickling: plain JSON, or a pickled dict whose
    entries are JSON values or known torch/SB3 classes (rebuilt from their recorded names)."""
    if item is None:
        return {}
    if not _is_serialized(item):
        if not isinstance(item, dict):
            raise _refuse(path, f"its policy_kwargs are {short_repr(item)}, not a dict")
        return item
    if item.get(":type:") != "<class 'dict'>":
        raise _refuse(path, f"its policy_kwargs are a pickled {item.get(':type:')}")
    kwargs: dict[str, Any] = {}
    for key, value in item.items():
        if key.startswith(":"):
            continue
        if isinstance(value, str) and value.startswith("<"):
            cls = _known_class(value)
            if cls is None:
                raise _refuse(
                    path, f"its policy_kwargs[{key!r}] is {short_repr(value)}, not a torch "
                    "activation or optimizer or an SB3 feature extractor"
                )
            value = cls
        kwargs[key] = value
    return kwargs


def _recorded_class(item: Any) -> tuple[str, str]:
    """(module, class name) of a class SB3 recorded in ``data`` (from its readable fields)."""
    if not isinstance(item, dict):
        return "?", "?"
    module = str(item.get("__module__", "?"))
    match = re.match(r"<function ([\w.<>]+)\.__init__ ", str(item.get("__init__", "")))
    return module, match.group(1).rsplit(".", 1)[-1] if match else "?"


def _parse_bounds(text: Any, shape: tuple[int, ...]) -> NDArray[np.float64] | None:
    """Box bounds from their printed form in ``data`` (``None`` when elided or unreadable)."""
    if not isinstance(text, str) or "..." in text:
        return None
    try:
        values = np.array(text.replace("[", " ").replace("]", " ").split(), dtype=np.float64)
    except ValueError:
        return None
    return values.reshape(shape) if values.size == int(np.prod(shape)) else None


def _wide_box(shape: tuple[int, ...], dtype: np.dtype[Any]) -> spaces.Box:
    """A Box of ``shape`` with the widest bounds ``dtype`` allows (bounds that were elided)."""
    if np.issubdtype(dtype, np.floating):
        return spaces.Box(-np.inf, np.inf, shape=shape, dtype=dtype)
    info = np.iinfo(dtype)
    return spaces.Box(info.min, info.max, shape=shape, dtype=dtype)


# One entry of a Dict space as SB3 records it (``str`` of the space's dict of subspaces):
# ``'key': Discrete(3)``, ``'key': Box(<low>, <high>, (2,), float32)``, ``MultiBinary(4)``,
# ``MultiDiscrete([3 3])``. Bounds are not needed to rebuild the network: they are dropped.
_DICT_ENTRY = re.compile(
    r"'(?P<key>[^']+)': (?:Discrete\((?P<n>\d+)(?:, start=(?P<start>-?\d+))?\)"
    r"|Box\([^()]*\((?P<shape>[\d, ]*)\), (?P<dtype>\w+)\)"
    r"|MultiBinary\((?P<mb>\d+)\)|MultiDiscrete\(\[(?P<md>[\d ]+)\]\))"
)


def _recorded_dict(path: Path, obs: dict[str, Any]) -> spaces.Dict:
    """A Dict observation space from its readable description in ``data``: the keys in the
    recorded order, each a Discrete, Box (widest bounds of its dtype), MultiBinary or
    MultiDiscrete; anything else (a nested Dict, a Tuple) is refused."""
    text = str(obs.get("spaces", ""))
    entries = list(_DICT_ENTRY.finditer(text))
    rebuilt = "{" + ", ".join(m.group(0) for m in entries) + "}"
    if not entries or rebuilt != text:
        raise _refuse(
            path, f"its Dict observation space {short_repr(text)} is not described readably (a "
            "Dict of Box, Discrete, MultiBinary, MultiDiscrete); pass the env's observation_space"
        )
    parts: list[tuple[str, spaces.Space[Any]]] = []
    for m in entries:
        if m.group("n") is not None:
            start = int(m.group("start") or 0)
            sub: spaces.Space[Any] = spaces.Discrete(int(m.group("n")), start=start)
        elif m.group("dtype") is not None:
            shape = tuple(int(v) for v in m.group("shape").replace(",", " ").split())
            sub = _wide_box(shape, np.dtype(m.group("dtype")))
        elif m.group("mb") is not None:
            sub = spaces.MultiBinary(int(m.group("mb")))
        else:
            sub = spaces.MultiDiscrete([int(v) for v in m.group("md").split()])
        parts.append((m.group("key"), sub))
    return spaces.Dict(parts)


def _recorded_spaces(
    path: Path, data: dict[str, Any]
) -> tuple[spaces.Space[Any], spaces.Discrete]:
    """The observation and action spaces described (readably) in ``data``."""
    obs, act = data.get("observation_space"), data.get("action_space")
    if isinstance(obs, dict) and "spaces.dict.Dict" in str(obs.get(":type:", "")):
        if not isinstance(act, dict) or "Discrete" not in str(act.get(":type:", "")):
            raise _refuse(path, f"its action space is {short_repr(act)}, not Discrete")
        try:
            n, start = int(act["n"]), int(act.get("start", 0))
        except (KeyError, TypeError, ValueError) as exc:
            raise _refuse(path, f"its spaces are not described readably ({exc})") from None
        return _recorded_dict(path, obs), spaces.Discrete(n, start=start)
    if not isinstance(obs, dict) or "Box" not in str(obs.get(":type:", "")):
        raise _refuse(path, f"its observation space is {short_repr(obs)}, not a Box")
    if not isinstance(act, dict) or "Discrete" not in str(act.get(":type:", "")):
        raise _refuse(path, f"its action space is {short_repr(act)}, not Discrete")
    try:
        shape = tuple(int(v) for v in obs["_shape"])
        dtype = np.dtype(str(obs.get("dtype", "float32")))
        n, start = int(act["n"]), int(act.get("start", 0))
    except (KeyError, TypeError, ValueError) as exc:
        raise _refuse(path, f"its spaces are not described readably ({exc})") from None
    low, high = _parse_bounds(obs.get("low"), shape), _parse_bounds(obs.get("high"), shape)
    if low is None or high is None:  # the bounds were elided: the widest the dtype allows
        return _wide_box(shape, dtype), spaces.Discrete(n, start=start)
    box = spaces.Box(low=low.astype(dtype), high=high.astype(dtype), shape=shape, dtype=dtype)
    return box, spaces.Discrete(n, start=start)


def _safe_load_policy(
    path: Path,
    algo: str,
    data: dict[str, Any],
    device: str,
    observation_space: spaces.Space[Any] | None,
    action_space: spaces.Space[Any] | None,
) -> Any:
    """Rebuild the SB3 policy of ``path`` from plain JSON, the spaces and the weights only."""
    import torch
    from stable_baselines3.common.save_util import load_from_zip_file

    module, cls_name = _SAFE_POLICIES[algo]
    recorded = _recorded_class(data.get("policy_class"))
    multi_input = recorded == _SAFE_MULTI_INPUT[algo]
    if recorded != (module, cls_name) and not multi_input:
        found = ".".join(recorded)
        raise _refuse(
            path, f"its policy class is {found}, not SB3's {cls_name} (or "
            f"{_SAFE_MULTI_INPUT[algo][1]}) for {algo}"
        )
    kwargs = _readable_kwargs(path, data.get("policy_kwargs", {}))
    obs_space, act_space = _recorded_spaces(path, data)
    if observation_space is not None:
        if getattr(observation_space, "shape", None) != obs_space.shape:
            raise SpaceMismatchError(
                f"{str(path)!r} expects observations of shape {obs_space.shape}, the env gives "
                f"{getattr(observation_space, 'shape', None)}"
            )
        obs_space = observation_space  # type: ignore[assignment]
    if action_space is not None:
        if not isinstance(action_space, spaces.Discrete) or int(action_space.n) != act_space.n:
            raise SpaceMismatchError(
                f"{str(path)!r} has {act_space.n} actions, the env's action space is "
                f"{space_summary(action_space)}"
            )
        act_space = action_space
    # Every pickled entry is replaced by None before SB3 reads the file: none is deserialised.
    blocked = {key: None for key, item in data.items() if _is_serialized(item)}
    try:
        _, params, _ = load_from_zip_file(path, custom_objects=blocked, device=device)
    except Exception as exc:  # torch's weights-only refusal, a broken .pth
        raise ExpertError(
            f"cannot read the weights of {str(path)!r} safely: {_first_line(exc)}"
            + (f"; {_TRUST_HINT}" if "weights_only" in str(exc) else "")
        ) from None
    if "policy" not in params:
        raise ExpertError(f"{str(path)!r} has no policy weights (policy.pth)")
    if algo == "DQN" and multi_input:
        from stable_baselines3.dqn.policies import MultiInputPolicy as policy_cls
    elif algo == "DQN":
        from stable_baselines3.dqn.policies import DQNPolicy as policy_cls
    elif multi_input:
        from stable_baselines3.common.policies import MultiInputActorCriticPolicy as policy_cls
    else:
        from stable_baselines3.common.policies import ActorCriticPolicy as policy_cls
    if algo != "DQN":
        kwargs = {"use_sde": bool(data.get("use_sde", False)), **kwargs}
    try:
        policy = policy_cls(obs_space, act_space, lambda _: 0.0, **kwargs)
        policy.load_state_dict(params["policy"])
    except Exception as exc:
        raise ExpertError(
            f"cannot rebuild the {algo} policy of {str(path)!r} from its policy_kwargs "
            f"{short_repr(kwargs)} and weights: {_first_line(exc)}"
        ) from None
    policy.to(torch.device(device))
    policy.set_training_mode(False)
    return policy


def detect_algorithm(path: str | Path) -> str | None:
    """Guess the SB3 algorithm of a saved ``.zip`` from its ``data`` entry (``None`` if unsure).

    DQN is recognised by its policy module (``stable_baselines3.dqn``); PPO and A2C share
    ``ActorCriticPolicy`` and are told apart by PPO-only hyper-parameters (``clip_range``).
    """
    data = _read_data(path)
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
    path: str | Path,
    algo: str | None = None,
    *,
    vec_normalize: Any = None,
    device: str = "cpu",
    trust: bool = False,
    observation_space: spaces.Space[Any] | None = None,
    action_space: spaces.Space[Any] | None = None,
) -> Expert:
    """Load an SB3 model ``.zip`` as an :class:`Expert`, without unpickling anything.

    ``algo`` (``"PPO"``, ``"A2C"``, ``"DQN"``, any case) is detected from the file when omitted;
    when detection is unsure each algorithm is tried in turn. ``vec_normalize`` is a
    ``VecNormalize`` or the path of its saved statistics.

    By default the policy is rebuilt from the zip's JSON entries, SB3's own policy class and the
    weights (read by torch in weights-only mode); ``observation_space``/``action_space`` (the
    env's) are used instead of the spaces the file describes. A file that cannot be loaded that
    way (a custom policy class, pickled ``policy_kwargs``) raises :class:`PickleTrustError`;
    ``trust=True`` loads it with SB3's ``load``, which unpickles it and so runs any code it holds.
    """
    path = Path(path)
    if not path.is_file():
        raise ExpertError(f"expert file {str(path)!r} does not exist; expected an SB3 model .zip")
    if algo is not None:
        upper = algo.upper()
        if upper not in ALGORITHMS:
            raise ExpertError(unknown_name_message("algorithm", algo, ALGORITHMS))
        candidates: tuple[str, ...] = (upper,)
    else:
        detected = detect_algorithm(path)
        candidates = (detected,) if detected else ALGORITHMS
    normalizer = (
        ObsNormalizer.from_vec_normalize(vec_normalize, trust=trust)
        if vec_normalize is not None
        else None
    )
    if not trust:
        data = _read_data(path)
        if len(candidates) > 1:  # not recognised: the policy class decides, when it is SB3's
            recorded = _recorded_class(data.get("policy_class"))
            candidates = tuple(
                a for a in candidates if recorded in (_SAFE_POLICIES[a], _SAFE_MULTI_INPUT[a])
            )[:1]
            if not candidates:
                raise _refuse(
                    path, f"its policy class {'.'.join(recorded)} is not one of SB3's PPO, A2C "
                    "or DQN policies"
                )
        policy = _safe_load_policy(
            path, candidates[0], data, device, observation_space, action_space
        )
        return SB3Expert(policy, algo=candidates[0], normalizer=normalizer)
    import stable_baselines3

    errors = []
    for name in candidates:
        cls = getattr(stable_baselines3, name)
        try:
            model = cls.load(str(path), device=device)
        except Exception as exc:  # try the next algorithm, report all failures at the end
            errors.append(f"{name}: {exc}")
            continue
        return SB3Expert(model.policy, algo=name, normalizer=normalizer)
    raise ExpertError(
        f"cannot load {str(path)!r} as any of {list(candidates)}: " + "; ".join(errors)
    )


def _looks_like_zip(path: Path) -> bool:
    """A zip by name or by its first bytes (a truncated zip is still one, only corrupt)."""
    if path.suffix.lower() == ".zip" or zipfile.is_zipfile(path):
        return True
    with path.open("rb") as fh:
        return fh.read(2) == b"PK"


def load_policy(
    path: str | Path,
    *,
    vec_normalize: Any = None,
    trust: bool = False,
    observation_space: spaces.Space[Any] | None = None,
    action_space: spaces.Space[Any] | None = None,
) -> Any:
    """Load a policy file: a tree ``.json`` (a :class:`~msviper_gym.tree.DecisionTree`, which
    acts as a student) or an SB3 ``.zip`` (an :class:`Expert`, loaded as :func:`load_expert`
    does: nothing unpickled unless ``trust=True``)."""
    p = Path(path)
    if not p.is_file():
        raise ExpertError(f"no such policy file: {str(p)!r}; expected a tree .json or an SB3 .zip")
    if _looks_like_zip(p):
        return load_expert(
            p, vec_normalize=vec_normalize, trust=trust,
            observation_space=observation_space, action_space=action_space,
        )
    if vec_normalize is not None:
        raise ExpertError("vec_normalize applies to SB3 .zip policies, not to trees")
    from msviper_gym.tree import DecisionTree

    return DecisionTree.load(p)
