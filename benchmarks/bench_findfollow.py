"""Speed of ``MSViper/FindFollow-v0`` beside ``MSViper/Indoor-v0`` and highway-env's
``highway-fast-v0``, all measured in the same run.

All figures use the full 213-feature observation and seeded uniformly random actions; episode
resets (for FindFollow-v0 a new procedurally generated warehouse each) are part of the timed
loops, and random actions collide often, so resets are frequent.

* **single env**: ``gym.make(id, scenario=...)`` steps per second on one core, for each
  FindFollow-v0 stage and for Indoor-v0's ``pedestrians``; target >= 10,000.
* **batched**: ``gym.make_vec(..., num_envs=64, vectorization_mode="vector_entry_point")``,
  env-steps per second; target >= 100,000.
* **warehouse generation**: milliseconds per :func:`~msviper_gym.envs.findfollow.sample_layout`
  (rooms, doors, shelves, routes, boxes and the connectivity flood fill).
* **highway-fast-v0**: ``gym.make("highway-fast-v0")`` with random actions, and the ratios.

Each timed loop runs ``--repeats`` times (default 3); the best rate is reported with the median
beside it (on a shared machine the best run is the closest to the code's own speed), and with
the best rate by this process's CPU time (``cpu``: the speed on a core the code has to itself,
which wall-clock rates reach only on an idle machine); the load average is printed before and
after. Run ``python -m benchmarks findfollow [--quick]``. The numba kernels compile (or load
from the cache) during warm-up, outside the timed loops.
"""

from __future__ import annotations

import argparse
import os
import statistics
import time
from collections.abc import Sequence

import numpy as np

from benchmarks.bench_env import (
    BATCH,
    BATCH_TARGET,
    SINGLE_TARGET,
    batched_rate,
    highway_rate,
    single_env_rate,
)

__all__ = ["main"]

ENV_ID = "MSViper/FindFollow-v0"
STAGES = ("exit", "find", "follow")
INDOOR = ("MSViper/Indoor-v0", "pedestrians")


def generation_ms(count: int, stage: str = "find", seed: int = 0) -> tuple[float, float]:
    """Mean milliseconds per generated warehouse of ``stage``: wall-clock and CPU time."""
    from msviper_gym.envs.findfollow import load_scenarios, sample_layout

    s = load_scenarios()
    rng = np.random.default_rng(seed)
    sample_layout(s.get(stage), s.robot, rng)  # warm-up (kernels)
    start, cpu = time.perf_counter(), time.process_time()
    for _ in range(count):
        sample_layout(s.get(stage), s.robot, rng)
    return (1e3 * (time.perf_counter() - start) / count,
            1e3 * (time.process_time() - cpu) / count)


def _verdict(ok: bool) -> str:
    return "meets target" if ok else "BELOW TARGET"


def _line(label: str, rates: list[float], unit: str, target: float, extra: str,
          cpu: list[float]) -> str:
    best = max(rates)
    return (f"  {label:<24}{best:>12,.0f} {unit:<12} target >= {target:,.0f}   "
            f"{_verdict(best >= target)}   (best of {len(rates)}, median "
            f"{statistics.median(rates):,.0f}; cpu {max(cpu):,.0f}, "
            f"{_verdict(max(cpu) >= target).lower()}; {extra})")


def _load() -> str:
    try:
        return "load average " + ", ".join(f"{x:.2f}" for x in os.getloadavg())
    except OSError:  # pragma: no cover - not on every platform
        return "load average n/a"


def main(argv: Sequence[str] | None = None) -> None:
    """Run the benchmark and print the figures, targets and ratios."""
    parser = argparse.ArgumentParser(prog="python -m benchmarks findfollow",
                                     description=__doc__.split("\n")[0])
    parser.add_argument("--quick", action="store_true", help="short runs (a smoke test)")
    parser.add_argument("--single-steps", type=int, default=None)
    parser.add_argument("--batch-steps", type=int, default=None)
    parser.add_argument("--highway-steps", type=int, default=None)
    parser.add_argument("--repeats", type=int, default=3, help="timed repeats (best is reported)")
    parser.add_argument("--no-highway", action="store_true", help="skip highway-fast-v0")
    args, _ = parser.parse_known_args(list(argv) if argv is not None else None)
    import msviper_gym  # noqa: F401  (registers the ids)

    single_steps = args.single_steps or (1_000 if args.quick else 10_000)
    batch_steps = args.batch_steps or (30 if args.quick else 400)
    highway_steps = args.highway_steps or (20 if args.quick else 300)
    repeats = 1 if args.quick else args.repeats

    load_before = _load()
    rows = []
    single_best = 0.0  # the slowest stage's best rate
    for stage in STAGES:
        cpu: list[float] = []
        rates, resets = single_env_rate(single_steps, repeats, env_id=ENV_ID, scenario=stage,
                                        cpu_rates=cpu)
        single_best = max(rates) if not single_best else min(single_best, max(rates))
        rows.append(_line(f"{stage}, single env", rates, "steps/s", SINGLE_TARGET,
                          f"{single_steps:,} steps, {resets} resets", cpu))
    cpu = []
    ff_batched, ff_ended = batched_rate(batch_steps, repeats, env_id=ENV_ID, scenario="follow",
                                        cpu_rates=cpu)
    rows.append(_line(f"follow, batched x{BATCH}", ff_batched, "env-steps/s", BATCH_TARGET,
                      f"{batch_steps:,} x {BATCH} steps, {ff_ended} episodes ended", cpu))
    gen = generation_ms(20 if args.quick else 200)
    in_single_cpu: list[float] = []
    in_batched_cpu: list[float] = []
    in_single, in_resets = single_env_rate(single_steps, repeats, env_id=INDOOR[0], scenario=INDOOR[1],
                                           cpu_rates=in_single_cpu)
    in_batched, in_ended = batched_rate(batch_steps, repeats, env_id=INDOOR[0], scenario=INDOOR[1],
                                        cpu_rates=in_batched_cpu)
    highway = None if args.no_highway else highway_rate(highway_steps)

    print(f"{load_before} before, {_load()} after")
    print(f"{ENV_ID}, 213-feature observation, random actions")
    print("\n".join(rows))
    print(f"  warehouse generation    {gen[0]:>12.2f} ms per layout (find stage; flood fill "
          f"included; cpu {gen[1]:.2f} ms)")
    print(f"{INDOOR[0]}, scenario {INDOOR[1]!r}, the same run")
    print(_line("single env", in_single, "steps/s", SINGLE_TARGET,
                f"{single_steps:,} steps, {in_resets} resets", in_single_cpu))
    print(_line(f"batched x{BATCH}", in_batched, "env-steps/s", BATCH_TARGET,
                f"{batch_steps:,} x {BATCH} steps, {in_ended} episodes ended", in_batched_cpu))
    if highway is not None:
        print(f"highway-fast-v0    {highway:>12,.1f} steps/s      ({highway_steps} steps)")
        print(f"  ratio FindFollow single (slowest stage) / highway  {single_best / highway:>6,.0f} x")
        print(f"  ratio FindFollow batched / highway                 {max(ff_batched) / highway:>6,.0f} x")
        print(f"  ratio Indoor single / highway                      {max(in_single) / highway:>6,.0f} x")


if __name__ == "__main__":
    main()
