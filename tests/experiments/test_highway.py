"""The highway experiment (``msviper experiment highway``): its plumbing with tiny budgets.

The full run is the committed report in reports/highway/; here every piece is checked on its
own (the driving-info wrapper, the failure rule, the aggregation and the report) and one run
end to end with a rule-based expert on two scenarios, one episode each (slow: highway-env
steps at tens per second on a loaded machine).
"""

from __future__ import annotations

import json
from pathlib import Path
from types import SimpleNamespace
from typing import ClassVar

import gymnasium as gym
import numpy as np
import pytest

from msviper_gym.experiments import EXPERIMENTS, get_experiment
from msviper_gym.experiments.highway import (
    HighwayConfig,
    HighwayError,
    HighwayResult,
    fails,
    method_names,
    run_highway,
)
from msviper_gym.experiments.highway_env import DrivingInfo, HighwayFactory, highway_file
from msviper_gym.experiments.highway_report import aggregate, cross_failures, write_report

CURRICULUM = ["highway", "merge", "roundabout", "intersection"]


class _Road(gym.Env):
    """Three steps at speeds 20, 24, 28 m/s; the third crashes."""

    observation_space = gym.spaces.Box(-1.0, 1.0, (2,), np.float32)
    action_space = gym.spaces.Discrete(5)
    metadata: ClassVar[dict] = {"render_modes": []}

    def reset(self, *, seed=None, options=None):
        super().reset(seed=seed)
        self.t = 0
        return np.zeros(2, np.float32), {}

    def step(self, action):
        self.t += 1
        info = {"speed": 16.0 + 4.0 * self.t, "crashed": self.t == 3}
        return np.zeros(2, np.float32), 1.0, self.t == 3, False, info


def test_driving_info_adds_collision_and_the_running_mean_speed() -> None:
    env = DrivingInfo(_Road())
    assert env.metadata["episode_info_keys"] == ("mean_speed",)
    env.reset(seed=0)
    seen = [env.step(1)[4] for _ in range(3)]
    assert [i["collision"] for i in seen] == [False, False, True]
    assert [i["mean_speed"] for i in seen] == [20.0, 22.0, 24.0]
    env.reset(seed=1)
    assert env.step(1)[4]["mean_speed"] == 20.0  # reset starts a new mean


def test_highway_factory_makes_flat_named_envs_with_driving_info() -> None:
    factory = HighwayFactory(highway_file("envs/highway.toml"))
    assert factory.scenario_names() == CURRICULUM
    env = factory("merge", 0)
    assert isinstance(env, DrivingInfo)
    assert env.observation_space.shape == (25,)
    assert env.feature_layout.names[:2] == ("ego.presence", "ego.x")


def test_the_shipped_file_is_found_by_name_from_anywhere(tmp_path: Path, monkeypatch) -> None:
    monkeypatch.chdir(tmp_path)
    assert Path(highway_file("envs/highway.toml")).is_file()
    assert Path(highway_file(None)).name == "highway.toml"
    with pytest.raises(FileNotFoundError, match=r"no-such\.toml"):
        highway_file("envs/no-such.toml")


def test_methods_run_the_main_comparison_first() -> None:
    assert method_names(("msviper", "ssviper", "viper", "bc"), CURRICULUM) == [
        "msviper", "ssviper[intersection]", "viper", "bc",
        "ssviper[highway]", "ssviper[merge]", "ssviper[roundabout]"]
    assert method_names(("bc", "msviper"), ["a", "b"]) == ["msviper", "bc"]


@pytest.mark.parametrize(
    ("tree", "failed"),
    [
        ({"collision_rate": 0.29, "reward_per_timestep": 0.80}, False),  # +9 points
        ({"collision_rate": 0.31, "reward_per_timestep": 0.80}, True),   # +11 points
        ({"collision_rate": 0.00, "reward_per_timestep": 0.71}, True),   # < 90% of 0.80
        ({"collision_rate": 0.00, "reward_per_timestep": 0.73}, False),
    ],
)
def test_failure_rule(tree: dict, failed: bool) -> None:
    expert = {"collision_rate": 0.20, "reward_per_timestep": 0.80}
    assert fails(tree, expert) is failed


def test_config_is_registered_and_checked() -> None:
    assert "highway" in EXPERIMENTS
    assert get_experiment("highway").config_class() is HighwayConfig
    HighwayConfig().validate()
    with pytest.raises(HighwayError, match="give budget or n_iter"):
        HighwayConfig(budget=None).validate()
    with pytest.raises(HighwayError, match="Did you mean 'ssviper'"):
        HighwayConfig(methods=("ssvipr",)).validate()
    with pytest.raises(HighwayError, match="backend"):
        HighwayConfig(backend="threads").validate()


def _measure(reward: float, collision: float, speed: float = 25.0) -> dict:
    return {"n_episodes": 2, "reward_per_timestep": reward, "mean_reward": reward * 10,
            "mean_length": 10.0, "collision_rate": collision, "mean_speed": speed,
            "episodes": []}


def _synthetic(tmp_path: Path) -> HighwayResult:
    config = HighwayConfig(seeds=(0, 1), out=str(tmp_path))
    result = HighwayResult(config=config, out=tmp_path, curriculum=["a", "b"], hardest="b",
                           command="msviper experiment highway --seeds 0,1")
    for seed in (0, 1):
        result.per_seed[seed] = {
            "expert": {"a": _measure(0.8, 0.0), "b": _measure(0.6, 0.1)},
            "msviper": {"a": _measure(0.78, 0.0), "b": _measure(0.58, 0.1 + 0.1 * seed)},
            # trained on b alone: crashes in a in both seeds
            "ssviper[b]": {"a": _measure(0.5, 0.5), "b": _measure(0.6, 0.1)},
        }
        result.trees[seed] = {
            name: {"n_nodes": 7 + 2 * seed, "n_leaves": 4 + seed, "depth": 3, "fit_seconds": 1.0,
                   "test_seconds": 1.0, "n_samples": 100, "samples_per_scenario": {},
                   "selected": "b"}
            for name in ("msviper", "ssviper[b]")}
    result.finished_seeds = [0]
    return result


def test_aggregate_and_failures_over_seeds(tmp_path: Path) -> None:
    result = _synthetic(tmp_path)
    agg = aggregate(result)
    assert agg["msviper"]["b"]["collision_rate"]["mean"] == pytest.approx(0.15)
    assert agg["msviper"]["b"]["collision_rate"]["n"] == 2
    assert agg["msviper"]["all"]["reward_per_timestep"]["mean"] == pytest.approx(0.68)
    assert agg["msviper"]["tree"]["n_nodes"]["mean"] == pytest.approx(8.0)
    assert "tree" not in agg["expert"]
    result.aggregate = agg
    failures = cross_failures(result)
    assert "expert" not in failures
    assert failures["ssviper[b]"] == {"a": {"failed": 2, "seeds": 2}, "b": {"failed": 0, "seeds": 2}}
    # msviper's seed-1 collisions in b are +10 points, not more: not a failure
    assert failures["msviper"]["b"] == {"failed": 0, "seeds": 2}


def test_report_names_the_command_and_unfinished_seeds(tmp_path: Path) -> None:
    result = _synthetic(tmp_path)
    result.aggregate, result.failures = aggregate(result), cross_failures(result)
    write_report(result, expert_path=tmp_path / "expert.zip", env_file="envs/highway.toml")
    readme = (tmp_path / "README.md").read_text()
    assert "msviper experiment highway --seeds 0,1" in readme
    assert "not finished: [1]" in readme
    assert "SSVIPER[b] (hardest alone)" in readme
    data = json.loads((tmp_path / "results.json").read_text())
    assert data["failures"]["ssviper[b]"]["a"]["failed"] == 2
    assert data["finished_seeds"] == [0]


def _rule(obs: np.ndarray) -> np.ndarray:
    """FASTER (3) unless a vehicle is close ahead in the ego's lane, then SLOWER (4)."""
    obs = np.asarray(obs).reshape(len(obs), 5, 5)
    ahead = (obs[:, 1:, 0] > 0) & (obs[:, 1:, 1] > 0) & (obs[:, 1:, 1] < 0.15) & \
        (np.abs(obs[:, 1:, 2]) < 0.1)
    return np.where(ahead.any(axis=1), 4, 3).astype(np.int64)


def _q(obs: np.ndarray) -> np.ndarray:
    q = np.zeros((len(obs), 5))
    q[np.arange(len(obs)), _rule(obs)] = 1.0
    return q


@pytest.mark.slow
def test_a_tiny_run_end_to_end(tmp_path: Path) -> None:
    from msviper_gym.experts import CallableExpert
    from msviper_gym.seeds import test_seeds

    expert = CallableExpert(_rule, q_values=_q, name="rule")
    config = HighwayConfig(curriculum=("merge", "roundabout"), methods=("msviper", "ssviper"),
                           seeds=(0,), budget=2, n_trajectories=1, n_eval_episodes=1,
                           n_test_episodes=1, backend="inprocess", out=str(tmp_path / "r"))
    result = run_highway(config, expert=expert, verbose=False)
    assert result.finished_seeds == [0]
    assert list(result.per_seed[0]) == ["expert", "msviper", "ssviper[roundabout]",
                                        "ssviper[merge]"]
    for policy in result.per_seed[0].values():
        for sc in ("merge", "roundabout"):
            assert policy[sc]["n_episodes"] == 1
            assert policy[sc]["episodes"][0]["seed"] == test_seeds(0, 1)[0]
            assert 0.0 <= policy[sc]["collision_rate"] <= 1.0
            assert policy[sc]["mean_speed"] > 0
    assert result.trees[0]["msviper"]["n_leaves"] <= 32
    files = sorted(p.name for p in (result.out / "trees").iterdir())
    assert "seed0-ssviper-merge.json" in files
    assert (result.out / "README.md").read_text().count("## ") >= 4
    assert result.failures["ssviper[merge]"]["merge"]["seeds"] == 1


def test_missing_expert_is_one_line(tmp_path: Path) -> None:
    with pytest.raises(HighwayError, match="does not exist"):
        run_highway(HighwayConfig(expert=str(tmp_path / "none.zip"), out=str(tmp_path / "o")),
                    verbose=False)


def test_unknown_scenario_is_refused(tmp_path: Path) -> None:
    from msviper_gym.errors import MsviperError

    expert = SimpleNamespace(name="x")
    with pytest.raises(MsviperError, match="Did you mean 'merge'"):
        run_highway(HighwayConfig(curriculum=("merg",), out=str(tmp_path / "o")),
                    expert=expert, verbose=False)


def test_runs_of_different_seeds_merge_into_one_report(tmp_path: Path) -> None:
    from dataclasses import replace

    from msviper_gym.experiments.highway_report import merge_reports

    whole = _synthetic(tmp_path / "whole")
    runs = []
    for seed in (0, 1):
        part = _synthetic(tmp_path / f"run{seed}")
        part.config = replace(part.config, seeds=(seed,), out=str(part.out))
        part.command = f"msviper experiment highway --seeds {seed}"
        part.per_seed = {seed: part.per_seed[seed]}
        part.trees = {seed: part.trees[seed]}
        part.finished_seeds = [seed]
        part.aggregate, part.failures = aggregate(part), cross_failures(part)
        part.out.mkdir(parents=True)
        (part.out / "trees").mkdir()
        (part.out / "trees" / f"seed{seed}-msviper.json").write_text("{}")
        write_report(part, expert_path=Path("experts/highway/expert.zip"),
                     env_file="envs/highway.toml")
        runs.append(part.out)
    merged = merge_reports(tmp_path / "merged", runs)
    assert merged.finished_seeds == [0, 1] and merged.config.seeds == (0, 1)
    assert merged.failures == cross_failures(whole)
    assert merged.aggregate["msviper"]["b"]["collision_rate"]["mean"] == pytest.approx(0.15)
    readme = (tmp_path / "merged" / "README.md").read_text()
    assert "--seeds 0\nmsviper experiment highway --seeds 1" in readme
    assert "Merged from 2 runs" in readme and "All 2 seeds finished" in readme
    assert sorted(p.name for p in (tmp_path / "merged" / "trees").iterdir()) == [
        "seed0-msviper.json", "seed1-msviper.json"]
    other = _synthetic(tmp_path / "other")
    other.config = replace(other.config, max_leaves=64)
    other.out.mkdir()
    write_report(other, expert_path=Path("e.zip"), env_file="envs/highway.toml")
    with pytest.raises(HighwayError, match="max_leaves = 64"):
        merge_reports(tmp_path / "m2", [runs[0], other.out])


def test_selection_stages_reach_every_distiller() -> None:
    from msviper_gym.experiments.highway import _distiller

    for method in method_names(METHODS_ALL, CURRICULUM):
        d = _distiller(method, HighwayConfig(selection="all"), CURRICULUM, 0)
        assert d.eval_scenarios == "all" and d.max_leaf_nodes == 32
    assert _distiller("msviper", HighwayConfig(), CURRICULUM, 0).eval_scenarios == "final"
    with pytest.raises(HighwayError, match="selection"):
        HighwayConfig(selection="best").validate()


METHODS_ALL = ("msviper", "ssviper", "viper", "bc")
