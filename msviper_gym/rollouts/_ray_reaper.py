"""Fate-sharing for the local Ray instance a rollout engine starts: a small watchdog process.

``ray.init()`` without an address starts Ray's node processes (GCS, raylet, monitors) as
children of this process, and on Linux they die with it (Ray starts them with
``PR_SET_PDEATHSIG``). The raylet's own children do not: the dashboard agent and the runtime-env
agent notice that the raylet is gone, then try to report it to the dead GCS and wait for its
60 s request timeout, and the worker processes may linger too. After a ``kill -9`` of a
Ray-backend ``msviper distill`` they outlived it by about a minute.

:func:`start` (called by :class:`~msviper_gym.rollouts.RolloutEngine` right after it started a
local Ray) runs this file as a separate process, in a session of its own (so a terminal's
Ctrl-C or a ``kill`` of the process group does not reach it), with only the standard library.
It is given this process and the processes Ray just started (pid and start time, so a reused pid is never
touched) and, twice a second, adds their descendants to what it watches (read from
``/proc``). Its stdin is a pipe from this process: when the pipe closes, because the engine
shut Ray down or because this process died (or when this process is seen dead), it sends ``SIGTERM`` to every watched process still
alive, ``SIGKILL`` to those left after a grace period, and exits. It never touches a process
this engine did not start: connecting to a running Ray cluster starts no watchdog.

Only on Linux (it reads ``/proc``); elsewhere :func:`start` returns ``None`` and, after a
``kill -9``, ``ray stop`` cleans up.
"""

from __future__ import annotations

import contextlib
import os
import select
import signal
import subprocess
import sys
import time
from collections.abc import Iterable

__all__ = ["GRACE_S", "POLL_S", "children", "start", "start_time"]

#: Seconds between two looks for new descendants of the watched processes.
POLL_S = 0.5
#: Seconds between ``SIGTERM`` and ``SIGKILL``.
GRACE_S = 2.0

Proc = tuple[int, int]  # (pid, start time in clock ticks since boot)


def _stat(pid: int) -> tuple[int, int] | None:
    """``(ppid, start time)`` of ``pid`` from ``/proc/PID/stat``, ``None`` if it is gone."""
    try:
        with open(f"/proc/{pid}/stat", "rb") as f:
            data = f.read()
    except OSError:
        return None
    fields = data[data.rfind(b")") + 2 :].split()  # the command name may hold spaces and ')'
    try:
        if fields[0] == b"Z":  # a zombie has exited; only its parent's wait is missing
            return None
        return int(fields[1]), int(fields[19])
    except (IndexError, ValueError):  # pragma: no cover - a malformed stat line
        return None


def start_time(pid: int) -> int | None:
    """The start time of ``pid`` (``None`` if it is gone): with the pid, it names one process."""
    st = _stat(pid)
    return None if st is None else st[1]


def _table() -> dict[int, tuple[int, int]]:
    """Every live process: ``{pid: (ppid, start time)}``."""
    out: dict[int, tuple[int, int]] = {}
    for name in os.listdir("/proc"):
        if name.isdigit():
            st = _stat(int(name))
            if st is not None:
                out[int(name)] = st
    return out


def children(pid: int) -> set[Proc]:
    """The live children of ``pid`` (none where there is no ``/proc``)."""
    if not os.path.isdir("/proc/self"):
        return set()
    return {(p, st[1]) for p, st in _table().items() if st[0] == pid}


def _alive(procs: Iterable[Proc]) -> set[Proc]:
    return {(p, t) for p, t in procs if start_time(p) == t}


def _grow(watched: set[Proc]) -> set[Proc]:
    """``watched`` (those still alive) and all their live descendants."""
    table = _table()
    out = {(p, t) for p, t in watched if table.get(p, (0, -1))[1] == t}
    kids: dict[int, list[Proc]] = {}
    for p, (ppid, t) in table.items():
        kids.setdefault(ppid, []).append((p, t))
    todo = [p for p, _ in out]
    while todo:
        for child in kids.get(todo.pop(), ()):
            if child not in out and child[0] != os.getpid():
                out.add(child)
                todo.append(child[0])
    return out


def _signal(procs: Iterable[Proc], sig: int) -> None:
    for p, t in procs:
        if start_time(p) == t:  # re-checked right before: never a reused pid
            with contextlib.suppress(OSError):
                os.kill(p, sig)


def _reap(watched: set[Proc]) -> None:
    watched = _grow(watched)
    _signal(watched, signal.SIGTERM)
    deadline = time.monotonic() + GRACE_S
    while time.monotonic() < deadline:
        watched = _alive(watched)
        if not watched:
            return
        time.sleep(0.05)
    _signal(watched, signal.SIGKILL)


def main(argv: list[str]) -> int:
    """``python _ray_reaper.py OWNER_PID:START PID:START ...``: watch the processes after the
    owner's (see the module docs); the owner is the process whose death or closed pipe ends it."""
    for sig in (signal.SIGINT, signal.SIGHUP, signal.SIGPIPE):
        signal.signal(sig, signal.SIG_IGN)
    procs = [(int(a), int(b)) for a, _, b in (arg.partition(":") for arg in argv)]
    owner, watched = procs[0], set(procs[1:])
    while True:
        watched = _grow(watched)
        readable, _, _ = select.select([0], [], [], POLL_S)
        # EOF: the engine closed, or its process died; a forked child of it may still hold the
        # pipe open, so the owner's death counts too
        if (readable and not os.read(0, 4096)) or not _alive([owner]):
            _reap(watched)
            return 0


def start(roots: Iterable[Proc]) -> subprocess.Popen[bytes] | None:
    """Start the watchdog over ``roots`` and return it (close its ``stdin`` to end it), or
    ``None`` where there is nothing to watch or no ``/proc``."""
    roots = sorted(set(roots))
    if not roots or not os.path.isdir("/proc/self"):
        return None
    me = os.getpid()
    owner = (me, start_time(me))
    args = [f"{p}:{t}" for p, t in [owner, *roots]]
    return subprocess.Popen(
        [sys.executable, "-I", os.path.abspath(__file__), *args],
        stdin=subprocess.PIPE,
        stdout=subprocess.DEVNULL,
        stderr=subprocess.DEVNULL,
        start_new_session=True,
        close_fds=True,
    )


if __name__ == "__main__":
    sys.exit(main(sys.argv[1:]))
