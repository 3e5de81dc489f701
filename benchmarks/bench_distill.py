"""Distillation at paper scale: dataset memory and where an MSVIPER run spends its time.

Two measurements:

* **memory**: 1,000,000 aggregated samples of the paper's 213-dimensional state (210 binary
  occupancy cells + goal distance, goal angle, previous action) held by
  :class:`~msviper_gym.distill.AggregatedDataset` in 100 iteration chunks; peak traced memory
  (``tracemalloc``) and peak RSS (``resource``), target <= 2 GB; plus the time to draw
  ``n_s = 30,000`` training rows and to write/read the chunks as run-directory files;
* **timing**: a paper-scale run of the ``msviper`` preset as Table I runs it: the whole
  ``MSViper/Indoor-v0`` curriculum (4 stages), the preset's budget of 400 trajectories
  (N=10 iterations x M=10 per stage, our defaults), DAgger rollouts (the expert in the first
  iteration, the current tree after), n_s=30,000, 128 leaves, n_cv=20 trials per candidate on
  the final stage; split into rollouts (expert and tree rollouts, labelled by the expert),
  CART fitting and evaluation, with the shipped PPO expert (``experts/indoor``; ``--expert ZIP``
  for another).

Run ``python -m benchmarks distill [--quick] [--expert ZIP] [--backend process --workers 2]``.
"""

from __future__ import annotations

import argparse
import resource
import sys
import tempfile
import time
import tracemalloc
from collections.abc import Sequence
from pathlib import Path
from typing import Any

import numpy as np

__all__ = ["main", "measure_memory", "time_msviper"]

N_FEATURES = 213
N_BINARY = 210
MEMORY_TARGET_BYTES = 2 * 1024**3
INDOOR_ID = "MSViper/Indoor-v0"


def _state_chunk(n: int, rng: np.random.Generator) -> np.ndarray:
    """Rows shaped like the paper's state (about 15% of the grid cells occupied)."""
    X = np.empty((n, N_FEATURES), dtype=np.float32)
    X[:, :N_BINARY] = rng.random((n, N_BINARY), dtype=np.float32) < 0.15
    X[:, 210] = rng.uniform(0.0, 10.0, n)
    X[:, 211] = rng.uniform(-np.pi, np.pi, n)
    X[:, 212] = rng.integers(0, 15, n)
    return X


def _peak_rss_bytes() -> int:
    peak = resource.getrusage(resource.RUSAGE_SELF).ru_maxrss
    return int(peak if sys.platform == "darwin" else peak * 1024)


def measure_memory(
    n_samples: int = 1_000_000, n_chunks: int = 100, n_draw: int = 30_000
) -> dict[str, Any]:
    """Aggregate ``n_samples`` paper-shaped samples and measure memory, drawing and files."""
    from msviper_gym.distill import AggregatedDataset, Chunk

    rng = np.random.default_rng(0)
    per_chunk = n_samples // n_chunks
    rss_before = _peak_rss_bytes()
    tracemalloc.start()
    t0 = time.perf_counter()
    data = AggregatedDataset()
    for i in range(n_chunks):
        X = _state_chunk(per_chunk, rng)
        data.append(
            Chunk.from_arrays(
                X,
                rng.integers(0, 15, per_chunk),
                columns={"reward": rng.normal(size=per_chunk), "step": np.arange(per_chunk)},
                gap=rng.random(per_chunk),
                meta={"iteration": i},
            )
        )
        del X
    build_s = time.perf_counter() - t0
    t0 = time.perf_counter()
    rows = np.sort(rng.choice(len(data), size=n_draw, replace=False))
    X, _y, _ = data.take(rows)
    draw_s = time.perf_counter() - t0
    _, traced_peak = tracemalloc.get_traced_memory()
    tracemalloc.stop()
    with tempfile.TemporaryDirectory() as tmp:
        t0 = time.perf_counter()
        for i, chunk in enumerate(data):
            chunk.save(Path(tmp) / f"iter_{i:05d}.npz")
        write_s = time.perf_counter() - t0
        disk = sum(p.stat().st_size for p in Path(tmp).iterdir())
        t0 = time.perf_counter()
        loaded = AggregatedDataset([Chunk.load(p) for p in sorted(Path(tmp).iterdir())])
        read_s = time.perf_counter() - t0
        assert len(loaded) == len(data)
    return {
        "n_samples": len(data),
        "dataset_bytes": data.nbytes,
        "bytes_per_sample": data.nbytes / len(data),
        "float32_bytes": len(data) * N_FEATURES * 4,
        "traced_peak_bytes": traced_peak,
        "peak_rss_bytes": _peak_rss_bytes(),
        "rss_before_bytes": rss_before,
        "build_s": build_s,
        "draw_s": draw_s,
        "draw_shape": X.shape,
        "disk_bytes": disk,
        "write_s": write_s,
        "read_s": read_s,
    }


# ---------------------------------------------------------------------------- timing
def time_msviper(
    *,
    budget: int = 400,
    n_trajectories: int = 10,
    sample_size: int = 30_000,
    n_eval_episodes: int = 20,
    expert_path: str | None = None,
    backend: str = "inprocess",
    n_workers: int | None = None,
) -> dict[str, Any]:
    """Run the ``msviper`` preset (DAgger) at the given scale; return the time split and the
    result."""
    import msviper_gym  # noqa: F401  (registers the envs)
    from msviper_gym.distill import make_distiller
    from msviper_gym.experts import load_expert
    from msviper_gym.resources import expert_path as shipped_expert
    from msviper_gym.rollouts import GymEnvFactory

    factory = GymEnvFactory(INDOOR_ID)
    scenarios = list(factory(None, 0).unwrapped.scenarios.curriculum)
    expert = load_expert(expert_path or shipped_expert("indoor"))
    env_name = INDOOR_ID
    distiller = make_distiller(
        "msviper",
        scenarios=scenarios,
        budget=budget,
        n_trajectories=n_trajectories,
        sample_size=sample_size,
        n_eval_episodes=n_eval_episodes,
        backend=backend,
        n_workers=n_workers,
        seed=0,
    )
    t0 = time.perf_counter()
    distiller.fit(expert, factory)
    total = time.perf_counter() - t0
    h = distiller.history_
    best = h[distiller.best_index_]
    return {
        "env": env_name,
        "scenarios": scenarios,
        "iterations": len(h),
        "total_s": total,
        "rollout_s": sum(r["rollout_time"] for r in h),
        "fit_s": sum(r["fit_time"] for r in h),
        "eval_s": sum(r["eval_time"] for r in h),
        "samples": h[-1]["samples"],
        "rollout_steps": h[-1]["samples"],
        "student_iterations": sum(r["rollout_policy"] != "expert" for r in h),
        "best_fidelity": best["fidelity"],
        "eval_steps": sum(sum(t["length"] for t in r["eval_trials"]) for r in h),
        "best_index": distiller.best_index_,
        "best_nodes": best["nodes"],
        "best_depth": best["depth"],
        "best_reward_per_timestep": best["reward_per_timestep"],
    }


def main(argv: Sequence[str] | None = None) -> None:
    """Run both measurements and print them."""
    parser = argparse.ArgumentParser(prog="bench_distill", description=__doc__.splitlines()[0])
    parser.add_argument("--quick", action="store_true", help="100k samples; budget 80, n_cv=4")
    parser.add_argument("--expert", help="SB3 .zip expert (default: the shipped Indoor expert)")
    parser.add_argument("--backend", default="inprocess", choices=("inprocess", "process", "ray"))
    parser.add_argument("--workers", type=int)
    parser.add_argument("--skip-memory", action="store_true")
    parser.add_argument("--skip-timing", action="store_true")
    args = parser.parse_args(list(argv) if argv is not None else None)
    gib = 1024**3
    if not args.skip_memory:
        n = 100_000 if args.quick else 1_000_000
        m = measure_memory(n_samples=n)
        print(f"memory: {m['n_samples']:,} samples x {N_FEATURES} features ({N_BINARY} binary)")
        print(
            f"  dataset {m['dataset_bytes'] / 1e6:.1f} MB = {m['bytes_per_sample']:.1f} B/sample "
            f"(float32 features alone: {m['float32_bytes'] / 1e6:.0f} MB)"
        )
        ok = (
            m["traced_peak_bytes"] <= MEMORY_TARGET_BYTES
            and m["peak_rss_bytes"] <= MEMORY_TARGET_BYTES
        )
        print(
            f"  peak traced {m['traced_peak_bytes'] / gib:.3f} GiB, peak RSS {m['peak_rss_bytes'] / gib:.3f} GiB "
            f"(RSS before {m['rss_before_bytes'] / gib:.3f} GiB); target <= 2 GiB: {'met' if ok else 'MISSED'}"
        )
        print(
            f"  build {m['build_s']:.2f} s; draw {m['draw_shape'][0]:,} rows {m['draw_s'] * 1e3:.1f} ms; "
            f"chunk files {m['disk_bytes'] / 1e6:.1f} MB written in {m['write_s']:.2f} s, "
            f"read in {m['read_s']:.2f} s"
        )
    if not args.skip_timing:
        scale = (
            dict(budget=80, n_eval_episodes=4)
            if args.quick
            else dict(budget=400, n_eval_episodes=20)
        )
        print(
            f"timing: msviper preset (DAgger), budget {scale['budget']} trajectories (M=10), "
            f"n_s=30,000, 128 leaves, n_cv={scale['n_eval_episodes']}, backend {args.backend}; "
            "target <= 10 min"
        )
        t = time_msviper(
            **scale, expert_path=args.expert, backend=args.backend, n_workers=args.workers
        )
        total = t["total_s"]
        other = total - t["rollout_s"] - t["fit_s"] - t["eval_s"]
        print(
            f"  env {t['env']} scenarios {t['scenarios']}: {t['iterations']} iterations in {total:.1f} s"
        )
        for name, key in (
            ("rollouts", "rollout_s"),
            ("fitting", "fit_s"),
            ("evaluation", "eval_s"),
        ):
            print(f"    {name:<11} {t[key]:7.2f} s  {100 * t[key] / total:5.1f}%")
        print(
            f"    {'other':<11} {other:7.2f} s  {100 * other / total:5.1f}%  (setup, selection, labels)"
        )
        fid = t["best_fidelity"]
        print(
            f"  {t['rollout_steps']:,} rollout steps ({t['student_iterations']} of "
            f"{t['iterations']} iterations rolled out by the tree), {t['eval_steps']:,} "
            f"evaluation steps; best iteration {t['best_index']}: {t['best_nodes']} nodes, depth "
            f"{t['best_depth']}, hold-out fidelity {'n/a' if fid is None else f'{fid:.3f}'}, "
            f"reward/ts {t['best_reward_per_timestep']:.3f}; total {total / 60:.1f} min: "
            f"{'met' if total <= 600 else 'MISSED'}"
        )


if __name__ == "__main__":  # pragma: no cover
    main()
