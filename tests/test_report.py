"""The report writer on synthetic data: cells, tables, JSON/CSV, plots, trajectories, trees."""

from __future__ import annotations

import csv
import json
import math
from dataclasses import dataclass
from pathlib import Path

import gymnasium as gym
import numpy as np
import pytest
from PIL import Image

import msviper_gym  # noqa: F401  (registers the envs)
from msviper_gym.errors import MsviperError
from msviper_gym.experts import as_expert
from msviper_gym.report import (
    ReportError,
    fmt,
    fmt_mean_std,
    frame_extent,
    markdown_table,
    plot_learning_curves,
    plot_trajectories,
    plot_trajectory,
    prepare_output_dir,
    record_trajectory,
    to_jsonable,
    write_csv,
    write_json,
    write_tree_files,
)
from msviper_gym.tree import DecisionTree

ENV = "MSViper/Indoor-v0"
GOAL_ANGLE = 211  # feature index of the goal angle in the 213-feature observation


def steer(obs: np.ndarray) -> np.ndarray:
    """A batched goal-seeking policy: turn toward the goal, else drive forward."""
    angle = obs[:, GOAL_ANGLE]
    return np.where(angle > 0.3, 4, np.where(angle < -0.3, 0, 2))


def parse_table(text: str) -> tuple[list[str], list[list[str]]]:
    """The header and body rows of the first Markdown table in ``text``."""
    rows = [line for line in text.splitlines() if line.startswith("|")]
    cells = [[c.strip() for c in line.strip().strip("|").split(" | ")] for line in rows]
    return cells[0], cells[2:]


def assert_png(path: Path, min_side: int = 100) -> None:
    assert path.is_file() and path.stat().st_size > 5_000
    with Image.open(path) as img:
        img.verify()
    with Image.open(path) as img:
        assert img.format == "PNG" and min(img.size) >= min_side
        colours = img.convert("RGB").getcolors(maxcolors=1 << 20)
        assert colours is None or len(colours) > 10  # None: more colours than counted


# ---------------------------------------------------------------------------- cells and tables
def test_fmt_formats_each_kind_and_marks_missing_values() -> None:
    assert fmt(0.123456) == "0.123"
    assert fmt(0.5, digits=1) == "0.5"
    assert fmt(0.4567, "percent") == "45.7%"
    assert fmt(1234.6, "int") == "1235"
    assert fmt("crowd", "text") == "crowd"
    assert fmt(None) == fmt(float("nan")) == fmt(None, "percent") == "n/a"
    with pytest.raises(ReportError, match="unknown cell kind"):
        fmt(1.0, "money")


def test_fmt_mean_std_uses_the_sample_std_and_skips_missing_values() -> None:
    assert fmt_mean_std([0.1, 0.3]) == f"0.200 ± {np.std([0.1, 0.3], ddof=1):.3f}"
    assert fmt_mean_std([0.25, None]) == "0.250"
    assert fmt_mean_std([]) == fmt_mean_std([None]) == "n/a"
    assert fmt_mean_std([400, 420], "int") == "410 ± 14"
    assert fmt_mean_std([0.5, 1.0], "percent") == "75.0% ± 35.4%"


def test_markdown_table_round_trips_through_a_parser() -> None:
    text = markdown_table(["policy", "reward/ts"], [["Expert NN", "0.290"], ["a|b", 3]])
    header, body = parse_table(text)
    assert header == ["policy", "reward/ts"]
    assert body == [["Expert NN", "0.290"], ["a\\|b", "3"]]
    assert text.splitlines()[1] == "| :--- | ---: |"
    centred = markdown_table(["a", "b"], [[1, 2]], align=["c", "l"])
    assert centred.splitlines()[1] == "| :---: | :--- |"


def test_markdown_table_rejects_ragged_rows_and_bad_alignment() -> None:
    with pytest.raises(ReportError, match="row 1 has 1 cells; the table has 2 columns"):
        markdown_table(["a", "b"], [[1, 2], [3]])
    with pytest.raises(ReportError, match="alignment"):
        markdown_table(["a"], [[1]], align=["x"])
    with pytest.raises(ReportError):
        markdown_table([], [])


# ---------------------------------------------------------------------------- data files
@dataclass
class _Record:
    name: str
    values: tuple[float, ...]


def test_json_output_is_strict_and_converts_numpy_paths_and_dataclasses(tmp_path: Path) -> None:
    data = {
        "int": np.int64(3),
        "float": np.float32(0.5),
        "nan": float("nan"),
        "inf": np.inf,
        "bool": np.bool_(True),
        "array": np.arange(3),
        "path": tmp_path / "x",
        "record": _Record("a", (1.0, 2.0)),
        7: {"set": {1}},
    }
    path = write_json(tmp_path / "sub" / "data.json", data)

    def no_constants(name: str) -> None:
        raise AssertionError(f"non-strict JSON constant {name}")

    loaded = json.loads(path.read_text(), parse_constant=no_constants)
    assert loaded == {
        "int": 3,
        "float": 0.5,
        "nan": None,
        "inf": None,
        "bool": True,
        "array": [0, 1, 2],
        "path": str(tmp_path / "x"),
        "record": {"name": "a", "values": [1.0, 2.0]},
        "7": {"set": [1]},
    }
    assert to_jsonable(object()).startswith("<object")


def test_csv_has_a_header_and_empty_cells_for_none(tmp_path: Path) -> None:
    path = write_csv(tmp_path / "d.csv", ["a", "b"], [[1, None], [np.float64(0.5), "x"]])
    with path.open() as handle:
        assert list(csv.reader(handle)) == [["a", "b"], ["1", ""], ["0.5", "x"]]


def test_output_dir_is_new_or_empty_and_defaults_under_reports(tmp_path: Path, monkeypatch) -> None:
    monkeypatch.chdir(tmp_path)
    first = prepare_output_dir(None, prefix="demo")
    assert first.parent == Path("reports") and first.name.startswith("demo-") and first.is_dir()
    (first / "README.md").write_text("x")
    second = prepare_output_dir(None, prefix="demo")
    assert second != first  # a second report in the same second gets its own folder
    with pytest.raises(ReportError, match="exists and is not empty") as info:
        prepare_output_dir(first)
    assert isinstance(info.value, MsviperError)
    assert prepare_output_dir(tmp_path / "empty") == tmp_path / "empty"


# ---------------------------------------------------------------------------- trees
def test_tree_files_hold_the_same_tree(tmp_path: Path) -> None:
    from sklearn.tree import DecisionTreeClassifier

    rng = np.random.default_rng(0)
    X = rng.random((300, 4)).astype(np.float32)
    y = (X[:, 0] > 0.5).astype(int) + 2 * (X[:, 2] > 0.3).astype(int)
    clf = DecisionTreeClassifier(max_depth=4, random_state=0).fit(X, y)
    tree = DecisionTree.from_sklearn(clf, feature_names=["a", "b", "c", "d"])
    paths = write_tree_files(tree, tmp_path / "trees", "t")
    assert set(paths) == {"text", "dot", "json"}
    loaded = DecisionTree.load(paths["json"])
    np.testing.assert_array_equal(loaded.predict(X), tree.predict(X))
    np.testing.assert_array_equal(loaded.predict(X), clf.predict(X))
    text = paths["text"].read_text()
    assert text.startswith("|--- ") and "samples" in text and " a <= " in text.splitlines()[0]
    assert paths["dot"].read_text().startswith('digraph "t" {')


# ---------------------------------------------------------------------------- plots
def _history(scenarios: list[str], per_stage: int, grow: float, seed: int) -> list[dict]:
    rng = np.random.default_rng(seed)
    rows, samples = [], 0
    for scenario in scenarios:
        for _ in range(per_stage):
            samples += int(rng.integers(800, 1200))
            rows.append(
                {
                    "scenario": scenario,
                    "samples": samples,
                    "nodes": int(grow * samples**0.8),
                    "reward_per_timestep": float(rng.normal(0.1, 0.05)),
                }
            )
    return rows


def test_learning_curves_plot_one_or_several_seeds(tmp_path: Path) -> None:
    ms = [_history(["empty", "static", "crowd"], 3, 0.5, s) for s in range(3)]
    ss = [_history(["crowd"], 3, 0.9, 10 + s) for s in range(3)]
    many = plot_learning_curves(
        {"SSVIPER": ss, "MSVIPER": ms},
        tmp_path / "many.png",
        selected={"SSVIPER": [2, 1, 0], "MSVIPER": [8, 8, 8]},
    )
    assert_png(many, 400)
    one = plot_learning_curves({"MSVIPER": ms[:1]}, tmp_path / "plots" / "one.png")
    assert_png(one, 400)
    with pytest.raises(ReportError):
        plot_learning_curves({}, tmp_path / "none.png")


# ---------------------------------------------------------------------------- trajectories
def test_frame_extent_maps_world_points_onto_the_env_frame() -> None:
    env = gym.make(
        ENV, scenario="crowd", render_mode="rgb_array", render_beams=False, render_size=320
    )
    try:
        env.reset(seed=5)
        frame = env.render()
        world = env.unwrapped.world
    finally:
        env.close()
    left, right, bottom, top = frame_extent(world.room, frame.shape[0])
    size = frame.shape[0]

    def pixel(x: float, y: float) -> tuple[int, ...]:
        col = int((x - left) / (right - left) * size)
        row = int((top - y) / (top - bottom) * size)
        return tuple(int(v) for v in frame[row, col])

    x, y, heading = world.robot
    side = heading + math.pi / 2  # beside the centre: off the white heading tick
    assert pixel(x + 0.1 * math.cos(side), y + 0.1 * math.sin(side)) == (40, 90, 220)  # robot
    assert pixel(world.room[0] / 2, -0.03) == (60, 60, 60) or pixel(world.room[0] / 2, 0.0) == (
        60,
        60,
        60,
    )  # the bottom wall lies on y = 0


@pytest.fixture(scope="module")
def trajectory():
    return record_trajectory(
        as_expert(steer),
        ENV,
        "pedestrians",
        7,
        name="expert",
        max_steps=40,
        n_frames=3,
        render_size=200,
    )


def test_record_trajectory_keeps_the_path_and_frames(trajectory) -> None:
    t = trajectory
    assert 1 <= t.steps <= 40 and t.poses.shape == (t.steps + 1, 3)
    assert t.peds is not None and t.peds.shape[0] == t.steps + 1
    assert t.outcome in {"success", "collision", "timeout", "cut"}
    assert sorted(t.frames) == [0, round(t.steps / 2), t.steps]
    assert all(f.shape == (200, 200, 3) and f.dtype == np.uint8 for f in t.frames.values())
    assert t.replay_consistent
    assert not np.array_equal(t.frames[0], t.frames[t.steps])  # the world moved
    assert np.linalg.norm(t.poses[-1, :2] - t.poses[0, :2]) > 0.05  # the robot moved
    summary = t.summary()
    assert summary["steps"] == t.steps and summary["frames_at_steps"] == sorted(t.frames)
    json.dumps(to_jsonable(summary), allow_nan=False)
    # the same seed gives the same episode
    again = record_trajectory(as_expert(steer), ENV, "pedestrians", 7, max_steps=40, n_frames=1)
    np.testing.assert_array_equal(again.poses, t.poses)
    assert list(again.frames) == [0]


def test_trajectory_images(trajectory, tmp_path: Path) -> None:
    assert_png(plot_trajectory(trajectory, tmp_path / "one.png"), 400)
    both = plot_trajectories({"expert": trajectory, "msviper": trajectory}, tmp_path / "all.png")
    assert_png(both, 400)
    with pytest.raises(ReportError):
        plot_trajectories({}, tmp_path / "none.png")


def test_record_trajectory_needs_a_world_snapshot() -> None:
    with pytest.raises(ReportError, match="no world snapshot"):
        record_trajectory(
            lambda obs: np.zeros(len(obs), dtype=int), "CartPole-v1", None, 0, max_steps=3
        )
