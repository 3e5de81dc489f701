"""Curriculum PPO training (``msviper_gym.training`` and ``msviper train``)."""

from __future__ import annotations

import argparse
import json
from pathlib import Path

import pytest

from msviper_gym.cli import main
from msviper_gym.cli.train import _budgets
from msviper_gym.training import (
    CurriculumStage,
    TrainingError,
    curriculum_stages,
    default_budgets,
    train_expert,
)

ENV_ID = "MSViper/Indoor-v0"
TINY_PPO = {"n_steps": 32, "batch_size": 32, "n_epochs": 1}


def test_stages_follow_the_scenario_file() -> None:
    stages = curriculum_stages(ENV_ID, default_budgets(ENV_ID))
    assert [s.scenario for s in stages] == ["empty", "static", "pedestrians", "crowd"]
    assert [s.timesteps for s in stages] == [300_000, 600_000, 900_000, 1_200_000]
    assert curriculum_stages(ENV_ID, {"empty": 5, "crowd": 7}, order=["empty", "crowd"]) == [
        CurriculumStage("empty", 5),
        CurriculumStage("crowd", 7),
    ]


@pytest.mark.parametrize(
    ("budgets", "order", "message"),
    [
        (100, ["empty", "crwd"], "Did you mean 'crowd'"),
        ([1, 2], None, "2 budgets for 4 stages"),
        ({"empty": 1}, ["empty", "static"], "no budget given for stage"),
        (0, ["empty"], "must be positive"),
    ],
)
def test_bad_stages_are_refused(budgets, order, message: str) -> None:
    with pytest.raises(TrainingError, match=message):
        curriculum_stages(ENV_ID, budgets, order=order)


def test_budget_parsing() -> None:
    assert _budgets("1000") == 1000
    assert _budgets("1,2,3,4") == [1, 2, 3, 4]
    assert _budgets("empty=5,crowd=7") == {"empty": 5, "crowd": 7}
    with pytest.raises(argparse.ArgumentTypeError, match="stage=N"):
        _budgets("many")


def test_unwritable_output_is_refused_before_training(tmp_path: Path) -> None:
    blocker = tmp_path / "file"
    blocker.write_text("not a directory")
    with pytest.raises(TrainingError, match="cannot write to output directory"):
        train_expert(ENV_ID, blocker / "out", stages=[CurriculumStage("empty", 64)])


@pytest.mark.slow
def test_each_stage_continues_the_previous_policy_and_the_manifest_says_so(tmp_path: Path) -> None:
    stages = [CurriculumStage("empty", 64), CurriculumStage("static", 64)]
    result = train_expert(
        ENV_ID,
        tmp_path / "expert",
        stages=stages,
        n_envs=2,
        seed=3,
        ppo_kwargs=TINY_PPO,
        eval_episodes=2,
        eval_freq=10_000,
        checkpoint_freq=10_000,
        progress=False,
    )
    manifest = json.loads(result.manifest_path.read_text())
    assert manifest == result.manifest | {"command": manifest["command"]}
    assert [s["scenario"] for s in manifest["stages"]] == ["empty", "static"]
    # one model through both stages: the step counter carries over
    totals = [s["total_timesteps"] for s in manifest["stages"]]
    assert totals[0] >= 64 and totals[1] >= totals[0] + 64
    for stage in manifest["stages"]:
        assert stage["evaluation"]["n_episodes"] == 2
        assert 0.0 <= stage["evaluation"]["success_rate"] <= 1.0
    assert manifest["seed"] == 3 and manifest["env_id"] == ENV_ID
    assert {"gymnasium", "stable-baselines3", "torch"} <= set(manifest["versions"])
    from stable_baselines3 import PPO

    model = PPO.load(result.model_path)
    assert model.num_timesteps == totals[1]


@pytest.mark.slow
def test_train_command(tmp_path: Path, capsys: pytest.CaptureFixture[str]) -> None:
    out = tmp_path / "cli"
    argv = ["train", "--env", ENV_ID, "--out", str(out), "--timesteps", "64", "--stages", "empty"]
    assert main([*argv, "--n-envs", "1", "--eval-episodes", "1", "--no-progress"]) == 0
    printed = capsys.readouterr().out
    assert "empty:" in printed and "expert:" in printed
    assert (out / "expert.zip").is_file() and (out / "manifest.json").is_file()


def test_mixed_stages_name_known_scenarios() -> None:
    stages = curriculum_stages(ENV_ID, 100, order=["empty+static", "crowd"])
    assert [s.parts for s in stages] == [["empty", "static"], ["crowd"]]
    with pytest.raises(TrainingError, match="Did you mean 'static'"):
        curriculum_stages(ENV_ID, 100, order=["empty+statc"])


def test_unknown_algorithm_or_vec_env_is_refused(tmp_path: Path) -> None:
    with pytest.raises(TrainingError, match="algorithm 'sac'"):
        train_expert(ENV_ID, tmp_path / "a", stages=[CurriculumStage("empty", 64)], algo="sac")
    with pytest.raises(TrainingError, match="Did you mean 'subproc'"):
        train_expert(ENV_ID, tmp_path / "b", stages=[CurriculumStage("empty", 64)],
                     vec_env="subprocess")


@pytest.mark.slow
def test_a_dqn_on_a_mixed_stage_of_a_scenario_set_file(tmp_path: Path) -> None:
    """A scenario-set file's stages as scenarios, DQN, two worker processes, one mixed stage:
    env i runs scenario i mod 2, and the end-of-stage evaluation covers both."""
    from stable_baselines3 import DQN

    toml = tmp_path / "poles.toml"
    toml.write_text(
        'schema_version = 1\n'
        '[[stages]]\nname = "short"\nenv_id = "CartPole-v1"\nkwargs = {max_episode_steps = 20}\n'
        '[[stages]]\nname = "long"\nenv_id = "CartPole-v1"\n'
    )
    result = train_expert(
        str(toml),
        tmp_path / "expert",
        stages=curriculum_stages(str(toml), 200, order=["short+long"]),
        n_envs=2,
        algo="dqn",
        vec_env="subproc",
        ppo_kwargs={"learning_starts": 50, "buffer_size": 500},
        eval_episodes=2,
        progress=False,
    )
    manifest = result.manifest
    assert manifest["algo"] == "dqn" and manifest["vec_env"] == "subproc"
    assert manifest["dqn"]["gamma"] == 0.8 and manifest["dqn"]["learning_starts"] == 50
    stage = manifest["stages"][0]
    assert stage["scenario"] == "short+long" and stage["total_timesteps"] >= 200
    assert set(stage["evaluation_by_scenario"]) == {"short", "long"}
    assert stage["evaluation"]["n_episodes"] == 4
    assert stage["evaluation_by_scenario"]["short"]["mean_length"] <= 20
    assert DQN.load(result.model_path).observation_space.shape == (4,)


def test_a_scenario_set_file_takes_no_env_kwargs(tmp_path: Path) -> None:
    toml = tmp_path / "one.toml"
    toml.write_text('schema_version = 1\n[[stages]]\nname = "a"\nenv_id = "CartPole-v1"\n')
    with pytest.raises(TrainingError, match=r"\[shared\]"):
        train_expert(str(toml), tmp_path / "x", stages=[CurriculumStage("a", 64)],
                     env_kwargs={"render_mode": "rgb_array"})
