"""Rollouts of highway-env on every backend: how the rate scales with workers, and that the
datasets are the same.

highway-env is slow per step (tens to a few hundred steps per second on one core), so
distilling a highway tree is bound by its rollouts. This benchmark collects the same labelled
episodes of ``highway-fast-v0`` (the ``highway`` stage of ``envs/highway.toml``: Kinematics
5x5, DiscreteMetaAction) with a fixed rule-based driver (:func:`driver`) on

* **serial**: the ``inprocess`` backend (one process; the scenario set's episodes are stepped
  together in Gymnasium's ``SyncVectorEnv``, one driver call per step, its envs made inside the
  timed call), and **serial, one env**: the same with ``vectorization="none"`` (one env, the
  episodes one after another, as a worker runs its share);
* **process**: a pool of 1 and of 2 worker processes;
* **ray**: a local Ray instance with 1 and 2 CPUs,

and reports env-steps per second of each (the labelling by the expert is part of the timed
call, as in distillation). The pool, or Ray, is started and warmed up (every worker has
imported highway-env and made its env) before the timed call, so the figure is the rate of a
running engine, as the distiller keeps one for a whole run; start-up is printed beside it.
Then it checks that every backend gave the serial dataset array for array (observations, expert
labels, actions, rewards, episode flags): episode ``k`` is reset with ``seed + k`` wherever it
runs.

Scaling needs free cores: on a machine whose cores are busy with other work the 2-worker
figures cannot double; the load average is printed with the figures. Run
``python -m benchmarks highway [--quick] [--episodes N] [--max-steps N] [--workers 1,2]
[--no-ray]``.
"""

from __future__ import annotations

import argparse
import os
import time
from collections.abc import Sequence
from typing import Any

import numpy as np

__all__ = ["compare", "driver", "main", "rollout_rate"]

SCENARIO = "highway"
# the dataset fields compared between backends
FIELDS = ("obs", "labels", "actions", "episode", "step", "reward", "terminated", "truncated")
FASTER, SLOWER = 3, 4  # DiscreteMetaAction ids


def scenario_file() -> str:
    """The path of the shipped ``envs/highway.toml``."""
    from msviper_gym.resources import scenario_path

    return str(scenario_path("highway"))


def driver(obs: Any) -> np.ndarray:
    """A deterministic highway driver on the flat 25-feature observations: SLOWER when a vehicle
    is present close ahead in the ego lane (relative x in (0, 0.15), |relative y| < 0.1, both
    normalised), else FASTER. Module-level so that worker processes unpickle it."""
    o = np.asarray(obs, dtype=np.float64).reshape(-1, 5, 5)
    others = o[:, 1:, :]
    ahead = (others[..., 0] > 0.5) & (others[..., 1] > 0) & (others[..., 1] < 0.15)
    ahead &= np.abs(others[..., 2]) < 0.1
    return np.where(ahead.any(axis=1), SLOWER, FASTER).astype(np.int64)


def rollout_rate(
    backend: str, n_workers: int | None, n_episodes: int, max_steps: int, seed: int = 0,
    vectorization: str = "auto",
) -> tuple[float, float, Any]:
    """``(env-steps per second, start-up seconds, dataset)`` of one timed collection."""
    from msviper_gym.rollouts import RolloutEngine, ScenarioSetFactory, collect

    factory = ScenarioSetFactory(scenario_file(), vectorization=vectorization)
    t0 = time.perf_counter()
    with RolloutEngine(backend, n_workers) as engine:
        # warm-up: every worker imports highway-env and makes its env once (outside the timing)
        warm = max(1, int(n_workers or 1))
        collect(driver, factory, SCENARIO, warm, 1, seed=10_000, engine=engine)
        startup = time.perf_counter() - t0
        start = time.perf_counter()
        data = collect(driver, factory, SCENARIO, n_episodes, max_steps, seed=seed, engine=engine)
        elapsed = time.perf_counter() - start
    return len(data) / elapsed, startup, data


def compare(a: Any, b: Any) -> list[str]:
    """The dataset fields in which ``a`` and ``b`` differ (``[]``: identical)."""
    out = [f for f in FIELDS if not np.array_equal(getattr(a, f), getattr(b, f))]
    out += [f"episodes.{k}" for k in a.episodes if not np.array_equal(a.episodes[k], b.episodes[k])]
    return out


def _load() -> str:
    try:
        return "load average " + " ".join(f"{x:.1f}" for x in os.getloadavg())
    except OSError:  # pragma: no cover - not on Linux/macOS
        return "load average n/a"


def main(argv: Sequence[str] | None = None) -> None:
    """Print the rollout rate per backend and worker count, and the dataset check."""
    parser = argparse.ArgumentParser(prog="python -m benchmarks highway")
    parser.add_argument("--quick", action="store_true", help="4 episodes of at most 10 steps")
    parser.add_argument("--episodes", type=int, default=None, help="episodes per run (8)")
    parser.add_argument("--max-steps", type=int, default=None, help="step cap (30 = horizon)")
    parser.add_argument("--workers", default="1,2", help="worker counts (default 1,2)")
    parser.add_argument("--no-ray", action="store_true", help="skip the Ray backend")
    args, _ = parser.parse_known_args(argv)
    n_episodes = args.episodes or (4 if args.quick else 8)
    max_steps = args.max_steps or (10 if args.quick else 30)
    workers = [int(w) for w in str(args.workers).split(",") if w.strip()]
    runs: list[tuple[str, int | None]] = [("inprocess", None), ("serial-one-env", None)]
    runs += [("process", w) for w in workers]
    if not args.no_ray:
        try:
            import ray  # noqa: F401
        except ImportError:
            print("ray is not installed: the ray backend is skipped (pip install msviper-gym[ray])")
        else:
            runs += [("ray", w) for w in workers]
    print(f"highway-fast-v0 ({SCENARIO} stage of envs/highway.toml), {n_episodes} episodes of "
          f"at most {max_steps} steps, rule-based driver; {os.cpu_count()} CPUs, {_load()}")
    print(f"{'backend':<11} {'workers':>6} {'steps':>6} {'steps/s':>9} {'vs serial':>9} "
          f"{'start-up s':>10}  dataset")
    base_rate = base = None
    for backend, w in runs:
        one_env = backend == "serial-one-env"
        rate, startup, data = rollout_rate(
            "inprocess" if one_env else backend, w, n_episodes, max_steps,
            vectorization="none" if one_env else "auto",
        )
        if base is None:
            base_rate, base = rate, data
            same = "(reference)"
        else:
            diff = compare(base, data)
            same = "identical to serial" if not diff else "DIFFERS in " + ", ".join(diff)
        label = {"inprocess": "serial", "serial-one-env": "serial-1env"}.get(backend, backend)
        print(f"{label:<11} {w or 1:>6} {len(data):>6} {rate:>9.1f} {rate / base_rate:>8.2f}x "
              f"{startup:>10.1f}  {same}", flush=True)
    print(_load() + " after the runs")


if __name__ == "__main__":  # pragma: no cover
    main()
