"""Table I: settings, intervals, the sweep's refit protocol, the size curve, the statements and
the report, and a tiny run end to end."""

from __future__ import annotations

import csv
import json

import numpy as np
import pytest

from msviper_gym.experiments.table1 import (
    METHODS,
    PAPER_TABLE1,
    Table1Config,
    Table1Error,
    paper_row,
    run_table1,
)
from msviper_gym.experiments.table1.curves import size_against_samples
from msviper_gym.experiments.table1.findings import (
    aggregate,
    capacity_to_reach,
    episode_info_measures,
    findings,
    paired_difference,
    size_curve_summary,
    sweep_summary,
    target_check,
)
from msviper_gym.experiments.table1.intervals import bootstrap_interval, t_interval
from msviper_gym.experiments.table1.run import expert_env_kwargs
from msviper_gym.experiments.table1.sweep import RefitMismatchError, refit_trees
from msviper_gym.experiments.table1.write import sweep_panels, write_report
from msviper_gym.experts import as_expert

GOAL_ANGLE = 211  # feature index of the goal angle in the 213-feature observation
N_ACTIONS = 15


def steer(obs: np.ndarray) -> np.ndarray:
    """A batched goal-seeking expert: turn toward the goal, else drive forward."""
    angle = obs[:, GOAL_ANGLE]
    return np.where(angle > 0.3, 4, np.where(angle < -0.3, 0, 2))


def steer_logits(obs: np.ndarray) -> np.ndarray:
    """Logits that make ``steer``'s action the likely one (for the Q-DAgger weights)."""
    logits = np.zeros((obs.shape[0], N_ACTIONS))
    logits[np.arange(obs.shape[0]), steer(obs)] = 3.0 + np.abs(obs[:, GOAL_ANGLE])
    return logits


# ---------------------------------------------------------------------------- settings
def test_bad_settings_are_refused() -> None:
    with pytest.raises(Table1Error, match="give n_iter or budget, not both"):
        Table1Config(n_iter=2).validate()
    Table1Config(n_iter=2, budget=None).validate()
    with pytest.raises(Table1Error, match=r"unknown method 'msvipr'.*Did you mean 'msviper'"):
        Table1Config(methods=("msvipr",)).validate()
    with pytest.raises(Table1Error, match="capacities must be a non-empty list of positive"):
        Table1Config(capacities=(0, 16)).validate()
    with pytest.raises(Table1Error, match="max_leaf_nodes must be a positive integer"):
        Table1Config(max_leaf_nodes=0).validate()
    with pytest.raises(Table1Error, match="methods must be distinct"):
        Table1Config(methods=("bc", "bc")).validate()


def test_defaults_are_ours_and_every_method_shares_budget_and_capacity() -> None:
    c = Table1Config()
    assert c.methods == METHODS and "bc-aggregated" in c.methods
    assert (c.budget, c.max_leaf_nodes) == (400, 128)
    # N, M, n_s, n_cv are left to the presets, so their budgets hold
    assert (c.n_iter, c.n_trajectories, c.sample_size, c.n_eval_episodes) == (None,) * 4
    assert c.capacities == (16, 32, 64, 128, 256, 512)


def test_the_expert_manifest_gives_the_env_kwargs(tmp_path) -> None:
    (tmp_path / "expert.zip").write_bytes(b"")
    assert expert_env_kwargs(tmp_path / "expert.zip") == {}
    (tmp_path / "manifest.json").write_text(json.dumps({"env_kwargs": {"action_set": "standard"}}))
    assert expert_env_kwargs(tmp_path / "expert.zip") == {"action_set": "standard"}
    (tmp_path / "manifest.json").write_text(json.dumps({"env_kwargs": [1]}))
    with pytest.raises(Table1Error, match="env_kwargs must be a mapping"):
        expert_env_kwargs(tmp_path / "expert.zip")


# ---------------------------------------------------------------------------- intervals
def test_t_interval_is_the_students_t_interval_over_values() -> None:
    iv = t_interval([1.0, 2.0, 3.0])
    half = 4.302652729911275 / np.sqrt(3)  # t(0.975, 2) x std 1 / sqrt(3)
    assert iv["mean"] == 2.0 and iv["std"] == pytest.approx(1.0)
    assert (iv["lo"], iv["hi"]) == pytest.approx((2 - half, 2 + half))
    one = t_interval([0.5])
    assert one["mean"] == 0.5 and one["lo"] is None and one["hi"] is None
    assert t_interval([])["mean"] is None


def test_bootstrap_over_episodes_keeps_seeds_as_strata_and_is_seeded() -> None:
    rng = np.random.default_rng(0)
    seeds = [
        [{"reward": float(r), "length": int(n), "success": bool(r > 0)}
         for r, n in zip(rng.normal(m, 1, 40), rng.integers(50, 150, 40), strict=True)]
        for m in (1.0, 3.0)
    ]
    iv = bootstrap_interval(seeds, "reward_per_timestep")
    per_seed = [sum(r["reward"] for r in g) / sum(r["length"] for r in g) for g in seeds]
    assert iv["mean"] == pytest.approx(np.mean(per_seed))  # ratio per seed, then the mean
    assert iv["lo"] < iv["mean"] < iv["hi"]
    assert bootstrap_interval(seeds, "reward_per_timestep") == iv  # fixed seed: same interval
    s = bootstrap_interval(seeds, "success")
    assert 0 <= s["lo"] <= s["mean"] <= s["hi"] <= 1
    # constant episodes give a zero-width interval
    flat = [[{"reward": 1.0, "length": 10}] * 5]
    assert bootstrap_interval(flat, "reward_per_timestep")["lo"] == pytest.approx(0.1)


# ---------------------------------------------------------------------------- synthetic run data
def _episodes(rpt: float, success: float, n: int = 20) -> list[dict]:
    k = round(success * n)
    return [{"reward": rpt * 100 + (0.5 if i % 2 else -0.5), "length": 100,
             "success": i < k, "collision": i >= k, "episode_time": 10.0} for i in range(n)]


def _entry(rpt: float, success: float, nodes: int | None) -> dict:
    return {"reward_per_timestep": rpt, "success_rate": success, "collision_rate": 1 - success,
            "episode_time": 10.0, "nodes": nodes, "depth": 5 if nodes else None,
            "episodes": _episodes(rpt, success)}


def synthetic_data(methods=("msviper", "ssviper"), env_id: str = "MSViper/Indoor-v0") -> dict:
    """Three seeds; MSVIPER above SSVIPER by 0.01 at every capacity in every seed."""
    per_seed = {}
    for s in range(3):
        row = {"expert": _entry(0.15 + 0.002 * s, 0.95, None)}
        for m in methods:
            base = 0.13 if m == "msviper" else 0.12
            e = _entry(base + 0.002 * s, 0.9, 255)
            e["sweep"] = {
                str(c): {**_entry(base + 0.002 * s - 0.01 * (3 - k), 0.8 + 0.03 * k,
                                  2 * c - 1), "depth": k + 3}
                for k, c in enumerate((16, 64, 128, 256))
            }
            e["size_curve"] = [{"samples": n, "nodes": n // (4 if m == "msviper" else 3),
                                "depth": 9} for n in (100, 200)]
            e.update(best_index=3, total_samples=5000, fit_time=1.0, final_stage_rows=900,
                     history=[{"wall_time": 2.5}, {"wall_time": 4.0}])
            row[m] = e
        row["_seeds"] = {"test_seeds": [10 * s, 10 * s + 19]}
        per_seed[str(s)] = row
    return {
        "command": "msviper experiment table1 (synthetic)",
        "config": {**Table1Config(methods=tuple(methods), env_id=env_id).__dict__,
                   "methods": list(methods)},
        "scenarios": ["empty", "crowd"],
        "final_stage": "crowd",
        "expert": {"path": "expert.zip", "fingerprint": "f", "env_kwargs": {}, "n_actions": 15},
        "per_seed": per_seed,
        "wall_time": 1.0,
        "machine": "test",
    }


def test_aggregates_pair_differences_and_capacities_from_the_data() -> None:
    data = synthetic_data()
    agg = aggregate(data)
    assert agg["msviper"]["reward_per_timestep"]["mean"] == pytest.approx(0.132)
    assert agg["msviper"]["reward_per_timestep"]["boot"]["lo"] < 0.132
    assert agg["expert"]["nodes"]["mean"] is None
    d = paired_difference(data, "msviper", "ssviper")
    assert d["mean"] == pytest.approx(0.01) and d["wins"] == 3
    assert d["std"] == pytest.approx(0.0, abs=1e-12)  # the same gap in every seed
    assert d["boot"]["lo"] <= 0.01 <= d["boot"]["hi"]
    sweep = sweep_summary(data)
    assert list(sweep["msviper"]) == ["16", "64", "128", "256"]
    assert sweep["msviper"]["64"]["nodes"]["mean"] == 127
    at = paired_difference(data, "msviper", "ssviper", capacity="16")
    assert at["mean"] == pytest.approx(0.01)
    # 90% of the expert's 0.152 is 0.1368: MSVIPER's means are 0.102, 0.112, 0.122, 0.132
    reach = capacity_to_reach(sweep, "msviper", 0.9 * 0.152)
    assert reach == {"target": pytest.approx(0.1368), "mean_reaches": None,
                     "lower_bound_reaches": None}
    reach = capacity_to_reach(sweep, "msviper", 0.12)
    assert reach["mean_reaches"] == 128 and reach["lower_bound_reaches"] == 256
    curves = size_curve_summary(data)
    assert curves["msviper"][200]["mean"] == 50 and curves["ssviper"][200]["mean"] == 66
    t = target_check(agg)
    assert t["reward_share"] == pytest.approx(0.132 / 0.152)
    assert not t["reward_met"] and t["success_met"] and t["nodes_met"]  # 5 points: within


def test_findings_say_what_the_numbers_show_either_way() -> None:
    data = synthetic_data()
    text = " ".join(findings(data, aggregate(data)))
    assert "MSVIPER is higher (the t interval excludes 0)" in text
    assert "87% of the expert's" in text and "(not met: ≥ 95%)" in text
    # swap the methods: the statement turns around
    for row in data["per_seed"].values():
        row["msviper"], row["ssviper"] = row["ssviper"], row["msviper"]
    text = " ".join(findings(data, aggregate(data)))
    assert "MSVIPER is lower (the t interval excludes 0)" in text


# ---------------------------------------------------------------------------- the paper's row
def test_the_paper_row_is_the_one_of_the_env() -> None:
    indoor, ff = paper_row("MSViper/Indoor-v0"), paper_row("MSViper/FindFollow-v0")
    assert indoor.environment == "Obstacle Avoidance" and indoor.rows == PAPER_TABLE1
    assert ff.environment == "Find & Follow"
    # the paper's Table I, find & follow rows
    assert ff.rows["expert"]["reward_per_timestep"] == 0.464
    assert (ff.rows["ssviper"]["reward_per_timestep"], ff.rows["ssviper"]["nodes"],
            ff.rows["ssviper"]["depth"]) == (0.097, 2073, 22)
    assert (ff.rows["msviper"]["reward_per_timestep"], ff.rows["msviper"]["nodes"],
            ff.rows["msviper"]["depth"]) == (0.19, 1681, 20)
    # issue 8's bars are Indoor's; no issue set any for FindFollow
    assert indoor.targets == {"share": 0.95, "points": 0.05, "max_nodes": 411}
    assert ff.targets is None
    assert paper_row("CartPole-v1") is None


def test_findings_and_report_name_the_paper_row_of_the_env(tmp_path) -> None:
    data = synthetic_data(env_id="MSViper/FindFollow-v0")
    text = " ".join(findings(data, aggregate(data)))
    assert "The paper (Find & Follow): 0.19 vs 0.097, MSVIPER higher." in text
    assert "(paper: 41%)" in text and "(paper: 21%)" in text  # 0.19 / 0.464, 0.097 / 0.464
    assert "1,681 vs 2,073, uncapped" in text
    assert "Target" not in text and "411" not in text and "0.30 vs 0.23" not in text
    write_report(data, tmp_path)
    readme = (tmp_path / "README.md").read_text()
    assert "its Find & Follow row of Table I" in readme
    assert "| Expert NN | 0.152 [" in readme and "| 0.464 | 100% | n/a | n/a |" in readme
    assert "| 0.19 | 41% | 1681 | 20 |" in readme and "| 0.097 | 21% | 2073 | 22 |" in readme
    assert "obstacle" not in readme.lower() and "`empty`/`static`" not in readme
    # Indoor keeps its row and its targets
    indoor = synthetic_data()
    text = " ".join(findings(indoor, aggregate(indoor)))
    assert "The paper (Obstacle Avoidance): 0.30 vs 0.23, MSVIPER higher." in text
    assert "(not met: ≥ 95%)" in text and "411 vs 2,651, uncapped" in text
    # an env the paper has no row for: ours alone
    other = synthetic_data(env_id="CartPole-v1")
    text = " ".join(findings(other, aggregate(other)))
    assert "paper" not in text.lower()
    write_report(other, tmp_path / "other")
    assert "Table I has no row for `CartPole-v1`" in (tmp_path / "other" / "README.md").read_text()


def test_a_declared_episode_measure_is_aggregated_and_shown(tmp_path) -> None:
    data = synthetic_data(env_id="MSViper/FindFollow-v0")
    for row in data["per_seed"].values():
        for k, (_name, e) in enumerate(r for r in row.items() if r[0] != "_seeds"):
            share = 0.8 - 0.1 * k
            for i, ep in enumerate(e["episodes"]):
                ep["following_share"] = share + (0.05 if i % 2 else -0.05)
            e["mean_following_share"] = share
    assert episode_info_measures(data) == ["following_share"]
    agg = aggregate(data)
    assert agg["expert"]["mean_following_share"]["mean"] == pytest.approx(0.8)
    assert agg["ssviper"]["mean_following_share"]["boot"]["mean"] == pytest.approx(0.6)
    text = " ".join(findings(data, agg))
    assert "following share 70% (expert 80%)" in text
    write_report(data, tmp_path)
    readme = (tmp_path / "README.md").read_text()
    assert "following share [t]" in readme and "the env's per-episode `following_share`" in readme
    # a measure some test lacks is not one
    del data["per_seed"]["1"]["msviper"]["episodes"][0]["following_share"]
    assert episode_info_measures(data) == []


def test_the_report_gives_the_final_stage_share_of_the_selected_draws(tmp_path) -> None:
    data = synthetic_data()
    for row in data["per_seed"].values():
        row["msviper"]["best_index"] = 1
        row["msviper"]["history"][1]["stages"] = [
            {"scenario": "empty", "drawn": 300}, {"scenario": "crowd", "drawn": 100}]
        row["ssviper"]["best_index"] = 1
        row["ssviper"]["history"][1]["stages"] = [{"scenario": "crowd", "drawn": 400}]
    write_report(data, tmp_path)
    assert ("fit on D' with these shares of `crowd` rows (mean over seeds; the rest from "
            "`empty`): MSVIPER 25%, SSVIPER 100%.") in (tmp_path / "README.md").read_text()


def test_the_analysis_linked_is_the_one_of_the_same_env(tmp_path) -> None:
    parent = tmp_path / "table1"
    (parent / "findfollow").mkdir(parents=True)
    (parent / "ANALYSIS.md").write_text("# Indoor analysis\n")
    (parent / "results.json").write_text(json.dumps({"config": {"env_id": "MSViper/Indoor-v0"}}))
    write_report(synthetic_data(env_id="MSViper/FindFollow-v0"), parent / "findfollow")
    assert "ANALYSIS.md" not in (parent / "findfollow" / "README.md").read_text()
    (parent / "findfollow" / "ANALYSIS.md").write_text("# FindFollow analysis\n")
    write_report(synthetic_data(env_id="MSViper/FindFollow-v0"), parent / "findfollow")
    assert "[`ANALYSIS.md`](ANALYSIS.md)" in (parent / "findfollow" / "README.md").read_text()
    write_report(synthetic_data(), parent / "standard")  # a variant of the parent's table
    assert "[`../ANALYSIS.md`](../ANALYSIS.md)" in (parent / "standard" / "README.md").read_text()
    # the parent's report links the reports in its subfolders
    for sub in ("findfollow", "standard"):
        (parent / sub / "results.json").write_text(json.dumps(
            synthetic_data(env_id=f"MSViper/{sub}-v0")))
    write_report(synthetic_data(), parent)
    assert ("Other Table I reports in this folder: [`findfollow/`](findfollow/README.md) "
            "(`MSViper/findfollow-v0`, expert `expert.zip`); [`standard/`](standard/README.md)"
            in (parent / "README.md").read_text())


def test_the_sweep_figure_data_are_the_sweep_means_and_bands() -> None:
    data = synthetic_data()
    agg, sweep = aggregate(data), sweep_summary(data)
    reward, success = sweep_panels(data, sweep, agg)
    x, mean, lo, hi = reward["curves"]["MSVIPER"]
    assert x == [31, 127, 255, 511]  # mean nodes, not leaves
    assert mean == pytest.approx([0.102, 0.112, 0.122, 0.132])
    assert all(a <= m <= b for a, m, b in zip(lo, mean, hi, strict=True))
    assert reward["lines"]["Expert NN"][0] == pytest.approx(0.152)
    assert success["percent"] and success["curves"]["SSVIPER"][1][0] == pytest.approx(0.8)


def test_the_report_is_drawn_from_the_data_alone(tmp_path) -> None:
    data = synthetic_data()
    write_report(data, tmp_path)
    readme = (tmp_path / "README.md").read_text()
    for part in ("## Results at the default capacity", "## Capacity sweep",
                 "a refit, not a re-run", "At equal capacity, is MSVIPER ≥ SSVIPER?",
                 "Capacity needed to reach 90% of the expert's reward/ts",
                 "the same final-stage states", "**our defaults**", "[t]", "[boot]"):
        assert part in readme, part
    assert "the paper's settings" not in readme
    for name in ("capacity_sweep.png", "size_vs_samples.png"):
        assert (tmp_path / name).stat().st_size > 1000
    with (tmp_path / "capacity_sweep.csv").open() as handle:
        rows = list(csv.DictReader(handle))
    assert len(rows) == 2 * 3 * 4  # methods x seeds x capacities
    # distil time: the iterations' own times summed (true after a resume), not fit_time
    assert "| 0 | MSVIPER | 0.130 | 90% | 10% | 255 | 5 | 3 | 5000 | 6 |" in readme
    assert "the distillation iterations took 39 s in all" in readme  # 2 methods x 3 seeds x 6.5


# ---------------------------------------------------------------------------- protocols on D
def _fitted(tmp_path, preset: str = "msviper", **overrides):
    from msviper_gym.distill import make_distiller

    d = make_distiller(
        preset, scenarios=["empty", "crowd"], budget=8, n_trajectories=2, sample_size=300,
        n_eval_episodes=2, trajectory_length=40, eval_max_steps=40, max_leaf_nodes=16,
        run_dir=str(tmp_path / preset), seed=3, **overrides,
    )
    return d.fit(as_expert(steer, log_probs=steer_logits), env_id="MSViper/Indoor-v0")


@pytest.mark.slow
@pytest.mark.parametrize("preset", ["msviper", "viper"])
def test_the_refit_at_the_run_capacity_is_the_selected_tree(tmp_path, preset) -> None:
    d = _fitted(tmp_path, preset)
    trees = refit_trees(d, tmp_path / preset, [2, 4, 16, 64])
    assert trees[16].node_count == d.tree_.node_count
    assert np.array_equal(trees[16].feature, d.tree_.feature)
    leaves = [trees[c].n_leaves for c in (2, 4, 16, 64)]
    assert all(n <= c for n, c in zip(leaves, (2, 4, 16, 64), strict=True))
    assert leaves == sorted(leaves)  # more capacity, never fewer leaves on the same D'
    # a different draw is caught: the protocol checks itself
    d.seed = 4
    with pytest.raises(RefitMismatchError, match="is not the selected tree"):
        refit_trees(d, tmp_path / preset, [16])


def test_the_size_curve_uses_equal_samples_and_skips_counts_it_lacks() -> None:
    rng = np.random.default_rng(1)
    X = rng.normal(size=(500, 4)).astype(np.float32)
    y = (X[:, 0] > 0).astype(int) + (X[:, 1] > 1).astype(int)
    pts = size_against_samples(X, y, [50, 200, 1000], seed=0)
    assert [p["samples"] for p in pts] == [50, 200]
    assert pts == size_against_samples(X, y, [50, 200, 1000], seed=0)
    noisy = rng.integers(0, 3, 500)
    assert size_against_samples(X, noisy, [200], seed=0)[0]["nodes"] > pts[1]["nodes"]


# ---------------------------------------------------------------------------- a tiny run
@pytest.mark.slow
def test_a_tiny_two_seed_run_writes_the_report(tmp_path) -> None:
    config = Table1Config(
        out=str(tmp_path / "t1"), seeds=(0, 1), curriculum=("empty", "crowd"), budget=8,
        n_trajectories=2, sample_size=300, n_eval_episodes=2, n_test_episodes=3,
        trajectory_length=40, max_steps=40, max_leaf_nodes=16, capacities=(4, 16),
        curve_samples=(20, 40), methods=("msviper", "ssviper", "bc"),
    )
    expert = as_expert(steer, log_probs=steer_logits)
    result = run_table1(config, expert=expert, command="msviper experiment table1 ...",
                        verbose=False)
    out = result.out
    for rel in ("README.md", "results.json", "capacity_sweep.png", "size_vs_samples.png",
                "capacity_sweep.csv", "size_vs_samples.csv", ".gitignore"):
        assert (out / rel).is_file(), rel
    data = json.loads((out / "results.json").read_text())
    for seed in ("0", "1"):
        for m in ("msviper", "ssviper", "bc"):
            assert (out / "trees" / f"seed{seed}-{m}.json").is_file()
            e = data["per_seed"][seed][m]
            assert e["nodes"] <= 31 and len(e["episodes"]) == 3
            # the sweep's default-capacity point is the selected tree and its test
            assert e["sweep"]["16"]["nodes"] == e["nodes"]
            assert e["sweep"]["16"]["reward_per_timestep"] == e["reward_per_timestep"]
            assert e["sweep"]["4"]["nodes"] <= 7
    ms = data["per_seed"]["0"]["msviper"]
    assert ms["iterations"] == 4  # budget 8 / M 2, over two stages
    assert data["per_seed"]["0"]["bc"]["iterations"] == 1
    assert data["presets"]["bc"]["budget"] == 8 and data["presets"]["msviper"]["budget"] == 8
    assert data["per_seed"]["0"]["_seeds"]["test_seeds"] != data["per_seed"]["1"]["_seeds"][
        "test_seeds"]
    readme = (out / "README.md").read_text()
    assert "msviper experiment table1 ..." in readme
    assert data["paper"]["environment"] == "Obstacle Avoidance"
    # a resumed run reads every distillation and test back: the same numbers
    again = run_table1(Table1Config(**{**config.__dict__, "resume": True}), expert=expert,
                       verbose=False)
    def measured(per_seed: dict) -> dict:
        return {s: {m: (e.get("reward_per_timestep"), e.get("nodes"), e.get("episodes"),
                        e.get("sweep"), e.get("size_curve"))
                    for m, e in row.items() if m != "_seeds"} for s, row in per_seed.items()}

    assert measured(again.data["per_seed"]) == measured(data["per_seed"])


def test_rate_intervals_stay_between_zero_and_one() -> None:
    iv = t_interval([0.9, 1.0, 1.0], bounds=(0.0, 1.0))
    assert iv["hi"] == 1.0 and iv["lo"] < 0.9
    data = synthetic_data()
    for row in data["per_seed"].values():
        row["expert"]["success_rate"] = 1.0
    data["per_seed"]["0"]["expert"]["success_rate"] = 0.9
    assert aggregate(data)["expert"]["success_rate"]["hi"] == 1.0


@pytest.mark.slow
def test_a_tiny_findfollow_run_reports_its_paper_row_and_following_share(tmp_path) -> None:
    config = Table1Config(
        env_id="MSViper/FindFollow-v0", out=str(tmp_path / "ff"), seeds=(0,), budget=6,
        n_trajectories=2, sample_size=300, n_eval_episodes=2, n_test_episodes=3,
        trajectory_length=40, max_steps=40, max_leaf_nodes=16, capacities=(4, 16),
        curve_samples=(20,), methods=("msviper", "ssviper"),
    )
    result = run_table1(config, expert=as_expert(steer, log_probs=steer_logits), verbose=False)
    data = result.data
    assert data["scenarios"] == ["exit", "find", "follow"] and data["final_stage"] == "follow"
    assert data["paper"]["environment"] == "Find & Follow"
    assert data["paper"]["rows"]["msviper"]["nodes"] == 1681
    for name in ("expert", "msviper", "ssviper"):
        e = data["per_seed"]["0"][name]
        shares = [ep["following_share"] for ep in e["episodes"]]
        assert len(shares) == 3 and all(0.0 <= s <= 1.0 for s in shares)
        assert e["mean_following_share"] == pytest.approx(np.mean(shares))
    readme = (result.out / "README.md").read_text()
    assert "Find & Follow" in readme and "following share [t]" in readme
    assert "`exit`, `find`" in readme  # the earlier stages, named
