"""Table II: option choice, seed ranges, anatomy of frozen episodes, and a tiny real run."""

from __future__ import annotations

import gzip
import json
from dataclasses import replace

import numpy as np
import pytest

from msviper_gym.actions import EXPANDED_ACTIONS
from msviper_gym.experiments.table2 import (
    BEHAVIOUR_METRICS,
    DETECTION_SEED_BASE,
    HELDOUT_SEED_BASE,
    PAPER_TABLE2,
    ROWS,
    Table2Config,
    Table2Error,
    build_parser,
    config_from_args,
    detection_seeds,
    freeze_anatomy,
    freezing_grid,
    heldout_seeds,
    main,
    oscillation_grid,
    run_table2,
    select_candidate,
    summarize_values,
)
from msviper_gym.experiments.table2.intervals import paired_bootstrap, pooled_value, t_interval
from msviper_gym.experiments.table2.readme import rewrite_report
from msviper_gym.experts import as_expert
from msviper_gym.metrics import efficiency
from msviper_gym.plugins import check_options, get_detector, get_modifier
from msviper_gym.report import ReportError
from msviper_gym.rollouts import Episode
from msviper_gym.tree import DecisionTree

GOAL_ANGLE = 211  # feature index of the goal angle in the 213-feature observation


def spin_or_steer(obs: np.ndarray) -> np.ndarray:
    """A batched test expert: spin on the spot when the goal is far to a side, else steer."""
    angle = obs[:, GOAL_ANGLE]
    steer = np.where(angle > 0.3, 4, np.where(angle < -0.3, 0, 2))
    return np.where(angle > 1.2, 5, np.where(angle < -1.2, 1, steer))


def spin_or_steer_expert():
    """``spin_or_steer`` with logits that make its action the likely one (for the weighting)."""

    def logits(obs: np.ndarray) -> np.ndarray:
        out = np.zeros((obs.shape[0], 15))
        out[np.arange(obs.shape[0]), spin_or_steer(obs)] = 3.0 + np.abs(obs[:, GOAL_ANGLE])
        return out

    return as_expert(spin_or_steer, log_probs=logits)


def cand(target: float, n_plus: int, success: float = 0.5, final: float = 0.5) -> dict:
    return {"target": target, "n_plus": n_plus, "success": success, "final_success": final}


# ---------------------------------------------------------------------------- choice
def test_select_candidate_keeps_success_then_takes_the_lowest_target() -> None:
    base = {"success": 0.5, "final_success": 0.5}
    cands = [
        cand(0.0, 5, success=0.40),  # lowest target, but loses 10 points
        cand(0.1, 9),
        cand(0.1, 3),  # same target, fewer N+
        cand(0.3, 1, final=0.49),  # loses 1 point in the final stage: allowed
        cand(0.0, 0),  # changes nothing
    ]
    assert select_candidate(cands, base, 0.02) == (2, True)
    assert select_candidate(cands, base, 0.2) == (0, True)


def test_select_candidate_without_a_feasible_one_says_so() -> None:
    base = {"success": 0.9, "final_success": 0.9}
    cands = [cand(0.2, 4, success=0.5), cand(0.1, 4, final=0.1)]
    assert select_candidate(cands, base, 0.02) == (1, False)
    assert select_candidate([cand(0.0, 0)], base, 0.02) == (None, False)


def test_the_grids_use_only_documented_options() -> None:
    grid = freezing_grid(EXPANDED_ACTIONS)
    assert len(grid) == 18
    det, mod = get_detector("freezing"), get_modifier("freezing")
    for c in grid:
        check_options(c["options"], det, mod)  # raises on an undeclared option
    zero_linear = [c["options"]["stop_actions"] for c in grid if "stop_actions" in c["options"]]
    assert zero_linear and all(s == [1, 3, 5, 7, 8] for s in zero_linear)
    turns = {(c["options"].get("right_action"), c["options"].get("left_action")) for c in grid}
    assert turns == {(None, None), (11, 12), (13, 14)}
    osc = oscillation_grid([50, 100])
    det, mod = get_detector("oscillation"), get_modifier("oscillation")
    for c in osc:
        check_options(c["options"], det, mod)
    assert len(osc) == 12 and {c["n_episodes"] for c in osc} == {50, 100}
    rules = {(c["options"]["predicate"], c["options"]["window"]) for c in osc}
    assert rules == {("sign", 5), ("sign", 10), ("reversal", 10)}


def test_seed_ranges_are_disjoint_and_between_the_distillers_streams() -> None:
    sets = [set(detection_seeds(s, 10_000)) for s in range(3)]
    sets += [set(heldout_seeds(s, 10_000)) for s in range(3)]
    assert sum(len(s) for s in sets) == len(set().union(*sets))
    assert DETECTION_SEED_BASE > 2**30 + 1000 and HELDOUT_SEED_BASE + 3 * 10_000 < 2**31


def test_paper_rows_satisfy_the_efficiency_formulas() -> None:
    for p in PAPER_TABLE2.values():
        e_o, e_r = efficiency(p["M1"], p["M2"], p["N+"], p["N1"])
        assert e_o == pytest.approx(p["e_O"], abs=5e-4)
        assert e_r == pytest.approx(p["e_R"], rel=2e-3)


def test_summarize_values_ignores_missing() -> None:
    s = summarize_values([1.0, None, 3.0])
    assert s["mean"] == 2.0 and s["std"] == pytest.approx(np.sqrt(2)) and s["n"] == 2
    assert summarize_values([None])["mean"] is None
    assert summarize_values([0.5])["std"] == 0.0


# ---------------------------------------------------------------------------- anatomy
def _episode(actions: list[int], *, timeout: bool, success: bool = False) -> Episode:
    n = len(actions)
    return Episode(index=0, seed=0, obs=None, actions=np.asarray(actions, dtype=np.int64),
                   rewards=np.zeros(n), terminated=success, truncated=timeout, cut=False,
                   success=success, collision=False, timeout=timeout)


def test_freeze_anatomy_tells_a_dither_from_a_stop() -> None:
    dither = _episode([2] * 20 + [1, 5] * 60, timeout=True)
    stopped = _episode([2] * 20 + [3] * 120, timeout=True)
    arrived = _episode([2] * 50, timeout=False, success=True)
    a = freeze_anatomy([dither, stopped, arrived], EXPANDED_ACTIONS)
    assert a["n_episodes"] == 3 and a["n_frozen"] == 2 and a["n_dithering"] == 1
    assert a["stop_share"] == pytest.approx(0.5)
    assert a["zero_linear_share"] == pytest.approx(1.0)
    assert a["oscillating_share"] == 0.0  # a period-2 dither is no 5-action reversal


# ---------------------------------------------------------------------------- settings
def test_bad_settings_are_refused() -> None:
    with pytest.raises(Table2Error, match="seeds must be distinct"):
        Table2Config(seeds=(0, 0)).validate()
    with pytest.raises(Table2Error, match="unknown row"):
        Table2Config(rows=("freezin",)).validate()
    with pytest.raises(Table2Error, match="oscillation_detection_episodes"):
        Table2Config(n_detection_episodes=10, oscillation_detection_episodes=(20,)).validate()
    with pytest.raises(Table2Error, match="n_test_episodes"):
        Table2Config(n_test_episodes=0).validate()
    with pytest.raises(Table2Error, match="too large"):
        Table2Config(seeds=(30_000,)).validate()
    with pytest.raises(Table2Error, match="max_success_drop must be a number in"):
        Table2Config(max_success_drop=2.0).validate()
    with pytest.raises(Table2Error, match="give budget or n_iter"):
        Table2Config(budget=None).validate()
    with pytest.raises(Table2Error, match="budget must be a positive integer or None"):
        Table2Config(budget=0).validate()
    assert Table2Config(sample_size=700).n_s(ROWS["oscillation"]) == 700
    assert Table2Config().n_s(ROWS["oscillation"]) == 30_000
    assert Table2Config().budget == 400 and Table2Config().n_iter is None


# ---------------------------------------------------------------------------- intervals
def _rows(flags: list[int], steps: list[int] | None = None, length: int = 10) -> list[dict]:
    steps = steps or [0] * len(flags)
    return [{"length": length, "freezing": bool(f), "stalled": bool(f), "success": not f,
             "collision": False, "oscillating_steps": s, "reversal_steps": s,
             "mean_abs_delta_omega": 0.1 * s} for f, s in zip(flags, steps, strict=True)]


def test_pooled_metrics_are_ratios_of_episode_sums() -> None:
    rows = _rows([1, 0, 0, 1], steps=[0, 5, 10, 5], length=10)
    assert pooled_value(rows, "freezing_rate") == 0.5
    assert pooled_value(rows, "reversal_oscillation_rate") == pytest.approx(20 / 40)
    assert pooled_value(rows, "reversal_oscillating_episode_rate") == 0.75
    assert pooled_value(rows, "mean_abs_delta_omega") == pytest.approx(0.5)
    assert pooled_value([{"length": 3, "stalled": None}], "stall_rate") is None
    with pytest.raises(ValueError, match="Did you mean 'freezing_rate'"):
        pooled_value(rows, "freezing_rat")


def test_paired_bootstrap_is_seeded_and_brackets_the_pooled_values() -> None:
    rng = np.random.default_rng(3)
    before = [_rows(list(rng.integers(0, 2, 50))) for _ in range(3)]
    after = [_rows(list((rng.random(50) < 0.1).astype(int))) for _ in range(3)]
    b = paired_bootstrap(before, after, "freezing_rate", n_resamples=400)
    assert b == paired_bootstrap(before, after, "freezing_rate", n_resamples=400)
    flat_b = [r for rows in before for r in rows]
    flat_a = [r for rows in after for r in rows]
    assert b["M1"]["value"] == pooled_value(flat_b, "freezing_rate")
    assert b["M2"]["value"] == pooled_value(flat_a, "freezing_rate")
    cut = (b["M1"]["value"] - b["M2"]["value"]) / b["M1"]["value"]
    assert b["cut"]["value"] == pytest.approx(cut)
    for key in ("M1", "M2", "cut"):
        assert b[key]["lo"] <= b[key]["value"] <= b[key]["hi"]
    assert b["M1"]["hi"] < b["M1"]["value"] + 0.15 and b["n_episodes"] == 150
    never = paired_bootstrap([_rows([0, 0])], [_rows([0, 0])], "freezing_rate", n_resamples=50)
    assert never["M1"]["value"] == 0.0 and never["cut"]["value"] is None  # M1 = 0: undefined
    # episode rates also get the exact binomial interval, informative at 0 events
    assert never["M2"]["exact"]["k"] == 0 and never["M2"]["exact"]["hi"] > 0.5
    none = paired_bootstrap([_rows([0] * 600)], [_rows([0] * 600)], "freezing_rate",
                            n_resamples=10)
    assert none["M2"]["exact"]["hi"] == pytest.approx(1 - 0.025 ** (1 / 600))  # ~0.6%
    assert b["M1"]["exact"]["n"] == 150
    steps = paired_bootstrap(before, after, "reversal_oscillation_rate", n_resamples=10)
    assert steps["M1"]["exact"] is None  # a share of timesteps is no binomial count
    with pytest.raises(ValueError, match="episodes before"):
        paired_bootstrap([_rows([0, 1])], [_rows([0])], "freezing_rate")


def test_t_interval_over_seeds() -> None:
    t = t_interval([10.0, 12.0, 14.0])
    assert t["mean"] == 12.0 and t["n"] == 3
    assert t["hi"] - t["mean"] == pytest.approx(4.302653 * 2.0 / np.sqrt(3), rel=1e-5)
    assert t_interval([5.0]) == {"mean": 5.0, "lo": 5.0, "hi": 5.0, "n": 1}
    assert t_interval([None])["mean"] is None


def test_the_command_line_builds_the_config(tmp_path) -> None:
    args = build_parser().parse_args(
        ["--seeds", "3,4", "--rows", "oscillation", "--oscillation-ne", "5,10",
         "--out", str(tmp_path)]
    )
    config = config_from_args(args)
    assert config.seeds == (3, 4) and config.rows == ("oscillation",)
    assert config.oscillation_detection_episodes == (5, 10)
    assert main(["--expert", str(tmp_path / "missing.zip"), "--out", str(tmp_path / "o")]) == 2


# ---------------------------------------------------------------------------- a real run
@pytest.mark.slow
def test_a_tiny_run_writes_the_report(tmp_path) -> None:
    config = Table2Config(
        out=str(tmp_path / "t2"),
        seeds=(0,),
        rows=("freezing", "oscillation"),
        n_iter=1,
        n_trajectories=2,
        n_eval_episodes=2,
        n_detection_episodes=4,
        oscillation_detection_episodes=(2, 4),
        n_test_episodes=4,
        n_side_episodes=2,
        n_expert_episodes=2,
    )
    result = run_table2(config, expert=spin_or_steer_expert(), command="table2 ...",
                        verbose=False)
    out = result.out
    data = json.loads((out / "results.json").read_text())
    assert data["command"] == "table2 ..."
    assert set(data["per_seed"]) == {"freezing", "oscillation"}
    assert set(data["expert"]["per_scenario"]) >= {"crowd", "blockade", "doorway"}
    for row in ("freezing", "oscillation"):
        entry = data["per_seed"][row]["0"]
        assert entry["scenarios"] == ROWS[row].scenarios(result.curriculum)
        assert len(entry["candidates"]) == (18 if row == "freezing" else 12)
        det = set(range(entry["detection_seeds"][0], entry["detection_seeds"][1] + 1))
        held = set(range(entry["heldout_seeds"][0], entry["heldout_seeds"][1] + 1))
        assert det and held and not det & held
        fix = entry["fix"]
        if fix is None:
            continue
        assert fix["N+"] == len(fix["nodes_changed"]) + len(fix["nodes_added"]) > 0
        assert fix["before"]["n_episodes"] == fix["after"]["n_episodes"] == 4
        for part in ("before", "after"):  # the kept rows give the fix report's numbers
            rows = fix["episodes"][part]
            assert len(rows) == 4
            for m in ("freezing_rate", "stall_rate", "reversal_oscillation_rate",
                      "oscillation_rate", "mean_abs_delta_omega"):
                assert pooled_value(rows, m) == pytest.approx(fix[part][m]), m
        assert set(fix["efficiency"]) == set(BEHAVIOUR_METRICS[ROWS[row].behaviour])
        assert fix["n_leaves"]["before"] == (fix["N1"] + 1) // 2
        pooled = data["aggregate"][row]["pooled"][entry["target_metric"]]
        assert pooled["n_episodes"] == 4
        with gzip.open(out / "trees" / f"{row}-seed0-fixed.dot.gz", "rt") as fh:
            dot = fh.read()
        assert dot.startswith("digraph") and "penwidth" in dot
        with gzip.open(out / "trees" / f"{row}-seed0-fixed.json.gz", "rt") as fh:
            tree = DecisionTree.from_dict(json.load(fh))
        assert tree.n_nodes == fix["N2"]
        assert (out / "trees" / f"{row}-seed0-original.json.gz").is_file()
    # the spinning expert makes zero-linear leaves, so the freezing grid changes something
    assert any(c["n_plus"] > 0 for c in data["per_seed"]["freezing"]["0"]["candidates"])
    assert data["per_seed"]["oscillation"]["0"]["target_metric"] == "reversal_oscillation_rate"
    readme = (out / "README.md").read_text()
    assert "table2 ..." in readme and "## Table II" in readme and "paper" in readme
    assert "## How local the fixes are" in readme and "`stall_rate`" in readme
    # the report is rebuilt from results.json alone, to the same text
    (out / "README.md").write_text("stale")
    rewrite_report(out)
    assert (out / "README.md").read_text() == readme
    with pytest.raises(ReportError, match="pass --overwrite"):
        run_table2(config, expert=spin_or_steer_expert(), verbose=False)
    # with overwrite, the report is replaced and other files in the folder are kept
    (out / "notes.txt").write_text("mine")
    again = run_table2(replace(config, overwrite=True), expert=spin_or_steer_expert(),
                       command="table2 ...", verbose=False)
    assert (again.out / "notes.txt").read_text() == "mine"
    rerun = json.loads((out / "results.json").read_text())["per_seed"]
    for row in ("freezing", "oscillation"):  # the same seeds give the same numbers
        assert rerun[row]["0"]["candidates"] == data["per_seed"][row]["0"]["candidates"]
        assert rerun[row]["0"]["fix"] == data["per_seed"][row]["0"]["fix"]
