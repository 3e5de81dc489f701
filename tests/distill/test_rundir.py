"""The run directory: layout, pinned settings, crash left-overs and damaged files on resume."""

from __future__ import annotations

import json
from pathlib import Path

import numpy as np
import pytest

from msviper_gym.distill import Chunk, ConfigMismatchError, CorruptRunError, Distiller
from msviper_gym.rollouts import GymEnvFactory
from msviper_gym.tree import DecisionTree

SETTINGS = dict(
    scenarios=["short", "long"],
    n_iter=2,
    n_trajectories=2,
    trajectory_length=30,
    sample_size=50,
    n_eval_episodes=2,
    max_depth=3,
    seed=8,
)
TIMES = ("rollout_time", "fit_time", "eval_time", "wall_time")


def balance(obs: np.ndarray) -> np.ndarray:
    return (obs[:, 2] + 0.5 * obs[:, 3] > 0).astype(int)


def factory() -> GymEnvFactory:
    return GymEnvFactory(
        "CartPole-v1",
        scenarios={"short": {"max_episode_steps": 30}, "long": {"max_episode_steps": 60}},
        vectorization="none",
    )


def run(path: Path, resume: bool = False, **changes) -> Distiller:
    return Distiller(**{**SETTINGS, **changes}, run_dir=str(path)).fit(
        balance, factory(), resume=resume
    )


def strip(history):
    return [{k: v for k, v in row.items() if k not in TIMES} for row in history]


@pytest.fixture()
def finished(tmp_path: Path) -> tuple[Path, Distiller]:
    path = tmp_path / "run"
    return path, run(path)


def test_layout_of_a_finished_run(finished) -> None:
    path, d = finished
    names = sorted(p.name for p in path.iterdir())
    assert names == [
        "best_tree.json",
        "config.json",
        "data",
        "history.jsonl",
        "manifest.json",
        "result.json",
        "trees",
    ]
    assert sorted(p.name for p in (path / "data").iterdir()) == [
        f"iter_0000{i}.npz" for i in range(4)
    ]
    assert sorted(p.name for p in (path / "trees").iterdir()) == [
        f"iter_0000{i}.json" for i in range(4)
    ]
    lines = (path / "history.jsonl").read_text().splitlines()
    assert strip([json.loads(x) for x in lines]) == strip(d.history_)
    manifest = json.loads((path / "manifest.json").read_text())
    assert [e["n_samples"] for e in manifest["iterations"]] == [
        r["new_samples"] for r in d.history_
    ]
    config = json.loads((path / "config.json").read_text())["settings"]
    assert config["n_iter"] == 2 and config["resolved_scenarios"] == ["short", "long"]
    assert "verbose" not in config and "run_dir" not in config
    best = DecisionTree.load(path / "best_tree.json")
    assert best.to_dict() == d.tree_.to_dict()
    chunk = Chunk.load(path / "data" / "iter_00001.npz")
    assert chunk.meta["iteration"] == 1 and chunk.meta["scenario"] == "short"
    np.testing.assert_array_equal(chunk.labels, balance(chunk.obs()))
    assert json.loads((path / "result.json").read_text())["best_index"] == d.best_index_


def test_resume_with_other_settings_is_refused(finished) -> None:
    path, _ = finished
    with pytest.raises(ConfigMismatchError, match=r"n_trajectories: run has 2, now 3"):
        run(path, resume=True, n_trajectories=3)
    with pytest.raises(ConfigMismatchError, match="resolved_scenarios"):
        run(path, resume=True, scenarios=["short"])


def test_crash_left_overs_are_cleaned_and_the_run_completes(finished) -> None:
    path, full = finished
    # Make the directory look like a run killed while committing iteration 3: the chunk, the tree
    # and the history line were written, the manifest was not; plus temporary files.
    manifest = json.loads((path / "manifest.json").read_text())
    manifest["iterations"] = manifest["iterations"][:3]
    (path / "manifest.json").write_text(json.dumps(manifest))
    (path / "data" / "iter_00004.npz.tmp").write_bytes(b"half a chunk")
    (path / "trees" / ".tree-abc.json.tmp").write_text("{")
    with open(path / "history.jsonl", "a") as fh:
        fh.write('{"iteration": 4, "trunc')
    (path / "best_tree.json").unlink()
    resumed = run(path, resume=True)
    assert strip(resumed.history_) == strip(full.history_)
    assert [t.to_dict() for t in resumed.candidates_] == [t.to_dict() for t in full.candidates_]
    assert not list(path.rglob("*.tmp"))
    assert len((path / "history.jsonl").read_text().splitlines()) == 4
    assert (path / "best_tree.json").exists()


def test_resume_without_any_commit_starts_fresh(tmp_path) -> None:
    path = tmp_path / "run"
    full = run(tmp_path / "other")
    path.mkdir()
    (path / "data").mkdir()
    (path / "data" / "iter_00000.npz.tmp").write_bytes(b"x")
    assert strip(run(path, resume=True).history_) == strip(full.history_)


@pytest.mark.parametrize(
    "damage, match",
    [
        (lambda p: (p / "config.json").write_text("{not json"), "config.json"),
        (lambda p: (p / "manifest.json").write_text('{"iterations": 3}'), "manifest.json"),
        (lambda p: (p / "data" / "iter_00001.npz").write_bytes(b"garbage"), "iter_00001.npz"),
        (lambda p: (p / "trees" / "iter_00002.json").unlink(), "iter_00002.json"),
        (lambda p: (p / "history.jsonl").write_text('{"a": 1}\nnot json\n'), "history.jsonl"),
        (lambda p: (p / "history.jsonl").write_text('{"a": 1}\n'), "history.jsonl"),
    ],
)
def test_damaged_files_are_named(finished, damage, match: str) -> None:
    path, _ = finished
    damage(path)
    with pytest.raises(CorruptRunError, match=match):
        run(path, resume=True)


def test_a_chunk_changed_in_place_fails_its_checksum(finished) -> None:
    path, _ = finished
    chunk = Chunk.load(path / "data" / "iter_00000.npz")
    chunk.columns["labels"][:] = 0
    chunk.save(path / "data" / "iter_00000.npz")  # a valid chunk, but not the committed one
    with pytest.raises(CorruptRunError, match=r"iter_00000\.npz: checksum"):
        run(path, resume=True)
