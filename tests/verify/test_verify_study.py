"""The verification study regenerates its report from whatever trees are committed."""

from __future__ import annotations

import json
import shutil
from pathlib import Path

import pytest

from msviper_gym.verify.study import COMMAND, REPORTS, run_study

ROOT = Path(__file__).resolve().parents[2]


def _report(tmp: Path, report: str, tree: str) -> None:
    """A bare copy of one committed Table I report: one tree and its ``results.json``."""
    trees = tmp / report / "trees"
    trees.mkdir(parents=True)
    shutil.copy(ROOT / report / "trees" / tree, trees / tree)
    shutil.copy(ROOT / report / "results.json", tmp / report / "results.json")


@pytest.mark.slow
def test_the_study_writes_its_report_from_the_committed_trees(tmp_path: Path) -> None:
    assert REPORTS == ("reports/table1", "reports/table1/standard-actions")
    _report(tmp_path, "reports/table1", "seed0-bc.json")
    _report(tmp_path, "reports/table1/standard-actions", "seed1-msviper.json")
    (tmp_path / "specs").mkdir()
    shutil.copy(ROOT / "specs" / "indoor-safety.toml", tmp_path / "specs" / "indoor-safety.toml")
    out = tmp_path / "reports" / "verification"
    res = run_study(tmp_path, out, spec_path=tmp_path / "specs" / "indoor-safety.toml",
                    episodes=2, robustness_episodes=1, log=lambda *a: None)
    big, small = res["trees"]
    # each tree in its own action set, as its report's expert was
    assert (big["group"], big["action_set"], big["n_actions"]) == ("table1", "expanded", 15)
    assert (small["group"], small["action_set"], small["n_actions"]) == (
        "table1/standard-actions", "standard", 6)
    assert (small["method"], small["seed"], small["max_leaf_nodes"]) == ("msviper", 1, 128)
    for row in (big, small):
        assert row["repair"]["all_hold_after"] is True and row["repair"]["n_plus"] > 0
        assert row["crowd_before"]["success_rate"] is not None
        assert row["crowd_after"]["success_rate"] is not None
    # the 6-action tree's repair stays inside ids 0-5 (the 15-action one reaches the slow ids)
    assert max(small["repair"]["actions_after"]) <= 5
    assert max(big["repair"]["actions_after"]) > 5
    readme = (out / "README.md").read_text()
    assert COMMAND in readme and "| seed0-bc |" in readme and "## Findings" in readme
    assert "6-action trees" in readme and "| seed1-msviper |" in readme
    data = json.loads((out / "results.json").read_text())
    assert data["trees"][0]["properties"].keys() == big["properties"].keys()
    assert data["reports"]["table1/standard-actions"]["env_kwargs"] == {"action_set": "standard"}
    for plot in ("robustness.png", "robustness-6-action.png"):
        assert (out / plot).stat().st_size > 1000
