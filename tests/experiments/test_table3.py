"""Table III: the option grids, the paper's figures, the settings, and a tiny real run on
MSViper/Terrain-v0 with a hand-written steering expert (no trained expert needed)."""

from __future__ import annotations

import json

import numpy as np
import pytest

from msviper_gym.experiments import EXPERIMENTS
from msviper_gym.experiments.table3 import (
    MEASURES,
    PAPER_TABLE3,
    ROWS,
    Table3Config,
    Table3Error,
    run_table3,
    threshold_grid,
    time_to_goal,
    vibration_grid,
)
from msviper_gym.experts import as_expert
from msviper_gym.metrics import efficiency
from msviper_gym.plugins import check_options, get_detector, get_modifier
from msviper_gym.seeds import detection_seeds, heldout_seeds

GOAL_ANGLE, ROLL_RATE, PITCH_RATE = 1, 3, 4  # feature indices in Terrain's observation


def steer(obs: np.ndarray) -> np.ndarray:
    """A batched test expert: full turn when the goal is far to a side, gentle turn, else
    straight ahead (expanded action ids: 0 (1, -1), 4 (1, 1), 9 (1, -0.4), 10 (1, 0.4), 2); at
    40% speed (13, 14, 6) while the ground shakes it (|roll rate| + |pitch rate| > 0.4 rad/s),
    so its trees split on the IMU features the vibration fixes look for."""
    angle = obs[:, GOAL_ANGLE]
    shaking = np.abs(obs[:, ROLL_RATE]) + np.abs(obs[:, PITCH_RATE]) > 0.4
    gentle = np.where(angle > 0.15, 10, np.where(angle < -0.15, 9, 2))
    fast = np.where(angle > 0.6, 4, np.where(angle < -0.6, 0, gentle))
    slow = np.where(angle > 0.15, 14, np.where(angle < -0.15, 13, 6))
    return np.where(shaking, slow, fast)


def steer_expert():
    def logits(obs: np.ndarray) -> np.ndarray:
        out = np.zeros((obs.shape[0], 15))
        out[np.arange(obs.shape[0]), steer(obs)] = 3.0
        return out

    return as_expert(steer, log_probs=logits)


def test_table3_is_registered() -> None:
    assert EXPERIMENTS["table3"].config_class() is Table3Config


def test_the_grids_use_only_documented_options() -> None:
    for name, grid in (("vibration", vibration_grid([0.5, 1.0])),
                       ("vibration-threshold", threshold_grid([0.1, -0.1]))):
        det, mod = get_detector(name), get_modifier(name)
        assert grid
        for cand in grid:
            check_options(cand["options"], det, mod)  # raises on an undeclared option
    assert {c["options"]["mapping"] for c in vibration_grid([0.5])} == {"reduced", "paper"}
    assert [c["options"]["h"] for c in threshold_grid([0.1, -0.1])] == [0.1, -0.1]
    assert {r[0] for r in ROWS.values()} == {"vibration", "vibration-threshold", "oscillation"}


def test_the_papers_oscillation_row_satisfies_the_formulas_and_its_vibration_row_does_not() -> None:
    n1 = PAPER_TABLE3["tree_nodes"]
    p = PAPER_TABLE3["oscillation"]
    e_o, e_r = efficiency(p["M1"], p["M2"], p["N+"], n1)
    assert e_o == pytest.approx(p["e_O"], abs=3e-3) and e_r == pytest.approx(p["e_R"], rel=3e-2)
    v = PAPER_TABLE3["vibration"]
    e_o, e_r = efficiency(v["M1"], v["M2"], v["N+"], n1)
    assert e_o == pytest.approx(0.094, abs=1e-3) and e_o != pytest.approx(v["e_O"], abs=0.1)
    assert e_r == pytest.approx(1.60, abs=0.01)


def test_time_to_goal_averages_the_successful_episodes() -> None:
    rows = [{"length": 50, "success": True}, {"length": 400, "success": False},
            {"length": 70, "success": True}]
    assert time_to_goal(rows, 0.1) == pytest.approx(6.0)
    assert time_to_goal(rows, None) == pytest.approx(60.0)
    assert time_to_goal(rows[1:2], 0.1) is None


@pytest.mark.parametrize(
    ("settings", "message"),
    [
        ({"vibration_thresholds": (0.5, 0.0)}, "vibration_thresholds must be a non-empty list "
                                               "of positive numbers"),
        ({"threshold_shifts": ()}, "threshold_shifts must be a non-empty list of finite"),
        ({"threshold_shifts": (float("nan"),)}, "threshold_shifts must be"),
        ({"rows": ("vibraton",)}, "did you mean 'vibration'"),
        ({"budget": None}, "give budget or n_iter"),
        ({"oscillation_detection_episodes": (60,), "n_detection_episodes": 50},
         "oscillation_detection_episodes must be integers in 1..50"),
    ],
)
def test_a_bad_setting_is_one_line_naming_it(settings, message) -> None:
    with pytest.raises(Table3Error) as info:
        Table3Config(**settings).validate()
    assert message.lower() in str(info.value).lower() and "\n" not in str(info.value)


@pytest.mark.slow
def test_a_tiny_run_measures_every_fix_on_held_out_seeds(tmp_path) -> None:
    config = Table3Config(
        curriculum=("rough",), seeds=(0,), n_iter=1, budget=None, n_trajectories=2,
        sample_size=300, n_eval_episodes=1, n_test_episodes=3, n_detection_episodes=3,
        oscillation_detection_episodes=(3,), vibration_thresholds=(0.5,),
        threshold_shifts=(0.1,), max_leaves=8, out=str(tmp_path / "t3"))
    result = run_table3(config, expert=steer_expert(), command="msviper experiment table3",
                        verbose=False)
    data = json.loads((tmp_path / "t3" / "results.json").read_text())
    readme = (tmp_path / "t3" / "README.md").read_text()
    assert "paper: vibration" in readme and "msviper experiment table3" in readme
    assert result.expert["vibration"] is not None and result.expert["vibration"] > 0
    det, test = set(detection_seeds(0, 3)), set(heldout_seeds(0, 3))
    assert not det & test
    for row in ROWS:
        entry = data["per_seed"][row]["0"]
        assert entry["heldout_seeds"] == [min(test), max(test)]
        assert entry["detection_seeds"] == [min(det), max(det)]
        assert len(entry["candidates"]) >= 1
        fix = entry["fix"]
        if fix is None:  # nothing to change: every candidate changed no node
            assert all(c["n_plus"] == 0 for c in entry["candidates"])
            continue
        assert fix["N1"] == entry["tree_nodes"] and fix["N+"] >= 1
        assert fix["before"]["n_episodes"] == 3 and fix["after"]["n_episodes"] == 3
        for m in MEASURES:
            eff = fix["efficiency"][m]
            assert eff["M1"] == fix["before"][m] and eff["M2"] == fix["after"][m]
            if eff["e_O"] is not None:
                assert (eff["e_O"], eff["e_R"]) == pytest.approx(
                    efficiency(eff["M1"], eff["M2"], fix["N+"], fix["N1"]))
        if row == "vibration-threshold":
            assert fix["N2"] == fix["N1"]  # thresholds move, no node is added
    # the tree splits on an IMU feature, so the threshold fix has a node to change
    assert data["per_seed"]["vibration-threshold"]["0"]["fix"] is not None
    assert (tmp_path / "t3" / "trees" / "seed0-msviper.json").is_file()


@pytest.mark.slow
def test_seeds_in_worker_processes_give_the_same_results(tmp_path) -> None:
    """workers=2 runs each seed in its own process: the same entries, trees and report as one
    seed after the other (only the timings differ)."""
    from msviper_gym.resources import expert_path

    settings = dict(
        curriculum=("rough",), seeds=(0, 1), n_iter=1, budget=None, n_trajectories=2,
        sample_size=300, n_eval_episodes=1, n_test_episodes=3, n_detection_episodes=3,
        oscillation_detection_episodes=(3,), vibration_thresholds=(0.5,), threshold_shifts=(0.1,),
        max_leaves=8, expert=str(expert_path("terrain")), rows=("vibration", "vibration-threshold"))
    runs = {}
    for workers in (1, 2):
        out = tmp_path / f"w{workers}"
        run_table3(Table3Config(workers=workers, out=str(out), **settings), verbose=False)
        data = json.loads((out / "results.json").read_text())
        for per in data["per_seed"].values():
            for entry in per.values():
                entry.pop("fit_seconds")
        runs[workers] = data
        runs[workers, "trees"] = {p.name: p.read_text() for p in sorted((out / "trees").iterdir())}
    assert runs[1]["per_seed"] == runs[2]["per_seed"]
    assert runs[1]["aggregate"] == runs[2]["aggregate"] and runs[1]["expert"] == runs[2]["expert"]
    assert runs[1, "trees"] == runs[2, "trees"] and len(runs[1, "trees"]) >= 2


def test_workers_need_the_expert_from_a_file(tmp_path) -> None:
    config = Table3Config(seeds=(0, 1), workers=2, out=str(tmp_path / "t3"))
    with pytest.raises(Table3Error, match="workers > 1"):
        run_table3(config, expert=steer_expert(), verbose=False)
