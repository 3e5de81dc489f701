"""Table I: the computed statements, the equal-samples comparison, and a tiny two-seed run."""

from __future__ import annotations

import csv
import json

import numpy as np
import pytest

from msviper_gym.experiments.table1 import (
    PAPER_TABLE1,
    Table1Config,
    Table1Error,
    findings,
    run_table1,
    size_at_equal_samples,
)
from msviper_gym.experts import as_expert

GOAL_ANGLE = 211  # feature index of the goal angle in the 213-feature observation
N_ACTIONS = 15


def steer(obs: np.ndarray) -> np.ndarray:
    """A batched goal-seeking expert: turn toward the goal, else drive forward."""
    angle = obs[:, GOAL_ANGLE]
    return np.where(angle > 0.3, 4, np.where(angle < -0.3, 0, 2))


def steer_logits(obs: np.ndarray) -> np.ndarray:
    """Logits that make ``steer``'s action the likely one (for VIPER's weighting)."""
    logits = np.zeros((obs.shape[0], N_ACTIONS))
    logits[np.arange(obs.shape[0]), steer(obs)] = 3.0 + np.abs(obs[:, GOAL_ANGLE])
    return logits


def measures(reward: float, nodes: int | None, depth: int | None, time: float) -> dict:
    return {"reward_per_timestep": reward, "nodes": nodes, "depth": depth, "episode_time": time}


# ---------------------------------------------------------------------------- findings
def test_findings_state_what_the_numbers_show_either_way() -> None:
    like_paper = {
        "expert": measures(0.29, None, None, 7.8),
        "ssviper": measures(0.23, 2651, 25, 8.8),
        "msviper": measures(0.30, 411, 16, 7.6),
    }
    text = " ".join(findings(like_paper))
    assert "MSVIPER's tree has 6.5× fewer nodes than SSVIPER's (411 vs 2651)" in text
    assert "MSVIPER's tree is shallower than SSVIPER's: depth 16 vs 25" in text
    assert "MSVIPER's reward/ts (test) is higher than SSVIPER's by 0.070" in text
    assert "MSVIPER's reward/ts is 103% of the expert's" in text

    unlike_paper = {
        "expert": measures(0.15, None, None, 13.9),
        "ssviper": measures(0.095, 6649, 25, 12.9),
        "msviper": measures(0.064, 13907, 30.5, 12.8),
        "bc": measures(0.02, 900, 12, 20.0),
    }
    lines = findings(unlike_paper)
    text = " ".join(lines)
    assert "MSVIPER's tree has 2.1× more nodes than SSVIPER's (13907 vs 6649)" in text
    assert "fewer nodes than SSVIPER's" not in text
    assert "MSVIPER's tree is deeper than SSVIPER's: depth 30.5 vs 25" in text
    assert "MSVIPER's reward/ts (test) is lower than SSVIPER's by 0.031" in text
    assert "BC's reward/ts is 0.020, 900 nodes: lower than MSVIPER's (0.064)" in text
    assert "MSVIPER's reward/ts is 43% of the expert's" in text

    negative = {"expert": measures(-0.1, None, None, 3.0), "msviper": measures(0.05, 10, 2, 3.0)}
    assert "no ratio" in " ".join(findings(negative))


def test_findings_count_seeds() -> None:
    ours = {"ssviper": measures(0.2, 100, 10, 5.0), "msviper": measures(0.2, 90, 9, 5.0)}
    per_seed = {
        "ssviper": [measures(0.2, 100, 10, 5), measures(0.1, 80, 9, 5), measures(0.3, 120, 11, 5)],
        "msviper": [measures(0.3, 90, 9, 5), measures(0.1, 85, 9, 5), measures(0.2, 95, 9, 5)],
    }
    text = " ".join(findings(ours, per_seed=per_seed))
    assert "smaller than SSVIPER's in 2 of 3 seeds" in text
    assert "reward/ts is higher in 1 of 3" in text
    assert "equal to three decimals" in text


def test_size_at_equal_samples_interpolates_over_the_common_range() -> None:
    ss = [[{"samples": s, "nodes": 2 * s} for s in (100, 200, 300)]]
    ms = [
        [{"samples": s, "nodes": s} for s in (50, 150, 250, 350)],
        [{"samples": s + 10, "nodes": s + 10} for s in (50, 150, 250, 350)],
    ]
    out = size_at_equal_samples(ss, ms)
    assert out["points"] == 3 and out["msviper_smaller"] == 3
    assert out["median_ratio"] == pytest.approx(2.0, rel=0.05)
    assert "smaller than SSVIPER's at 3 of 3 points" in out["text"]
    reverse = size_at_equal_samples(ms, ss)
    assert reverse["msviper_smaller"] == 0 and "(MSVIPER larger)" in reverse["text"]
    apart = size_at_equal_samples(ss, [[{"samples": 1000, "nodes": 5}]])
    assert apart["points"] == 0 and "do not overlap" in apart["text"]


def test_bad_settings_are_refused() -> None:
    with pytest.raises(Table1Error, match="seeds must be a non-empty list"):
        Table1Config(seeds=()).validate()
    with pytest.raises(Table1Error, match="repeat"):
        Table1Config(seeds=(1, 1)).validate()
    with pytest.raises(Table1Error, match="sample_size must be a positive integer"):
        Table1Config(sample_size=0).validate()
    with pytest.raises(Table1Error, match="--viper-iter needs --with-viper"):
        Table1Config(viper_iter=3).validate()
    with pytest.raises(Table1Error, match="too large"):
        Table1Config(seeds=(10**6,)).validate()
    assert Table1Config().methods == ("ssviper", "msviper", "bc")
    assert Table1Config(with_viper=True).methods[-1] == "viper"
    paper = (
        Table1Config().n_iter,
        Table1Config().n_trajectories,
        Table1Config().sample_size,
        Table1Config().n_eval_episodes,
    )
    assert paper == (10, 10, 30_000, 20)  # the defaults are the paper's settings


# ---------------------------------------------------------------------------- a tiny run
@pytest.mark.slow
def test_a_tiny_two_seed_run_writes_the_report(tmp_path) -> None:
    config = Table1Config(
        out=str(tmp_path / "t1"),
        seeds=(0, 1),
        curriculum=("empty", "crowd"),
        n_iter=2,
        n_trajectories=2,
        sample_size=300,
        n_eval_episodes=2,
        n_test_episodes=3,
        with_viper=True,
        viper_iter=2,
        trajectory_length=40,
        max_steps=40,
    )
    expert = as_expert(steer, log_probs=steer_logits)
    result = run_table1(
        config, expert=expert, command="msviper experiment table1 ...", verbose=False
    )
    out = result.out
    for rel in ("README.md", "results.json", "size_vs_samples.png", "size_vs_samples.csv"):
        assert (out / rel).is_file(), rel
    for seed in (0, 1):
        for method in ("ssviper", "msviper", "bc", "viper"):
            assert (out / "trees" / f"seed{seed}-{method}.json").is_file()
    # aggregates are the mean and sample std of the per-seed values
    for name in ("expert", "ssviper", "msviper", "bc", "viper"):
        values = result.values(name, "reward_per_timestep")
        agg = result.aggregate[name]["reward_per_timestep"]
        assert agg["mean"] == pytest.approx(np.mean(values))
        assert agg["std"] == pytest.approx(np.std(values, ddof=1))
    assert result.aggregate["expert"]["nodes"]["mean"] is None
    ms = result.per_seed[0]["msviper"]
    assert len(ms["history"]) == 4 and ms["iterations"] == 4  # N x |E|
    assert len(result.per_seed[0]["ssviper"]["history"]) == 2
    assert len(result.per_seed[0]["bc"]["history"]) == 1
    assert len(result.per_seed[0]["viper"]["history"]) == 2
    # different seeds meet different test episodes
    assert result.per_seed[0]["_seeds"]["test_seeds"] != result.per_seed[1]["_seeds"]["test_seeds"]

    readme = (out / "README.md").read_text()
    assert "msviper experiment table1 ..." in readme
    assert "**not** the paper's" in readme and "VIPER ran 2 iterations, fewer than" in readme
    rows = [line for line in readme.splitlines() if line.startswith("| Expert NN |")]
    cells = [c.strip() for c in rows[0].strip("|").split("|")]
    assert cells[2] == f"{PAPER_TABLE1['expert']['reward_per_timestep']:.2f}"  # paper beside
    assert "±" in cells[1]
    ss_nodes = result.aggregate["ssviper"]["nodes"]["mean"]
    ms_nodes = result.aggregate["msviper"]["nodes"]["mean"]
    word = "fewer" if ms_nodes < ss_nodes else "more" if ms_nodes > ss_nodes else "same size"
    assert word in result.findings[0] and result.findings[0] in readme
    assert "At equal total samples" in readme or "do not overlap" in readme

    data = json.loads((out / "results.json").read_text())
    assert data["config"]["seeds"] == [0, 1] and data["viper_iterations"] == 2
    assert data["findings"] == result.findings
    with (out / "size_vs_samples.csv").open() as handle:
        lines = list(csv.DictReader(handle))
    assert len(lines) == 2 * (2 + 4)  # seeds x (SSVIPER + MSVIPER iterations)
    assert {row["method"] for row in lines} == {"ssviper", "msviper"}
