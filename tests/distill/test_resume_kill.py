"""A distillation killed with SIGKILL resumes and ends exactly where an uninterrupted run ends."""

from __future__ import annotations

import json
import os
import signal
import subprocess
import sys
import textwrap
import time
from pathlib import Path

import numpy as np
import pytest

from msviper_gym.distill import Chunk
from msviper_gym.tree import DecisionTree

SCRIPT = textwrap.dedent(
    """
    import sys
    import time

    import gymnasium as gym
    import numpy as np

    from msviper_gym.distill import Distiller


    def balance(obs):
        return (obs[:, 2] + 0.5 * obs[:, 3] > 0).astype(int)


    class Slow(gym.Wrapper):
        # 2 ms per step, so that the run lasts long enough to be killed part-way
        def step(self, action):
            time.sleep(0.002)
            return self.env.step(action)


    class Factory:
        def __call__(self, scenario, seed):
            steps = {"short": 30, "long": 60}[scenario]
            return Slow(gym.make("CartPole-v1", max_episode_steps=steps))

        def describe(self):
            return "slow CartPole short/long"


    if __name__ == "__main__":
        run_dir, mode = sys.argv[1], sys.argv[2]
        Distiller(
            scenarios=["short", "long"], n_iter=3, n_trajectories=3, trajectory_length=60,
            sample_size=80, n_eval_episodes=2, max_depth=4, seed=11, run_dir=run_dir,
        ).fit(balance, Factory(), resume=mode == "resume")
        print("finished")
    """
)
TIMES = ("rollout_time", "fit_time", "eval_time", "wall_time")


def committed(run_dir: Path) -> int:
    try:
        return len(json.loads((run_dir / "manifest.json").read_text())["iterations"])
    except (OSError, ValueError, KeyError):
        return 0


def start(script: Path, run_dir: Path, mode: str) -> subprocess.Popen:
    return subprocess.Popen(
        [sys.executable, str(script), str(run_dir), mode],
        stdout=subprocess.PIPE,
        stderr=subprocess.PIPE,
        text=True,
    )


def kill_after(
    proc: subprocess.Popen,
    run_dir: Path,
    n_committed: int,
    delay: float = 0.0,
    timeout: float = 120,
) -> None:
    """SIGKILL ``proc`` ``delay`` seconds after ``n_committed`` iterations are committed."""
    deadline = time.monotonic() + timeout
    while committed(run_dir) < n_committed:
        if proc.poll() is not None:
            _out, err = proc.communicate()
            pytest.fail(
                f"the run ended before it could be killed (rc={proc.returncode}): {err[-2000:]}"
            )
        if time.monotonic() > deadline:
            proc.kill()
            pytest.fail("the run did not commit in time")
        time.sleep(0.005)
    time.sleep(delay)
    os.kill(proc.pid, signal.SIGKILL)
    proc.communicate()
    assert proc.returncode == -signal.SIGKILL


def finish(proc: subprocess.Popen) -> None:
    out, err = proc.communicate(timeout=300)
    assert proc.returncode == 0, err[-3000:]
    assert "finished" in out


def history(run_dir: Path) -> list[dict]:
    rows = [json.loads(x) for x in (run_dir / "history.jsonl").read_text().splitlines()]
    return [{k: v for k, v in r.items() if k not in TIMES} for r in rows]


@pytest.mark.slow
def test_sigkilled_run_resumes_to_the_uninterrupted_result(tmp_path: Path) -> None:
    script = tmp_path / "distill_script.py"
    script.write_text(SCRIPT)
    killed, reference = tmp_path / "killed", tmp_path / "reference"

    proc = start(script, killed, "fresh")
    kill_after(proc, killed, 1)  # killed right after the first iteration is on disk
    n_first = committed(killed)
    assert 1 <= n_first < 6 and not (killed / "result.json").exists()

    proc = start(script, killed, "resume")
    # killed again, in the middle of a later iteration (collecting, fitting or committing)
    kill_after(proc, killed, n_first + 1, delay=0.2)
    assert committed(killed) < 6 and not (killed / "result.json").exists()

    finish(start(script, killed, "resume"))
    finish(start(script, reference, "fresh"))

    assert history(killed) == history(reference)
    assert committed(killed) == committed(reference) == 6
    for i in range(6):
        a = Chunk.load(killed / "data" / f"iter_{i:05d}.npz")
        b = Chunk.load(reference / "data" / f"iter_{i:05d}.npz")
        np.testing.assert_array_equal(a.obs(), b.obs())
        for name in a.columns:
            np.testing.assert_array_equal(a.columns[name], b.columns[name])
        ta = DecisionTree.load(killed / "trees" / f"iter_{i:05d}.json")
        tb = DecisionTree.load(reference / "trees" / f"iter_{i:05d}.json")
        assert ta.to_dict() == tb.to_dict()
    best_a = DecisionTree.load(killed / "best_tree.json").to_dict()
    assert best_a == DecisionTree.load(reference / "best_tree.json").to_dict()
    result_a = json.loads((killed / "result.json").read_text())
    result_b = json.loads((reference / "result.json").read_text())
    assert result_a["best_index"] == result_b["best_index"]
    assert not list(killed.rglob("*.tmp"))
