"""Speed of ``MSViper/Terrain-v0`` beside the physics limit: a plain pybullet Husky loop.

All figures use the ``rough`` scenario with seeded actions (half of them full speed ahead, so the
robot crosses the terrain's features; episode resets are part of the timed loops).

* **physics limit**: the same world (pybullet ``DIRECT``, the heightfield of an episode, the
  Husky with the env's URDF, time step and solver iterations) stepped with raw pybullet calls
  only: per control step one ``setJointMotorControlArray`` and the 4 ``stepSimulation`` calls of
  a 0.1 s step, no observation, no reset. What the env can at most reach on this machine.
* **single env**: ``TerrainEnv("rough")`` (with resets; the state includes the 51-ray height
  scan); target >= 1,000 steps/s. The ratio to the physics limit is the env's own overhead.
* **vector env**: :func:`~msviper_gym.envs.terrain.make_terrain_vector_env` with
  ``asynchronous=True`` (Gymnasium's ``AsyncVectorEnv``, one worker process per env) for 1, 2,
  4, ... workers up to the CPU count, env-steps per second; the scaling column divides by
  (workers × the 1-worker rate).

Each timed loop runs ``--repeats`` times (default 3) and the best rate is reported with the
median beside it: on a shared machine the best run is the closest to the code's own speed. The
physics limit and the single env are also given per CPU second of this process
(``time.process_time``), the speed on a core of its own; the load average is printed beside.
Run ``python -m benchmarks terrain [--quick] [--workers N ...]``.
"""

from __future__ import annotations

import argparse
import os
import statistics
import time
from collections.abc import Sequence

import numpy as np
import pybullet

__all__ = ["main"]

SCENARIO = "rough"
SINGLE_TARGET = 1_000.0


def _actions(steps: int, seed: int) -> list[int]:
    rng = np.random.default_rng(seed)
    return [2 if rng.random() < 0.5 else int(rng.integers(15)) for _ in range(steps)]


def physics_limit(steps: int, repeats: int = 3, seed: int = 0) -> tuple[list[float], list[float]]:
    """Control steps per second of a raw pybullet loop over the env's own world, per repeat:
    per wall-clock second and per CPU second of this process."""
    from pybullet_utils.bullet_client import BulletClient

    from msviper_gym.actions import EXPANDED_ACTIONS
    from msviper_gym.envs.terrain import load_scenarios, sample_heightfield
    from msviper_gym.envs.terrain.physics import quiet_c_output, robot_urdf

    s = load_scenarios()
    r, p = s.robot, s.physics
    hf = sample_heightfield(s.get(SCENARIO), np.random.default_rng(seed))
    c = BulletClient(connection_mode=pybullet.DIRECT)
    c.setGravity(0, 0, -p.gravity)
    c.setPhysicsEngineParameter(fixedTimeStep=p.physics_dt, numSolverIterations=p.solver_iterations)
    shape = c.createCollisionShape(
        pybullet.GEOM_HEIGHTFIELD, meshScale=[hf.cell, hf.cell, 1.0], heightfieldData=hf.heights.ravel(),
        numHeightfieldRows=hf.n, numHeightfieldColumns=hf.n,
    )
    offset = 0.5 * float(hf.heights.min() + hf.heights.max())  # Bullet centres a new heightfield
    c.createMultiBody(0, shape, basePosition=[0.0, 0.0, offset])
    with quiet_c_output():
        robot = c.loadURDF(robot_urdf(r.urdf, r.wheel_collision), [0.0, 0.0, 0.25],
                           flags=pybullet.URDF_MERGE_FIXED_LINKS)
    wheels = list(range(c.getNumJoints(robot)))
    side = np.array([1.0, -1.0, 1.0, -1.0])
    vel = EXPANDED_ACTIONS.velocities(r.max_linear, r.max_angular)
    commands = [((vel[a, 0] - side * r.skid * vel[a, 1] * r.track / 2) / r.wheel_radius).tolist()
                for a in range(len(vel))]
    actions = _actions(steps, seed)
    rates, cpu = [], []
    for _ in range(repeats):
        c.resetBasePositionAndOrientation(robot, [0.0, 0.0, 0.25], [0, 0, 0, 1])
        start, start_cpu = time.perf_counter(), time.process_time()
        for a in actions:
            c.setJointMotorControlArray(robot, wheels, pybullet.VELOCITY_CONTROL,
                                        targetVelocities=commands[a], forces=[r.max_wheel_torque] * 4)
            for _ in range(p.substeps):
                c.stepSimulation()
            if a == 3:  # now and then bring it back, as the env's resets do
                c.resetBasePositionAndOrientation(robot, [0.0, 0.0, 0.25], [0, 0, 0, 1])
        rates.append(steps / (time.perf_counter() - start))
        cpu.append(steps / max(time.process_time() - start_cpu, 1e-9))
    c.disconnect()
    return rates, cpu


def single_env_rate(steps: int, repeats: int = 3, seed: int = 0) -> tuple[list[float], list[float], int]:
    """Steps per wall-clock second and per CPU second of one ``TerrainEnv``, per repeat; and
    the episodes of the last repeat."""
    from msviper_gym.envs.terrain import TerrainEnv

    env = TerrainEnv(SCENARIO)
    actions = _actions(steps, seed)
    rates, cpu, episodes = [], [], 0
    for _ in range(repeats):
        env.reset(seed=seed)
        episodes = 0
        start, start_cpu = time.perf_counter(), time.process_time()
        for a in actions:
            _, _, terminated, truncated, _ = env.step(a)
            if terminated or truncated:
                env.reset()
                episodes += 1
        rates.append(steps / (time.perf_counter() - start))
        cpu.append(steps / max(time.process_time() - start_cpu, 1e-9))
    env.close()
    return rates, cpu, episodes


def vector_rate(num_envs: int, steps: int, repeats: int = 3, seed: int = 0) -> list[float]:
    """Env-steps per second of ``num_envs`` workers (``AsyncVectorEnv``, autoreset)."""
    from msviper_gym.envs.terrain import make_terrain_vector_env

    venv = make_terrain_vector_env(num_envs, asynchronous=True, scenario=SCENARIO)  # processes even for 1
    actions = np.array(_actions(steps * num_envs, seed), dtype=np.int64).reshape(steps, num_envs)
    venv.reset(seed=seed)
    for a in actions[: min(20, steps)]:  # warm-up: workers started, first terrain built
        venv.step(a)
    rates = []
    for _ in range(repeats):
        start = time.perf_counter()
        for a in actions:
            venv.step(a)
        rates.append(steps * num_envs / (time.perf_counter() - start))
    venv.close()
    return rates


def _fmt(rates: Sequence[float]) -> str:
    return f"{max(rates):>10,.0f}  (median {statistics.median(rates):,.0f})"


def main(argv: Sequence[str] | None = None) -> None:
    """Print the terrain env's speed beside the physics limit and the scaling over workers."""
    parser = argparse.ArgumentParser(prog="python -m benchmarks terrain")
    parser.add_argument("--quick", action="store_true", help="fewer steps (a smoke run)")
    parser.add_argument("--steps", type=int, default=None, help="steps per timed loop")
    parser.add_argument("--repeats", type=int, default=3)
    parser.add_argument("--workers", type=int, nargs="*", default=None,
                        help="vector sizes to time (default 1, 2, 4, ... up to the CPU count)")
    args, _ = parser.parse_known_args(argv)
    steps = args.steps or (300 if args.quick else 3000)
    cores = os.cpu_count() or 1
    workers = args.workers or [n for n in (1, 2, 4, 8, 16, 32, 64) if n <= cores]

    limit, limit_cpu = physics_limit(steps, args.repeats)
    single, single_cpu, episodes = single_env_rate(steps, args.repeats)
    verdict = "PASS" if max(single) >= SINGLE_TARGET else "SHORT"
    verdict_cpu = "PASS" if max(single_cpu) >= SINGLE_TARGET else "SHORT"
    load = os.getloadavg()[0] if hasattr(os, "getloadavg") else float("nan")
    print(f"terrain env, scenario {SCENARIO!r}, {steps} steps x {args.repeats} repeats, {cores} CPUs, "
          f"load average {load:.1f}")
    print(f"  physics limit (raw pybullet Husky loop)  {_fmt(limit)} control steps/s;  "
          f"per CPU second {_fmt(limit_cpu)}")
    print(f"  single TerrainEnv                        {_fmt(single)} steps/s  "
          f"[{verdict}: target >= {SINGLE_TARGET:,.0f}; {episodes} episodes; "
          f"{max(single) / max(limit):.0%} of the physics limit]")
    print(f"  single TerrainEnv per CPU second         {_fmt(single_cpu)} steps/s  "
          f"[{verdict_cpu}; {max(single_cpu) / max(limit_cpu):.0%} of the physics limit's]")
    base = None
    vec_steps = max(50, steps // 4)
    for n in workers:
        rates = vector_rate(n, vec_steps, args.repeats)
        base = base or max(rates)
        print(f"  AsyncVectorEnv x {n:<3}                    {_fmt(rates)} env-steps/s  "
              f"(scaling {max(rates) / (n * base):.0%})")


if __name__ == "__main__":
    main()
