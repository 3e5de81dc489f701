"""The reaper that makes a local Ray instance die with the process that started it: what it
stops (the watched processes and their descendants, also those started later, also one that
ignores SIGTERM), what it never touches (other processes, a reused pid), and a ``kill -9`` of a
Ray-backend ``msviper distill`` that leaves no process of its Ray session behind."""

from __future__ import annotations

import contextlib
import os
import signal
import subprocess
import sys
import textwrap
import time
from pathlib import Path

import pytest

from msviper_gym.rollouts import _ray_reaper
from msviper_gym.rollouts._ray_reaper import GRACE_S, POLL_S, children, start_time

pytestmark = pytest.mark.skipif(not os.path.isdir("/proc/self"), reason="the reaper reads /proc")

ROOT = Path(__file__).resolve().parents[2]

# The owner (standing in for a driver that ran ray.init) starts a "node" process that ignores
# SIGTERM and, a moment later, a child of its own; and a bystander it does not hand over.
# It starts the reaper over the node only, prints the pids, and sleeps.
OWNER = textwrap.dedent(
    """
    import importlib.util, subprocess, sys, time
    spec = importlib.util.spec_from_file_location("reaper", sys.argv[1])
    reaper = importlib.util.module_from_spec(spec)
    spec.loader.exec_module(reaper)
    node_code = (
        "import signal, subprocess, sys, time\\n"
        "signal.signal(signal.SIGTERM, signal.SIG_IGN)\\n"
        "time.sleep(0.8)\\n"
        "kid = subprocess.Popen([sys.executable, '-c', 'import time; time.sleep(600)'])\\n"
        "print(kid.pid, flush=True)\\n"
        "time.sleep(600)\\n"
    )
    bystander = subprocess.Popen([sys.executable, "-c", "import time; time.sleep(600)"])
    node = subprocess.Popen([sys.executable, "-c", node_code], stdout=subprocess.PIPE, text=True)
    w = reaper.start({(node.pid, reaper.start_time(node.pid))})
    print(w.pid, bystander.pid, node.pid, flush=True)
    print(node.stdout.readline().strip(), flush=True)
    if sys.argv[2] == "close":
        w.stdin.close()
        w.wait()
        print("closed", flush=True)
    time.sleep(600)
    """
)


def alive(pid: int, started: int | None) -> bool:
    return started is not None and start_time(pid) == started


def wait_gone(procs: dict[int, int | None], timeout: float) -> set[int]:
    """The pids of ``procs`` still alive after up to ``timeout`` seconds."""
    deadline = time.monotonic() + timeout
    while True:
        left = {p for p, t in procs.items() if alive(p, t)}
        if not left or time.monotonic() > deadline:
            return left
        time.sleep(0.1)


def kill(pid: int) -> None:
    with contextlib.suppress(OSError):
        os.kill(pid, signal.SIGKILL)


@pytest.mark.parametrize("how", ["kill -9 of the owner", "owner closes the pipe"])
def test_the_watched_processes_and_their_later_children_are_stopped(tmp_path, how) -> None:
    script = tmp_path / "owner.py"
    script.write_text(OWNER)
    mode = "close" if how == "owner closes the pipe" else "wait"
    owner = subprocess.Popen(
        [sys.executable, str(script), _ray_reaper.__file__, mode], stdout=subprocess.PIPE,
        text=True,
    )
    pids: list[int] = []
    try:
        reaper, bystander, node = (int(x) for x in owner.stdout.readline().split())
        kid = int(owner.stdout.readline())
        pids = [reaper, bystander, node, kid]
        started = {p: start_time(p) for p in pids}
        assert all(started.values()), started
        if mode == "close":
            assert owner.stdout.readline().strip() == "closed"
        else:
            time.sleep(3 * POLL_S)  # the reaper has seen the node's later child
            owner.kill()
            owner.wait()
        # the node ignores SIGTERM, so it goes only with the SIGKILL after the grace period
        left = wait_gone({p: started[p] for p in (node, kid, reaper)}, GRACE_S + 10)
        assert not left, f"still alive: {left}"
        assert alive(bystander, started[bystander]), "a process it was not given was stopped"
    finally:
        for p in pids:
            kill(p)
        owner.kill()
        owner.wait()


def test_a_reused_pid_is_never_signalled() -> None:
    proc = subprocess.Popen([sys.executable, "-c", "import time; time.sleep(600)"])
    try:
        t = start_time(proc.pid)
        assert t is not None
        _ray_reaper._signal([(proc.pid, t + 1)], signal.SIGKILL)  # same pid, another start time
        time.sleep(0.2)
        assert proc.poll() is None
        _ray_reaper._signal([(proc.pid, t)], signal.SIGKILL)
        assert proc.wait(timeout=10) == -signal.SIGKILL
    finally:
        proc.kill()
        proc.wait()


def test_nothing_to_watch_starts_no_reaper() -> None:
    assert _ray_reaper.start([]) is None


def descendants(pid: int) -> dict[int, int]:
    """``{pid: start time}`` of every live descendant of ``pid``."""
    out: dict[int, int] = {}
    todo = [pid]
    while todo:
        for p, t in children(todo.pop()):
            out[p] = t
            todo.append(p)
    return out


def agents_up(procs: dict[int, int]) -> bool:
    names = set()
    for p in procs:
        with contextlib.suppress(OSError):
            names.add(Path(f"/proc/{p}/cmdline").read_bytes().split(b"\0")[0].decode())
    return any("raylet" in n for n in names) and any("Agent" in n for n in names)


@pytest.mark.slow
def test_kill_9_of_a_ray_backend_distill_leaves_no_ray_process(tmp_path: Path) -> None:
    pytest.importorskip("ray")
    msviper = Path(sys.executable).with_name("msviper")
    cmd = [
        str(msviper), "distill", "--env", "MSViper/Indoor-v0",
        "--expert", str(ROOT / "experts" / "indoor" / "expert.zip"), "--out", str(tmp_path / "run"),
        "--scenarios", "empty", "--n-iter", "50", "--trajectories", "2", "--length", "50",
        "--sample-size", "200", "--eval-episodes", "1", "--backend", "ray", "--workers", "1",
        "--quiet",
    ]  # fmt: skip
    env = {k: v for k, v in os.environ.items() if k != "RAY_ADDRESS"}  # a local Ray
    env["OMP_NUM_THREADS"] = "1"
    log = (tmp_path / "distill.log").open("w")
    driver = subprocess.Popen(cmd, stdout=log, stderr=subprocess.STDOUT, env=env)
    seen: dict[int, int] = {}
    try:
        deadline = time.monotonic() + 240
        while time.monotonic() < deadline and driver.poll() is None:
            seen.update(descendants(driver.pid))
            if agents_up(seen) and (tmp_path / "run" / "trees").is_dir() and any(
                (tmp_path / "run" / "trees").iterdir()
            ):
                break
            time.sleep(0.5)
        assert driver.poll() is None, (tmp_path / "distill.log").read_text()[-2000:]
        assert agents_up(seen), "Ray's agents never started"
        time.sleep(1.0)
        seen.update(descendants(driver.pid))
        os.kill(driver.pid, signal.SIGKILL)
        driver.wait()
        left = wait_gone(dict(seen), 20)
        names = {p: Path(f"/proc/{p}/cmdline").read_bytes()[:80] for p in left}
        assert not left, f"processes of the killed run's Ray still alive: {names}"
    finally:
        driver.kill()
        driver.wait()
        log.close()
        for p, t in seen.items():
            if alive(p, t):
                kill(p)


@pytest.mark.slow
def test_an_engine_that_started_ray_leaves_nothing_running_after_close() -> None:
    ray = pytest.importorskip("ray")
    from msviper_gym.rollouts import GymEnvFactory, RolloutEngine
    from msviper_gym.rollouts.actors import as_actor

    if ray.is_initialized():  # pragma: no cover - another test left one running
        ray.shutdown()
    before = descendants(os.getpid())
    factory = GymEnvFactory("CartPole-v1", scenarios={"s": {"max_episode_steps": 20}},
                            vectorization="none")  # fmt: skip
    with RolloutEngine("ray", 1) as engine:
        episodes = engine.run(as_actor(lambda obs: (obs[:, 2] > 0).astype(int)), factory, "s",
                              [0, 1], 20, env_seed=0)  # fmt: skip
        reaper = engine._ray_reaper
        assert reaper is not None and reaper.poll() is None
        ours = {p: t for p, t in descendants(os.getpid()).items() if p not in before}
        assert reaper.pid in ours and len(ours) > 2
    assert len(episodes) == 2
    assert reaper.returncode == 0
    left = wait_gone(ours, 20)
    assert not left, f"still alive after close: {left}"
