"""Speed and memory of ``MSViper/Indoor-v0`` against highway-env's ``highway-fast-v0``.

All figures use the full 213-feature observation and the ``pedestrians`` scenario (10 walking
pedestrians plus boxes and pillars), with seeded uniformly random actions; episode resets are
part of the timed loop (random actions collide often, so resets are frequent).

* **single env**: ``gym.make("MSViper/Indoor-v0", scenario="pedestrians")`` (with Gymnasium's
  usual wrappers), steps per second on one core; target >= 10,000.
* **batched**: ``gym.make_vec(..., num_envs=64, vectorization_mode="vector_entry_point")``, env-steps
  per second (64 per call, NEXT_STEP autoreset); target >= 100,000.
* **memory per env**: Python heap allocated while creating and resetting 100 single envs
  (``tracemalloc``), divided by 100; also the process RSS growth over the same loop; and the
  heap of the 64-env batch per env. Target <= 1 MB.
* **highway-fast-v0**: ``gym.make("highway-fast-v0")`` stepped with random actions in the same
  run; the ratios compare our single env and our batch with it.
* **lidar, numba vs numpy**: one 512-beam scan of sampled ``pedestrians`` worlds by the env's
  numba kernel against the same exact cast written as vectorised numpy (every beam against
  every segment and circle at once, no culling); the issue allows numba only where it buys
  >= 2x, and this is the hot loop it is used for.

Each timed loop runs ``--repeats`` times (default 3) and the best rate is reported with the
median beside it: on a shared machine the best run is the closest to the code's own speed.
Run ``python -m benchmarks env [--quick]``. The numba kernels compile (or load from cache) during
warm-up, outside the timed loops.
"""

from __future__ import annotations

import argparse
import gc
import statistics
import time
import tracemalloc
from collections.abc import Sequence

import gymnasium as gym
import numpy as np

__all__ = ["main"]

ENV_ID = "MSViper/Indoor-v0"
SCENARIO = "pedestrians"
SINGLE_TARGET = 10_000.0
BATCH_TARGET = 100_000.0
MEMORY_TARGET_MB = 1.0
BATCH = 64


def _rss_bytes() -> int:
    """Resident set size of this process (Linux ``/proc``; 0 where unavailable)."""
    try:
        with open("/proc/self/statm", encoding="ascii") as fh:
            pages = int(fh.read().split()[1])
    except OSError:
        return 0
    import os

    return pages * os.sysconf("SC_PAGE_SIZE")


def single_env_rate(steps: int, repeats: int = 3, seed: int = 0, *, env_id: str = ENV_ID,
                    scenario: str = SCENARIO,
                    cpu_rates: list[float] | None = None) -> tuple[list[float], int]:
    """Steps per second of one features env under random actions, per repeat; resets run.

    With ``cpu_rates`` (a list), the same loops' steps per second of this process's CPU time
    are appended to it (on a shared machine: the speed the code gets from a core it has)."""
    env = gym.make(env_id, scenario=scenario)
    n = env.action_space.n
    actions = np.random.default_rng(seed).integers(0, n, size=steps).tolist()
    env.reset(seed=seed)
    for a in actions[: min(500, steps)]:  # warm-up: kernels compiled/loaded, caches filled
        _, _, terminated, truncated, _ = env.step(a)
        if terminated or truncated:
            env.reset()
    rates = []
    episodes = 0
    for _ in range(repeats):
        env.reset(seed=seed)
        episodes = 0
        start, cpu = time.perf_counter(), time.process_time()
        for a in actions:
            _, _, terminated, truncated, _ = env.step(a)
            if terminated or truncated:
                env.reset()
                episodes += 1
        rates.append(steps / (time.perf_counter() - start))
        if cpu_rates is not None:
            cpu_rates.append(steps / (time.process_time() - cpu))
    env.close()
    return rates, episodes


def batched_rate(steps: int, repeats: int = 3, num_envs: int = BATCH,
                 seed: int = 0, *, env_id: str = ENV_ID, scenario: str = SCENARIO,
                 cpu_rates: list[float] | None = None) -> tuple[list[float], int]:
    """Env-steps per second of the batched features env, per repeat; episodes ended
    (``cpu_rates`` as in :func:`single_env_rate`)."""
    venv = gym.make_vec(env_id, num_envs=num_envs, vectorization_mode="vector_entry_point",
                        scenario=scenario)
    actions = np.random.default_rng(seed).integers(0, 15, size=(steps, num_envs))
    venv.reset(seed=seed)
    for a in actions[: min(50, steps)]:
        venv.step(a)
    rates = []
    ended = 0
    for _ in range(repeats):
        venv.reset(seed=seed)
        ended = 0
        start, cpu = time.perf_counter(), time.process_time()
        for a in actions:
            _, _, terminated, truncated, _ = venv.step(a)
            ended += int(terminated.sum() + truncated.sum())
        rates.append(steps * num_envs / (time.perf_counter() - start))
        if cpu_rates is not None:
            cpu_rates.append(steps * num_envs / (time.process_time() - cpu))
    venv.close()
    return rates, ended


def memory_per_env(count: int = 100) -> dict[str, float]:
    """Bytes per env: tracemalloc and RSS growth over ``count`` single envs; the batch's heap."""
    warm = gym.make(ENV_ID, scenario=SCENARIO)  # imports, compiled kernels, parsed scenarios
    warm.reset(seed=0)
    warm.step(0)
    gc.collect()
    rss0 = _rss_bytes()
    tracemalloc.start()
    base, _ = tracemalloc.get_traced_memory()
    envs = []
    for i in range(count):
        env = gym.make(ENV_ID, scenario=SCENARIO)
        env.reset(seed=i)
        env.step(0)
        envs.append(env)
    gc.collect()
    heap, _ = tracemalloc.get_traced_memory()
    tracemalloc.stop()
    rss1 = _rss_bytes()
    del envs
    gc.collect()
    tracemalloc.start()
    base_b, _ = tracemalloc.get_traced_memory()
    venv = gym.make_vec(ENV_ID, num_envs=BATCH, vectorization_mode="vector_entry_point",
                        scenario=SCENARIO)
    venv.reset(seed=0)
    venv.step(np.zeros(BATCH, dtype=np.int64))
    heap_b, _ = tracemalloc.get_traced_memory()
    tracemalloc.stop()
    del venv
    return {
        "tracemalloc": (heap - base) / count,
        "rss": max(0, rss1 - rss0) / count,
        "batched": (heap_b - base_b) / BATCH,
    }


def highway_rate(steps: int, seed: int = 0) -> float:
    """Steps per second of ``highway-fast-v0`` with random actions (resets included)."""
    import highway_env  # noqa: F401  (registers the highway ids)

    env = gym.make("highway-fast-v0")
    env.reset(seed=seed)
    env.action_space.seed(seed)
    env.step(env.action_space.sample())
    start = time.perf_counter()
    for _ in range(steps):
        _, _, terminated, truncated, _ = env.step(env.action_space.sample())
        if terminated or truncated:
            env.reset()
    elapsed = time.perf_counter() - start
    env.close()
    return steps / elapsed


def numpy_scan(layout, spec) -> np.ndarray:
    """An exact 512-beam cast in vectorised numpy: (beams x segments) and (beams x circles)."""
    x, y, th = layout.robot
    ang = spec.angles + th
    dx, dy = np.cos(ang)[:, None], np.sin(ang)[:, None]
    seg = layout.segments
    ex, ey = (seg[:, 2] - seg[:, 0])[None], (seg[:, 3] - seg[:, 1])[None]
    wx, wy = (seg[:, 0] - x)[None], (seg[:, 1] - y)[None]
    den = dx * ey - dy * ex
    with np.errstate(divide="ignore", invalid="ignore"):
        t = (wx * ey - wy * ex) / den
        u = (wx * dy - wy * dx) / den
    t = np.where((den != 0) & (t >= 0) & (u >= 0) & (u <= 1), t, np.inf)
    discs = np.concatenate(
        [layout.circles, np.column_stack([layout.ped_pos, layout.ped_radius])], axis=0
    )
    cx, cy, r = (discs[:, 0] - x)[None], (discs[:, 1] - y)[None], discs[:, 2][None]
    proj = dx * cx + dy * cy
    disc = r * r - (cx * cx + cy * cy - proj * proj)
    with np.errstate(invalid="ignore"):
        tc = np.where((disc >= 0) & (proj > 0), proj - np.sqrt(disc), np.inf)
    best = np.minimum(t.min(axis=1, initial=np.inf), tc.min(axis=1, initial=np.inf))
    return np.minimum(best, spec.max_range)


def lidar_numba_vs_numpy(n_worlds: int = 50, repeats: int = 200) -> tuple[float, float, float]:
    """Mean µs per scan of the env's numba kernel and of :func:`numpy_scan`, and their max
    absolute difference, over ``n_worlds`` sampled ``pedestrians`` worlds."""
    from msviper_gym.envs.indoor import IndoorEnv
    from msviper_gym.envs.indoor.lidar import beam_tables, cast_scan

    env = IndoorEnv(scenario=SCENARIO)
    spec = env.lidar_spec
    cos, sin, params = beam_tables(spec)
    layouts = []
    for seed in range(n_worlds):
        env.reset(seed=seed)
        layouts.append(env.world)
    out = np.empty(spec.n_beams)

    def numba_scan(w) -> np.ndarray:
        cast_scan(w.robot, w.segments, len(w.segments), w.circles, len(w.circles), w.ped_pos,
                  w.ped_radius, len(w.ped_pos), cos, sin, params, out)
        return out

    diff = max(float(np.abs(numba_scan(w) - numpy_scan(w, spec)).max()) for w in layouts)
    times = []
    for fn in (numba_scan, lambda w: numpy_scan(w, spec)):
        t0 = time.perf_counter()
        for _ in range(max(1, repeats // n_worlds)):
            for w in layouts:
                fn(w)
        times.append(1e6 * (time.perf_counter() - t0) / (max(1, repeats // n_worlds) * n_worlds))
    env.close()
    return times[0], times[1], diff


def _verdict(ok: bool) -> str:
    return "meets target" if ok else "BELOW TARGET"


def main(argv: Sequence[str] | None = None) -> None:
    """Run the benchmark and print the figures, targets and ratios."""
    parser = argparse.ArgumentParser(prog="python -m benchmarks env", description=__doc__.split("\n")[0])
    parser.add_argument("--quick", action="store_true", help="short runs (a smoke test)")
    parser.add_argument("--single-steps", type=int, default=None)
    parser.add_argument("--batch-steps", type=int, default=None)
    parser.add_argument("--highway-steps", type=int, default=None)
    parser.add_argument("--repeats", type=int, default=3, help="timed repeats (best is reported)")
    parser.add_argument("--no-highway", action="store_true", help="skip highway-fast-v0")
    args, _ = parser.parse_known_args(list(argv) if argv is not None else None)
    import msviper_gym  # noqa: F401  (registers MSViper/Indoor-v0)

    single_steps = args.single_steps or (1_000 if args.quick else 10_000)
    batch_steps = args.batch_steps or (50 if args.quick else 500)
    highway_steps = args.highway_steps or (20 if args.quick else 300)
    repeats = 1 if args.quick else args.repeats

    single_rates, single_eps = single_env_rate(single_steps, repeats)
    batched_rates, batch_eps = batched_rate(batch_steps, repeats)
    single, batched = max(single_rates), max(batched_rates)
    mem = memory_per_env(10 if args.quick else 100)
    highway = None if args.no_highway else highway_rate(highway_steps)
    lidar_numba, lidar_numpy, lidar_diff = lidar_numba_vs_numpy(
        10 if args.quick else 50, 50 if args.quick else 1_000
    )

    mb = 1024 * 1024
    print(f"MSViper/Indoor-v0, scenario {SCENARIO!r}, 213-feature observation, random actions")
    print(f"  single env       {single:>12,.0f} steps/s      target >= {SINGLE_TARGET:,.0f}   "
          f"{_verdict(single >= SINGLE_TARGET)}   (best of {len(single_rates)}, median "
          f"{statistics.median(single_rates):,.0f}; {single_steps:,} steps, {single_eps} resets)")
    print(f"  batched x{BATCH}     {batched:>12,.0f} env-steps/s  target >= {BATCH_TARGET:,.0f}  "
          f"{_verdict(batched >= BATCH_TARGET)}   (best of {len(batched_rates)}, median "
          f"{statistics.median(batched_rates):,.0f}; {batch_steps:,} x {BATCH} steps, "
          f"{batch_eps} episodes ended)")
    print(f"  memory per env   {mem['tracemalloc'] / mb:>12.3f} MB (tracemalloc)  target <= "
          f"{MEMORY_TARGET_MB:.0f} MB   {_verdict(mem['tracemalloc'] <= MEMORY_TARGET_MB * mb)}")
    print(f"                   {mem['rss'] / mb:>12.3f} MB (RSS growth)   "
          f"{_verdict(mem['rss'] <= MEMORY_TARGET_MB * mb)}")
    print(f"                   {mem['batched'] / mb:>12.3f} MB (per env of the x{BATCH} batch)")
    if highway is not None:
        print(f"highway-fast-v0    {highway:>12,.1f} steps/s      ({highway_steps} steps)")
        print(f"  ratio single / highway   {single / highway:>10,.0f} x")
        print(f"  ratio batched / highway  {batched / highway:>10,.0f} x")
    print(f"lidar, 512 beams, {SCENARIO} worlds: numba {lidar_numba:,.1f} µs/scan, vectorised numpy "
          f"{lidar_numpy:,.1f} µs/scan -> {lidar_numpy / lidar_numba:,.1f}x  (numba allowed at "
          f">= 2x: {_verdict(lidar_numpy / lidar_numba >= 2.0)}; max |difference| {lidar_diff:.1e} m)")


if __name__ == "__main__":
    main()
