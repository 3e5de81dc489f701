"""``msviper detect``, ``msviper fix`` and ``msviper plugins list``."""

from __future__ import annotations

import json
from pathlib import Path
from typing import Any

import gymnasium as gym
import numpy as np
import pytest

from msviper_gym import plugins
from msviper_gym.actions import EXPANDED_ACTIONS
from msviper_gym.cli import main
from msviper_gym.cli.fix import report_paths
from msviper_gym.fixes import discovery
from msviper_gym.layout import FeatureLayout
from msviper_gym.testing import SyntheticNavEnv, build_tree, synthetic_layout

SYNTHETIC_ID = "MsviperTest/SyntheticNav-v0"
TURN_ID = "MsviperTest/DelayedTurn-v0"


class DelayedTurnEnv(gym.Env):
    """``obs = [heading]``; a turn takes effect one step late, so bang-bang control oscillates."""

    action_table = EXPANDED_ACTIONS
    feature_layout = FeatureLayout.from_names(["heading"], "state")

    def __init__(self) -> None:
        self.observation_space = gym.spaces.Box(-10.0, 10.0, (1,), np.float32)
        self.action_space = gym.spaces.Discrete(EXPANDED_ACTIONS.n)

    def reset(self, *, seed: int | None = None, options: Any = None):
        super().reset(seed=seed)
        self._h, self._pending, self._t = float(self.np_random.uniform(-0.2, 0.2)), 0.0, 0
        return np.array([self._h], np.float32), {}

    def step(self, action: int):
        self._h += 0.3 * self._pending
        self._pending = float(EXPANDED_ACTIONS.fractions[int(action), 1])
        self._t += 1
        done = self._t >= 30
        info = {"is_success": False, "collision": False, "timeout": done}
        return np.array([self._h], np.float32), 0.0, False, done, info


for env_id, entry in ((SYNTHETIC_ID, SyntheticNavEnv), (TURN_ID, DelayedTurnEnv)):
    if env_id not in gym.registry:
        gym.register(env_id, entry_point=entry)


@pytest.fixture(autouse=True)
def fresh_registry(monkeypatch: pytest.MonkeyPatch) -> None:
    monkeypatch.delenv(plugins.ENV_BLOCK, raising=False)
    monkeypatch.delenv(plugins.ENV_DISABLE_AUTOLOAD, raising=False)
    monkeypatch.setattr(discovery, "_DEFAULT", None)


def run(capsys: pytest.CaptureFixture[str], *argv: str) -> tuple[int, str, str]:
    rc = main(list(argv))
    out, err = capsys.readouterr()
    return rc, out, err


@pytest.fixture
def freezing_tree(tmp_path: Path) -> tuple[Path, dict[str, int]]:
    spec = ("goal_distance", 0.3, (3, "frozen"), ("grid[l0,r0,s1]", 0.5, (3, "moving"), 2))
    tree, tags = build_tree(synthetic_layout(), spec)
    tree.save(tmp_path / "tree.json")
    return tmp_path / "tree.json", tags


@pytest.fixture
def turn_tree(tmp_path: Path) -> Path:
    tree, _ = build_tree(DelayedTurnEnv.feature_layout, ("heading", 0.0, 5, 1))
    tree.save(tmp_path / "turn.json")
    return tmp_path / "turn.json"


# ----------------------------------------------------------------------------- plugins
def test_plugins_list_shows_every_plugin(capsys: pytest.CaptureFixture[str]) -> None:
    rc, out, _ = run(capsys, "plugins", "list")
    assert rc == 0
    header, *rows = out.splitlines()
    assert header.split() == ["NAME", "KIND", "DISTRIBUTION", "VERSION", "STATUS"]
    for name in ("freezing", "oscillation", "vibration", "vibration-threshold"):
        for kind in ("detector", "modifier"):
            assert any(r.split()[:3] == [name, kind, "msviper-gym"] and r.endswith("loaded")
                       for r in rows), (name, kind)
    rc, out, _ = run(capsys, "plugins", "list", "--json")
    data = json.loads(out)
    assert {"name", "kind", "distribution", "version", "status", "reason"} <= set(data[0])


def test_plugins_list_shows_blocked(capsys: pytest.CaptureFixture[str], monkeypatch) -> None:
    monkeypatch.setenv(plugins.ENV_BLOCK, "detector:freezing")
    _, out, _ = run(capsys, "plugins", "list")
    row = next(r for r in out.splitlines() if r.startswith("freezing") and "detector" in r)
    assert row.endswith("blocked")


# ----------------------------------------------------------------------------- detect
def test_detect_lists_nodes_and_evidence(capsys, freezing_tree) -> None:
    path, tags = freezing_tree
    rc, out, err = run(capsys, "detect", "freezing", str(path))
    assert rc == 0, err
    assert "detector freezing: 1 of 5 nodes flagged" in out
    assert f"node {tags['frozen']:>6}  stop action 3 with 0 moving cells" in out
    assert "m_c=0" in out
    rc, out, _ = run(capsys, "detect", "freezing", str(path), "--option", "m_a=1", "--json")
    assert json.loads(out)["nodes"] == sorted(tags.values())


def test_detect_with_an_env(capsys, turn_tree) -> None:
    rc, out, err = run(capsys, "detect", "oscillation", str(turn_tree), "--env", TURN_ID,
                       "--episodes", "2", "--seed", "3")
    assert rc == 0, err
    assert "detector oscillation: 2 of 3 nodes flagged" in out
    assert "seeds=[3, 4]" in out


@pytest.mark.parametrize(
    ("argv", "message"),
    [
        (("detect", "vibration"), "no group 'imu'"),
        (("detect", "freezng"), "unknown detector 'freezng'; expected one of ['freezing'"),
        (("detect", "freezing", "--option", "mA=2"), "unknown option 'mA'"),
        (("detect", "oscillation"), "--env"),
        (("detect", "freezing", "--env", "MSViper/Nope-v0"), "not registered"),
    ],
)
def test_detect_bad_input(capsys, tmp_path: Path, argv, message) -> None:
    # the paper's 213-feature layout: grid, goal, previous action, no IMU
    tree, _ = build_tree(FeatureLayout.navigation(), ("goal_distance", 0.3, 3, 2))
    path = tmp_path / "nav.json"
    tree.save(path)
    rc, _, err = run(capsys, *argv[:2], str(path), *argv[2:])
    assert rc == 1
    assert message in err


def test_missing_tree_file(capsys, tmp_path: Path) -> None:
    rc, _, err = run(capsys, "detect", "freezing", str(tmp_path / "nope.json"))
    assert rc == 1 and "no such tree file" in err


# ----------------------------------------------------------------------------- fix
def test_fix_writes_tree_and_reports(capsys, turn_tree, tmp_path: Path) -> None:
    out_path = tmp_path / "fixed.json"
    rc, out, err = run(capsys, "fix", "oscillation", str(turn_tree), "--env", TURN_ID,
                       "--episodes", "3", "--seed", "0", "--out", str(out_path))
    assert rc == 0, err
    json_path, md_path = report_paths(out_path)
    assert json_path.name == "fixed.report.json" and md_path.name == "fixed.report.md"
    report = json.loads(json_path.read_text())
    assert report["detection_seeds"] == [0, 1, 2]
    assert report["evaluation_seeds"] == [3, 4, 5]
    assert report["N1"] == 3 and report["N+"] >= 1
    assert report["nodes_found"] and report["nodes_changed"]
    for side in ("before", "after"):
        assert {"success_rate", "collision_rate", "oscillation_rate"} <= set(report[side])
    assert report["target_metric"] == "oscillation_rate"
    assert report["M1"] == report["before"]["oscillation_rate"]
    assert "e_O" in report and "e_R" in report
    assert report["sources"]["tree"] == str(turn_tree)
    md = md_path.read_text()
    assert "oscillation_rate (target)" in md and "## Nodes found" in md
    from msviper_gym.tree import DecisionTree

    new = DecisionTree.load(out_path)
    assert new.n_nodes == report["N2"]
    assert f"N+={report['N+']}" in out and "oscillation_rate:" in out


def test_fix_freezing_in_a_grid_env(capsys, freezing_tree, tmp_path: Path) -> None:
    path, tags = freezing_tree
    out_path = tmp_path / "unfrozen.json"
    rc, _, err = run(capsys, "fix", "freezing", str(path), "--env", SYNTHETIC_ID,
                     "--episodes", "2", "--out", str(out_path), "--eval-seed", "100")
    assert rc == 0, err
    report = json.loads(report_paths(out_path)[0].read_text())
    assert report["nodes_changed"] == [tags["frozen"]] and report["N+"] == 1
    assert report["evaluation_seeds"] == [100, 101]
    assert report["detection_seeds"] == []  # freezing detection does not run the tree
    assert report["target_metric"] == "freezing_rate"


class _Corrupt:
    name = "corrupt"
    description = "breaks the tree behind the edit API's back"

    def modify(self, tree, findings, context):
        tree._threshold[0] = np.inf
        tree._changed()


class _Warp:
    name = "warp"
    description = "uses an action the env does not have"

    def modify(self, tree, findings, context):
        a = tree.add_action("warp")
        for n in findings.nodes:
            tree.set_leaf_action(n, a)


@pytest.mark.parametrize(("modifier", "message"), [(_Corrupt, "invalid tree"),
                                                    (_Warp, "only 15 actions")])
def test_fix_refuses_invalid_results(capsys, freezing_tree, tmp_path, monkeypatch,
                                     modifier, message) -> None:
    reg = plugins.discover(warn=False)
    reg.register(modifier)
    monkeypatch.setattr(discovery, "_DEFAULT", reg)
    path, _ = freezing_tree
    out_path = tmp_path / "bad.json"
    rc, _, err = run(capsys, "fix", "freezing", str(path), "--env", SYNTHETIC_ID, "--modifier",
                     modifier.name, "--episodes", "1", "--out", str(out_path))
    assert rc == 1
    assert message in err and "refused" in err
    assert not out_path.exists()
    assert not any(p.exists() for p in report_paths(out_path))


def test_fix_refuses_overlapping_seeds(capsys, turn_tree, tmp_path: Path) -> None:
    rc, _, err = run(capsys, "fix", "oscillation", str(turn_tree), "--env", TURN_ID,
                     "--episodes", "4", "--eval-seed", "2", "--out", str(tmp_path / "x.json"))
    assert rc == 1 and "overlap the detection seeds" in err
    assert not (tmp_path / "x.json").exists()


def test_fix_needs_env_and_out(capsys, turn_tree) -> None:
    with pytest.raises(SystemExit):
        main(["fix", "oscillation", str(turn_tree), "--out", "x.json"])
    with pytest.raises(SystemExit):
        main(["fix", "oscillation", str(turn_tree), "--env", TURN_ID])
    capsys.readouterr()


def test_option_values_json_lists_and_text() -> None:
    from msviper_gym.cli.fix import _option

    assert _option("m_a=2") == ("m_a", 2)
    assert _option("stop_actions=1,3,5") == ("stop_actions", [1, 3, 5])
    assert _option("stop_actions=[1, 3]") == ("stop_actions", [1, 3])
    assert _option("rule=forced") == ("rule", "forced")
    assert _option("names=a,b") == ("names", ["a", "b"])


# ----------------------------------------------------------------------------- action options
@pytest.mark.parametrize(
    ("option", "message"),
    [
        ("stop_actions=99", "msviper: error: option 'stop_actions': action 99 is out of range; "
         f"{SYNTHETIC_ID} has 15 actions: ids 0..14, names 'fwd+right', 'spin+right', 'fwd', "
         "'stop',"),
        ("stop_actions=1,3,15", "option 'stop_actions': action 15 is out of range"),
        ("stop_actions=stpo", "msviper: error: unknown action 'stpo' in option 'stop_actions' "
         f"({SYNTHETIC_ID} has 15 actions: ids 0..14 or these names); expected one of "
         "['fwd+right', 'spin+right', 'fwd', 'stop',"),
        ("right_action=-2", "option 'right_action': action -2 is out of range"),
        ("left_action=spin-left", "Did you mean 'spin+left'?"),
        ("left_action=1.5", "option 'left_action': expected an action id or name, got 1.5"),
    ],
)
def test_detect_and_fix_check_action_options_against_the_env(
    capsys, freezing_tree, tmp_path: Path, option: str, message: str
) -> None:
    """The case of the issue: ``msviper detect ... --option stop_actions=99`` exited 0."""
    path, _ = freezing_tree
    out_path = tmp_path / "fixed.json"
    for argv in (
        ("fix", "freezing", str(path), "--env", SYNTHETIC_ID, "--out", str(out_path)),
        *((("detect", "freezing", str(path), "--env", SYNTHETIC_ID),)
          if not option.startswith(("right", "left")) else ()),
    ):  # fmt: skip
        rc, out, err = run(capsys, *argv, "--option", option)
        assert rc == 1 and out == ""
        assert message in err, err
        assert len(err.strip().splitlines()) == 1
    assert list(tmp_path.iterdir()) == [path]  # nothing written


def test_without_an_env_detect_checks_against_the_expanded_table(capsys, freezing_tree) -> None:
    path, _ = freezing_tree
    rc, _, err = run(capsys, "detect", "freezing", str(path), "--option", "stop_actions=15")
    assert rc == 1
    assert "the 'expanded' action table has 15 actions: ids 0..14" in err


def test_action_options_take_names(capsys, freezing_tree, tmp_path: Path) -> None:
    path, tags = freezing_tree
    rc, out, err = run(capsys, "detect", "freezing", str(path), "--env", SYNTHETIC_ID,
                       "--option", "stop_actions=stop", "--json")
    assert rc == 0, err
    data = json.loads(out)
    assert data["summary"]["stop_actions"] == [3] and data["nodes"] == [tags["frozen"]]
    out_path = tmp_path / "fixed.json"
    rc, _, err = run(capsys, "fix", "freezing", str(path), "--env", SYNTHETIC_ID, "--episodes",
                     "1", "--out", str(out_path), "--option", "left_action=spin+left-gentle",
                     "--option", "right_action=spin+right-gentle")
    assert rc == 0, err
    report = json.loads(report_paths(out_path)[0].read_text())
    assert report["options_given"] == {"left_action": 8, "right_action": 7}
    from msviper_gym.tree import DecisionTree

    assert int(DecisionTree.load(out_path).action[tags["frozen"]]) in (7, 8)  # a gentle spin
