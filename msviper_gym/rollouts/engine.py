"""The rollout engine: collect labelled trajectories with one of three backends.

============= ==============================================================================
backend       how episodes run
============= ==============================================================================
``inprocess`` in this process: batched on the env's own vector implementation
              (``vector_entry_point``) where the factory offers one, else one episode after
              another
``process``   a pool of worker processes (``spawn`` by default), each running whole episodes
``ray``       Ray remote tasks, each running whole episodes (``pip install msviper-gym[ray]``);
              uses the running Ray cluster, or starts a local one with ``n_workers`` CPUs
              that stops with this process, even after ``kill -9`` (on Linux, a watchdog
              process, :mod:`msviper_gym.rollouts._ray_reaper`; elsewhere ``ray stop``)
============= ==============================================================================

Episode ``k`` of a collection is reset with seed ``seed + k`` wherever it runs, and the labels
(the expert's actions) and weighting gaps are computed afterwards, in this process, in one pass
over the observations in episode order. Hence the same seed gives the same dataset, array for
array, on every backend (for a native vector env, provided it seeds sub-env ``i`` with
``seed + i`` as Gymnasium's ``reset(seed=int)`` convention says).
"""

from __future__ import annotations

import contextlib
import itertools
import os
import pickle
import subprocess
import sys
from collections.abc import Sequence
from dataclasses import dataclass
from typing import Any

import numpy as np
from numpy.typing import NDArray

from msviper_gym.errors import MsviperError, unknown_name_message
from msviper_gym.experts import Expert, as_expert
from msviper_gym.rollouts.actors import Actor, BetaMixture, ExpertActor, as_actor
from msviper_gym.rollouts.envs import as_env_factory
from msviper_gym.rollouts.runner import Episode, StepRecording, run_sequential, run_vectorized

__all__ = [
    "BACKENDS",
    "BackendError",
    "RolloutEngine",
    "RolloutError",
    "Rollouts",
    "collect",
    "label",
]

BACKENDS = ("inprocess", "process", "ray")
UNKNOWN = -1  # per-episode flag value when the env never reported it


class BackendError(MsviperError, ValueError):
    """An unknown backend name, or a backend that cannot start."""


class RolloutError(MsviperError, ValueError):
    """A collection that cannot run as asked (no labelling expert, no steps...)."""


def check_backend(name: str) -> str:
    """Return ``name`` if it is one of :data:`BACKENDS`, else raise :class:`BackendError`."""
    if name not in BACKENDS:
        raise BackendError(unknown_name_message("backend", name, BACKENDS))
    return name


# --------------------------------------------------------------------------- workers
def _init_worker() -> None:
    """Worker start-up: one thread per process (the pool is the parallelism)."""
    os.environ.setdefault("OMP_NUM_THREADS", "1")
    os.environ.setdefault("MKL_NUM_THREADS", "1")


def _run_chunk(
    payload: bytes, indices: Sequence[int], seeds: Sequence[int], sys_path: Sequence[str] = ()
) -> list[Episode]:
    """Run some episodes in a worker; ``payload`` is the cloudpickled job description.

    ``sys_path`` is the driver's import path: entries the worker lacks are appended, so that
    factories and experts defined in the driver's own modules (scripts, tests) unpickle in Ray
    workers of a local cluster too.
    """
    _init_worker()
    for entry in sys_path:
        if entry not in sys.path:
            sys.path.append(entry)
    actor, factory, scenario, max_steps, env_seed, record_obs, extra = pickle.loads(payload)
    if "torch" in sys.modules:
        sys.modules["torch"].set_num_threads(1)
    env = factory(scenario, env_seed)
    try:
        return run_sequential(
            actor, env, indices, seeds, max_steps, record_obs=record_obs, extra=extra
        )
    finally:
        env.close()


def _chunks(n: int, parts: int) -> list[range]:
    parts = max(1, min(parts, n))
    bounds = np.linspace(0, n, parts + 1).round().astype(int)
    return [range(a, b) for a, b in itertools.pairwise(bounds) if b > a]


class RolloutEngine:
    """Runs episodes on a backend; keeps its worker pool between calls (use as a context manager).

    Parameters
    ----------
    backend:
        One of :data:`BACKENDS`.
    n_workers:
        Worker processes (``process``) or concurrent tasks (``ray``); default: the CPU count.
        Does not change results.
    start_method:
        ``multiprocessing`` start method for ``process`` (default ``spawn``; ``forkserver`` is
        fine too; ``fork`` is unsafe with torch threads).
    max_vector_width:
        Most sub-envs a native vector env gets in the in-process backend.
    """

    def __init__(
        self,
        backend: str = "inprocess",
        n_workers: int | None = None,
        *,
        start_method: str | None = None,
        max_vector_width: int = 64,
    ) -> None:
        self.backend = check_backend(backend)
        if n_workers is not None and n_workers < 1:
            raise BackendError(f"n_workers must be >= 1, got {n_workers}")
        self.n_workers = int(n_workers or os.cpu_count() or 1)
        self.start_method = start_method or "spawn"
        self.max_vector_width = int(max_vector_width)
        self._pool: Any = None
        self._ray: Any = None
        self._ray_remote: Any = None
        self._ray_started = False
        self._ray_reaper: Any = None

    # ------------------------------------------------------------------ lifecycle
    def __enter__(self) -> RolloutEngine:
        return self

    def __exit__(self, *exc: object) -> None:
        self.close()

    def close(self) -> None:
        """Stop worker processes (and a Ray instance this engine started, with its watchdog)."""
        if self._pool is not None:
            self._pool.shutdown(wait=True, cancel_futures=True)
            self._pool = None
        if self._ray_started and self._ray is not None:
            self._ray.shutdown()
        self._ray_started = False
        reaper, self._ray_reaper = self._ray_reaper, None
        if reaper is not None:  # its stdin closed: it stops what Ray left running, then exits
            reaper.stdin.close()
            with contextlib.suppress(subprocess.TimeoutExpired):  # it waits at most GRACE_S
                reaper.wait(timeout=30)
        self._ray = self._ray_remote = None

    def __del__(self) -> None:  # pragma: no cover - best effort at interpreter exit
        try:
            if self._pool is not None:
                self._pool.shutdown(wait=False, cancel_futures=True)
        except Exception:
            pass

    # ------------------------------------------------------------------ running
    def run(
        self,
        actor: Actor,
        factory: Any,
        scenario: str | None,
        seeds: Sequence[int],
        max_steps: int,
        *,
        env_seed: int,
        record_obs: bool = True,
        extra: StepRecording | None = None,
    ) -> list[Episode]:
        """Run one episode per seed and return them in seed order.

        Episode ``k`` gets index ``k``. ``env_seed`` is what the factory receives (the same for
        every env of the call, so envs are built identically wherever they run). ``extra``
        says what else to keep of each step (:class:`~msviper_gym.rollouts.StepRecording`);
        with a snapshot the in-process backend steps one env at a time.
        """
        seeds = [int(s) for s in seeds]
        indices = list(range(len(seeds)))
        if not seeds:
            return []
        if self.backend == "inprocess":
            return self._run_inprocess(
                actor, factory, scenario, indices, seeds, max_steps, env_seed, record_obs, extra
            )
        import cloudpickle

        payload = cloudpickle.dumps(
            (actor, factory, scenario, int(max_steps), int(env_seed), record_obs, extra)
        )
        chunks = _chunks(len(seeds), 2 * self.n_workers)
        jobs = [([indices[i] for i in c], [seeds[i] for i in c]) for c in chunks]
        if self.backend == "process":
            pool = self._process_pool()
            futures = [pool.submit(_run_chunk, payload, idx, sds) for idx, sds in jobs]
            results = [f.result() for f in futures]
        else:
            ray, remote = self._ray_backend()
            ref = ray.put(payload)
            path = list(sys.path)
            results = ray.get([remote.remote(ref, idx, sds, path) for idx, sds in jobs])
        return [ep for chunk in results for ep in chunk]

    def _run_inprocess(
        self,
        actor: Actor,
        factory: Any,
        scenario: str | None,
        indices: list[int],
        seeds: list[int],
        max_steps: int,
        env_seed: int,
        record_obs: bool,
        extra: StepRecording | None = None,
    ) -> list[Episode]:
        make_vec = getattr(factory, "make_vec", None)
        venv = None
        one_by_one = extra is not None and extra.snapshot is not None
        if make_vec is not None and len(seeds) > 1 and not one_by_one:
            venv = make_vec(scenario, min(len(seeds), self.max_vector_width), env_seed)
        if venv is not None:
            try:
                return run_vectorized(
                    actor, venv, indices, seeds, max_steps, record_obs=record_obs, extra=extra
                )
            finally:
                venv.close()
        env = factory(scenario, env_seed)
        try:
            return run_sequential(
                actor, env, indices, seeds, max_steps, record_obs=record_obs, extra=extra
            )
        finally:
            env.close()

    def _process_pool(self) -> Any:
        if self._pool is None:
            import multiprocessing
            from concurrent.futures import ProcessPoolExecutor

            ctx = multiprocessing.get_context(self.start_method)
            self._pool = ProcessPoolExecutor(
                max_workers=self.n_workers, mp_context=ctx, initializer=_init_worker
            )
        return self._pool

    def _ray_backend(self) -> tuple[Any, Any]:
        if self._ray is None:
            try:
                import ray
            except ImportError as exc:
                raise BackendError(
                    "backend 'ray' needs Ray: pip install 'msviper-gym[ray]'"
                ) from exc
            if not ray.is_initialized():
                from msviper_gym.rollouts import _ray_reaper

                before = _ray_reaper.children(os.getpid())
                ray.init(num_cpus=self.n_workers, include_dashboard=False, log_to_driver=False)
                self._ray_started = True
                # the processes ray.init started (none when it joined a running cluster) are
                # watched by a reaper that stops them and theirs when this process dies
                self._ray_reaper = _ray_reaper.start(_ray_reaper.children(os.getpid()) - before)
            self._ray = ray
            self._ray_remote = ray.remote(num_cpus=1)(_run_chunk)
        return self._ray, self._ray_remote


# --------------------------------------------------------------------------- the dataset
@dataclass
class Rollouts:
    """Labelled transitions from one collection, in episode order.

    Per step: ``obs`` (as the env returned it), ``labels`` (the expert's action: DAgger),
    ``actions`` (what the acting policy did), ``episode`` (episode index of the collection),
    ``step``, ``reward``, ``terminated``/``truncated`` (the env's flags, true at an episode's
    last step), and ``gap`` (the weighting's raw gap, ``None`` without weighting).

    Per episode (``episodes`` dict of arrays, row ``k`` = episode ``k``): ``seed``, ``length``,
    ``return``, ``success``/``collision`` (1, 0, or -1 when the env never said), ``timeout``.
    """

    obs: NDArray[Any]
    labels: NDArray[np.int64]
    actions: NDArray[np.int64]
    episode: NDArray[np.int64]
    step: NDArray[np.int32]
    reward: NDArray[np.float32]
    terminated: NDArray[np.bool_]
    truncated: NDArray[np.bool_]
    gap: NDArray[np.float32] | None
    episodes: dict[str, NDArray[Any]]
    scenario: str | None = None

    def __len__(self) -> int:
        return int(self.labels.shape[0])

    @property
    def n_episodes(self) -> int:
        """Number of episodes."""
        return int(self.episodes["seed"].shape[0])

    def summary(self) -> dict[str, Any]:
        """Counts and per-episode rates (``None`` for flags the env never reported)."""

        def rate(flags: NDArray[Any]) -> float | None:
            known = flags[flags != UNKNOWN]
            return float(known.mean()) if known.size else None

        n = self.n_episodes
        return {
            "scenario": self.scenario,
            "n_samples": len(self),
            "n_episodes": n,
            "mean_return": float(self.episodes["return"].mean()) if n else None,
            "mean_length": float(self.episodes["length"].mean()) if n else None,
            "success_rate": rate(self.episodes["success"]),
            "collision_rate": rate(self.episodes["collision"]),
            "timeout_rate": float(self.episodes["timeout"].mean()) if n else None,
        }

    @classmethod
    def from_episodes(
        cls,
        episodes: Sequence[Episode],
        expert: Expert,
        *,
        weighting: str = "none",
        scenario: str | None = None,
    ) -> Rollouts:
        """Concatenate episodes and label them with the expert (one pass, in episode order)."""
        eps = list(episodes)
        if not eps or all(ep.length == 0 for ep in eps):
            raise RolloutError("no transitions were collected (every episode had 0 steps)")
        obs = np.concatenate([ep.obs for ep in eps if ep.length], axis=0)
        labels, gap = label(expert, obs, weighting)

        def flag(value: bool | None) -> int:
            return UNKNOWN if value is None else int(value)

        return cls(
            obs=obs,
            labels=labels,
            actions=np.concatenate([ep.actions for ep in eps]),
            episode=np.concatenate([np.full(ep.length, ep.index, dtype=np.int64) for ep in eps]),
            step=np.concatenate([np.arange(ep.length, dtype=np.int32) for ep in eps]),
            reward=np.concatenate([ep.rewards for ep in eps]).astype(np.float32),
            terminated=np.concatenate([_last_flag(ep.length, ep.terminated) for ep in eps]),
            truncated=np.concatenate([_last_flag(ep.length, ep.truncated) for ep in eps]),
            gap=gap,
            episodes={
                "seed": np.array([ep.seed for ep in eps], dtype=np.int64),
                "length": np.array([ep.length for ep in eps], dtype=np.int64),
                "return": np.array([ep.total_reward for ep in eps], dtype=np.float64),
                "success": np.array([flag(ep.success) for ep in eps], dtype=np.int8),
                "collision": np.array([flag(ep.collision) for ep in eps], dtype=np.int8),
                "timeout": np.array([ep.timed_out for ep in eps], dtype=bool),
            },
            scenario=scenario,
        )


def _last_flag(length: int, value: bool) -> NDArray[np.bool_]:
    out = np.zeros(length, dtype=bool)
    if length:
        out[-1] = value
    return out


def label(
    expert: Expert, obs: NDArray[Any], weighting: str = "none"
) -> tuple[NDArray[np.int64], NDArray[np.float32] | None]:
    """The expert's actions for ``obs`` and the weighting's raw gaps (``None`` for ``none``)."""
    from msviper_gym.rollouts.labels import expert_gap

    labels = np.asarray(expert.act(obs), dtype=np.int64)
    return labels, expert_gap(expert, obs, weighting)


# --------------------------------------------------------------------------- one call
def collect(
    policy: Any,
    make_env: Any,
    scenario: str | None = None,
    n_trajectories: int = 10,
    max_steps: int = 1000,
    seed: int = 0,
    *,
    expert: Any = None,
    weighting: str = "none",
    backend: str = "inprocess",
    n_workers: int | None = None,
    engine: RolloutEngine | None = None,
) -> Rollouts:
    """Run ``n_trajectories`` episodes of at most ``max_steps`` steps and label them.

    Parameters
    ----------
    policy:
        Who acts: an expert (anything :func:`~msviper_gym.experts.as_expert` takes), a student
        (DecisionTree, TreePolicy), a :class:`~msviper_gym.rollouts.BetaMixture`, or an
        :class:`~msviper_gym.rollouts.Actor`.
    make_env:
        An env id or a factory ``make_env(scenario, seed) -> Env``.
    scenario:
        Scenario name handed to the factory.
    seed:
        Episode ``k`` is reset with ``seed + k``; the factory receives ``seed``.
    expert:
        Who labels; defaults to the acting policy when that is an expert (or the expert of a
        BetaMixture). The label is always the expert's action.
    weighting:
        ``none``, ``q_gap`` or ``logprob_gap`` (``auto`` resolved against the expert): fills
        ``Rollouts.gap``.
    backend, n_workers:
        See :class:`RolloutEngine`; ``engine`` reuses a running one instead.
    """
    from msviper_gym.rollouts.labels import resolve_weighting

    if n_trajectories < 1:
        raise ValueError(f"n_trajectories must be >= 1, got {n_trajectories}")
    if max_steps < 1:
        raise ValueError(f"max_steps must be >= 1, got {max_steps}")
    actor = as_actor(policy)
    if expert is not None:
        expert = as_expert(expert)
    elif isinstance(actor, ExpertActor):
        expert = actor.expert
    elif isinstance(actor, BetaMixture):
        expert = actor.expert.expert
    else:
        raise RolloutError(
            "the acting policy is a student; pass expert=... to label its states (DAgger)"
        )
    weighting = resolve_weighting(weighting, expert)
    factory = as_env_factory(make_env)
    seeds = [int(seed) + k for k in range(n_trajectories)]
    own = engine is None
    engine = engine or RolloutEngine(backend, n_workers)
    try:
        episodes = engine.run(actor, factory, scenario, seeds, max_steps, env_seed=int(seed))
    finally:
        if own:
            engine.close()
    return Rollouts.from_episodes(episodes, expert, weighting=weighting, scenario=scenario)
