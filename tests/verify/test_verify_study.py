"""The verification study regenerates its report from whatever trees are committed."""

from __future__ import annotations

import json
import shutil
from pathlib import Path

import pytest

from msviper_gym.verify.study import COMMAND, run_study

ROOT = Path(__file__).resolve().parents[2]


@pytest.mark.slow
def test_the_study_writes_its_report_from_the_committed_trees(tmp_path: Path) -> None:
    trees = tmp_path / "reports" / "table1" / "trees"
    trees.mkdir(parents=True)
    shutil.copy(ROOT / "reports" / "table1" / "trees" / "seed0-bc.json", trees / "seed0-bc.json")
    (tmp_path / "specs").mkdir()
    shutil.copy(ROOT / "specs" / "indoor-safety.toml", tmp_path / "specs" / "indoor-safety.toml")
    out = tmp_path / "reports" / "verification"
    res = run_study(tmp_path, out, spec_path=tmp_path / "specs" / "indoor-safety.toml",
                    episodes=2, robustness_episodes=1, log=lambda *a: None)
    (row,) = res["trees"]
    assert row["repair"]["all_hold_after"] is True and row["repair"]["n_plus"] > 0
    assert row["crowd_before"]["success_rate"] is not None
    readme = (out / "README.md").read_text()
    assert COMMAND in readme and "| seed0-bc |" in readme and "## Findings" in readme
    data = json.loads((out / "results.json").read_text())
    assert data["trees"][0]["properties"].keys() == row["properties"].keys()
    assert (out / "robustness.png").stat().st_size > 1000
