"""Run whole episodes and record them: the innermost loop every backend shares.

Episode ``k`` of a collection is always reset with ``seed = base_seed + k`` and its actor
randomness comes from a generator seeded by that same number, so an episode's record depends on
its seed only, not on which process ran it or on how many episodes ran beside it. This is what
makes the ``inprocess``, ``process`` and ``ray`` backends give identical datasets.

Two runners exist: :func:`run_sequential` steps one env episode after episode (the reference),
:func:`run_vectorized` steps a vector env in waves of ``num_envs`` episodes for batched envs
and batched expert inference. Steps a vector env takes after an episode ended (its autoreset)
are ignored, so both runners record the same episodes when the vector env seeds sub-env ``i``
with ``seed + i`` (Gymnasium's convention for ``reset(seed=int)``).
"""

from __future__ import annotations

import itertools
from collections.abc import Sequence
from dataclasses import dataclass, field
from typing import Any

import numpy as np
from numpy.typing import NDArray

from msviper_gym.rollouts.actors import Actor
from msviper_gym.rollouts.envs import env_attr

__all__ = [
    "Episode",
    "StepRecording",
    "actor_rng",
    "run_sequential",
    "run_vectorized",
    "world_snapshot",
]

# Stream key mixed into the seed of an episode's actor generator (kept apart from env seeding).
_ACTOR_STREAM = 0x5EED_AC7


def actor_rng(seed: int) -> np.random.Generator:
    """The generator an actor draws from during the episode reset with ``seed``."""
    return np.random.default_rng([int(seed), _ACTOR_STREAM])


@dataclass
class Episode:
    """One recorded episode.

    ``obs[t]`` is the observation the actor saw at step ``t`` and ``actions[t]`` what it did;
    ``rewards[t]`` came back. ``terminated``/``truncated`` are the env's flags at the last step;
    an episode cut at ``max_steps`` by the runner has both ``False`` and ``cut=True``.
    ``success``/``collision``/``timeout`` come from the env's ``info`` (``is_success``,
    ``collision``, ``timeout``) and are ``None`` when the env never reported them.
    """

    index: int
    seed: int
    obs: NDArray[Any] | None
    actions: NDArray[np.int64]
    rewards: NDArray[np.float64]
    terminated: bool
    truncated: bool
    cut: bool
    success: bool | None
    collision: bool | None
    timeout: bool | None
    omega: NDArray[np.float64] | None = None
    dt: float | None = None
    extra: dict[str, Any] = field(default_factory=dict)

    @property
    def length(self) -> int:
        """Number of steps."""
        return int(self.actions.shape[0])

    @property
    def total_reward(self) -> float:
        """Undiscounted return."""
        return float(self.rewards.sum())

    @property
    def timed_out(self) -> bool:
        """The env's ``timeout`` flag if it gives one, else truncation or a cut at ``max_steps``."""
        if self.timeout is not None:
            return bool(self.timeout)
        return bool(self.truncated or self.cut)


@dataclass(frozen=True)
class StepRecording:
    """What a runner keeps of each step besides actions, rewards and flags.

    ``velocity``: the env's ``info["executed_velocity"]`` per step, as ``extra["velocity"]``
    (an ``(n, k)`` array, kept only when every step reported it). ``info_keys``: these ``info``
    entries per step, as ``extra["info"][key]`` (a list, ``None`` where a step lacked it).
    ``snapshot``: a picklable callable ``snapshot(env) -> Any`` called after the reset and
    after every step, as ``extra["snapshots"]`` (``n + 1`` entries); it needs the env itself,
    so episodes that take snapshots run one env at a time (never in a vector env).
    """

    velocity: bool = False
    info_keys: tuple[str, ...] = ()
    snapshot: Any = None

    @property
    def any(self) -> bool:
        """Whether anything beyond the defaults is recorded."""
        return self.velocity or bool(self.info_keys) or self.snapshot is not None


_NOTHING = StepRecording()


class _Recorder:
    """Accumulates one episode's steps."""

    def __init__(
        self, index: int, seed: int, record_obs: bool, extra: StepRecording = _NOTHING
    ) -> None:
        self.index, self.seed, self.record_obs = index, seed, record_obs
        self.extra = extra
        self.velocity: list[NDArray[np.float64]] = []
        self.info: dict[str, list[Any]] = {k: [] for k in extra.info_keys}
        self.snapshots: list[Any] = []
        self.obs: list[NDArray[Any]] = []
        self.actions: list[int] = []
        self.rewards: list[float] = []
        self.omega: list[float] = []
        self.success: bool | None = None
        self.collision: bool | None = None
        self.timeout: bool | None = None
        self.terminated = self.truncated = False
        self.rng = actor_rng(seed)

    def step(self, obs: NDArray[Any], action: int, reward: float, info_get: Any) -> None:
        if self.record_obs:
            self.obs.append(np.array(obs, copy=True))
        self.actions.append(int(action))
        self.rewards.append(float(reward))
        vel = info_get("executed_velocity")
        if vel is not None:
            self.omega.append(float(np.asarray(vel).reshape(-1)[-1]))
            if self.extra.velocity:
                self.velocity.append(np.asarray(vel, dtype=np.float64).reshape(-1).copy())
        for key, values in self.info.items():
            value = info_get(key)
            values.append(np.array(value, copy=True) if isinstance(value, np.ndarray) else value)
        collision = info_get("collision")
        if collision is not None:
            self.collision = bool(self.collision) or bool(collision)

    def finish(self, terminated: bool, truncated: bool, info_get: Any, dt: float | None) -> Episode:
        self.terminated, self.truncated = bool(terminated), bool(truncated)
        success = info_get("is_success")
        if success is not None:
            self.success = bool(success)
        timeout = info_get("timeout")
        if timeout is not None:
            self.timeout = bool(timeout)
        n = len(self.actions)
        obs = None
        if self.record_obs:
            obs = np.stack(self.obs) if self.obs else np.zeros((0,), dtype=np.float32)
        return Episode(
            index=self.index,
            seed=self.seed,
            obs=obs,
            actions=np.asarray(self.actions, dtype=np.int64),
            rewards=np.asarray(self.rewards, dtype=np.float64),
            terminated=self.terminated,
            truncated=self.truncated,
            cut=not (self.terminated or self.truncated),
            success=self.success,
            collision=self.collision,
            timeout=self.timeout,
            omega=np.asarray(self.omega, dtype=np.float64) if len(self.omega) == n and n else None,
            dt=dt,
            extra=self._extra(n),
        )

    def _extra(self, n: int) -> dict[str, Any]:
        out: dict[str, Any] = {}
        if self.extra.velocity and len(self.velocity) == n and n:
            out["velocity"] = np.stack(self.velocity)
        if self.extra.info_keys:
            out["info"] = self.info
        if self.extra.snapshot is not None:
            out["snapshots"] = self.snapshots
        return out


def world_snapshot(env: Any) -> dict[str, Any] | None:
    """A :class:`StepRecording` snapshot of where things are, for pictures of an episode.

    An env that defines ``world_snapshot()`` (``env.unwrapped.world_snapshot``) answers for
    itself: a dict with at least ``robot`` (the ``(3,)`` pose x, y, heading), ``peds``,
    ``goal`` and ``room`` as below (``None`` where it has none), and optionally ``target`` (the
    index in ``peds`` of the person the robot follows), ``frame_extent`` (the world rectangle
    ``(left, right, bottom, top)`` its ``rgb_array`` frames show) and ``heights`` (a ground
    elevation grid ``heights[iy, ix]`` spanning ``frame_extent``, y up; given in the snapshot
    after a reset only). Otherwise this reads ``env.unwrapped.world`` (msviper-gym's Indoor env
    has one: a layout with ``robot`` pose, ``ped_pos``, ``goal`` and ``room``) and returns
    copies of ``robot`` (the pose), ``peds`` (pedestrian positions, ``None`` without), ``goal``
    and ``room`` (``None`` where absent); ``None`` when the env exposes no world with a
    ``robot``.
    """
    own = getattr(getattr(env, "unwrapped", env), "world_snapshot", None)
    if callable(own):
        return own()
    world = getattr(getattr(env, "unwrapped", env), "world", None)
    if world is None or not hasattr(world, "robot"):
        return None
    peds = getattr(world, "ped_pos", None)
    goal = getattr(world, "goal", None)
    room = getattr(world, "room", None)
    return {
        "robot": np.asarray(world.robot, dtype=np.float64).copy(),
        "peds": None if peds is None else np.asarray(peds, dtype=np.float64).copy(),
        "goal": None if goal is None else np.asarray(goal, dtype=np.float64).copy(),
        "room": None if room is None else (float(room[0]), float(room[1])),
    }


def _env_dt(env: Any) -> float | None:
    dt = env_attr(env, "dt")
    try:
        return float(dt) if dt is not None else None
    except (TypeError, ValueError):
        return None


def run_sequential(
    actor: Actor,
    env: Any,
    indices: Sequence[int],
    seeds: Sequence[int],
    max_steps: int,
    *,
    record_obs: bool = True,
    extra: StepRecording | None = None,
) -> list[Episode]:
    """Run one episode per seed on ``env``, one after the other (``extra``: what else to keep
    of each step, see :class:`StepRecording`)."""
    extra = extra or _NOTHING
    snapshot = extra.snapshot
    dt = _env_dt(env)
    episodes = []
    for index, seed in zip(indices, seeds, strict=True):
        rec = _Recorder(int(index), int(seed), record_obs, extra)
        obs, info = env.reset(seed=int(seed))
        if snapshot is not None:
            rec.snapshots.append(snapshot(env))
        terminated = truncated = False
        for _ in range(max_steps):
            action = int(actor.act(np.asarray(obs)[None], [rec.rng])[0])
            next_obs, reward, terminated, truncated, info = env.step(action)
            rec.step(obs, action, float(reward), info.get)
            if snapshot is not None:
                rec.snapshots.append(snapshot(env))
            obs = next_obs
            if terminated or truncated:
                break
        episodes.append(rec.finish(bool(terminated), bool(truncated), info.get, dt))
    return episodes


def _vector_info_getter(info: dict[str, Any], i: int) -> Any:
    def get(key: str) -> Any:
        if key not in info:
            return None
        mask = info.get(f"_{key}")
        if mask is not None and not bool(np.asarray(mask)[i]):
            return None
        return np.asarray(info[key])[i]

    return get


def run_vectorized(
    actor: Actor,
    venv: Any,
    indices: Sequence[int],
    seeds: Sequence[int],
    max_steps: int,
    *,
    record_obs: bool = True,
    extra: StepRecording | None = None,
) -> list[Episode]:
    """Run the episodes on a vector env, ``venv.num_envs`` at a time.

    ``seeds`` must be consecutive (``base + k``), as the engine makes them: a wave that starts at
    seed ``s`` is reset with ``reset(seed=s)``, which seeds sub-env ``i`` with ``s + i``.
    ``extra`` may not ask for snapshots (they need each env alone).
    """
    extra = extra or _NOTHING
    if extra.snapshot is not None:
        raise ValueError("snapshots need one env per episode; use run_sequential")
    seeds = [int(s) for s in seeds]
    if any(b - a != 1 for a, b in itertools.pairwise(seeds)):
        raise ValueError("run_vectorized needs consecutive seeds (base + episode index)")
    width = int(venv.num_envs)
    dt = _env_dt(venv)
    episodes: list[Episode] = []
    for start in range(0, len(seeds), width):
        wave = list(range(start, min(start + width, len(seeds))))
        recs = [_Recorder(int(indices[k]), seeds[k], record_obs, extra) for k in wave]
        obs, info = venv.reset(seed=seeds[start])
        active = np.zeros(width, dtype=bool)
        active[: len(wave)] = True
        done: dict[int, Episode] = {}
        # Sub-envs beyond the last episode of a short wave still step; their records are dropped.
        spare = [np.random.default_rng(j) for j in range(width - len(wave))]
        rngs = [r.rng for r in recs] + spare
        last_get = [_vector_info_getter(info, i) for i in range(len(wave))]
        for _ in range(max_steps):
            if not active.any():
                break
            actions = np.asarray(actor.act(np.asarray(obs), rngs), dtype=np.int64)
            next_obs, rewards, terms, truncs, info = venv.step(actions)
            for i in np.flatnonzero(active[: len(wave)]):
                get = last_get[i] = _vector_info_getter(info, int(i))
                recs[i].step(obs[i], int(actions[i]), float(rewards[i]), get)
                if terms[i] or truncs[i]:
                    done[int(i)] = recs[i].finish(bool(terms[i]), bool(truncs[i]), get, dt)
                    active[i] = False
            obs = next_obs
        for i in range(len(wave)):
            if i not in done:
                done[i] = recs[i].finish(False, False, last_get[i], dt)
        episodes.extend(done[i] for i in range(len(wave)))
    return episodes
