"""``msviper demo`` and ``msviper experiment table1`` from the command line, with a tiny PPO."""

from __future__ import annotations

import json
import shlex
from dataclasses import replace
from pathlib import Path

import pytest

from msviper_gym.cli import build_parser, main
from msviper_gym.experiments import EXPERIMENTS
from msviper_gym.experiments.demo import DemoConfig

TINY_TABLE1 = [
    "--seeds",
    "0,1",
    "--scenarios",
    "empty,crowd",
    "--budget",
    "4",
    "--methods",
    "msviper,ssviper",
    "--capacities",
    "8,128",
    "--curve-samples",
    "10,20",
    "--trajectories",
    "2",
    "--sample-size",
    "200",
    "--eval-episodes",
    "2",
    "--test-episodes",
    "2",
    "--length",
    "30",
    "--max-steps",
    "30",
]


@pytest.fixture(scope="module")
def expert_zip(tmp_path_factory: pytest.TempPathFactory) -> Path:
    """A PPO trained for a few hundred steps on the Indoor env: an expert file, not a good one."""
    import gymnasium as gym
    from stable_baselines3 import PPO

    import msviper_gym  # noqa: F401  (registers the env)

    env = gym.make("MSViper/Indoor-v0", scenario="empty")
    model = PPO(
        "MlpPolicy",
        env,
        n_steps=128,
        batch_size=64,
        n_epochs=1,
        seed=0,
        device="cpu",
        policy_kwargs={"net_arch": [16]},
    )
    model.learn(256)
    path = tmp_path_factory.mktemp("expert") / "ppo.zip"
    model.save(path)
    env.close()
    return path


def one_line_error(capsys: pytest.CaptureFixture[str]) -> str:
    err = capsys.readouterr().err.strip()
    assert len(err.splitlines()) == 1, err
    assert err.startswith("msviper: error: ")
    return err


def test_quick_demo_writes_the_report_and_prints_where(expert_zip, tmp_path, capsys) -> None:
    out = tmp_path / "report"
    assert main(["demo", "--quick", "--expert", str(expert_zip), "--out", str(out)]) == 0
    printed = capsys.readouterr().out
    assert "distil MSVIPER" in printed and "ETA" in printed  # the progress display
    assert printed.rstrip().splitlines()[-1] == str(out / "README.md")
    readme = (out / "README.md").read_text()
    # the exact command, every option explicit: parsed again, it gives the same settings
    command = json.loads((out / "metrics.json").read_text())["command"]
    assert command.startswith(f"msviper demo --env MSViper/Indoor-v0 --expert {expert_zip} ")
    assert f"`{command}`" in readme and "--seed 0" in command and command.endswith(" --quick")
    again = EXPERIMENTS["demo"].config_from(build_parser().parse_args(shlex.split(command)[1:]))
    assert again == DemoConfig.quick_budget(expert=str(expert_zip), out=str(out))
    assert "| Expert NN |" in readme and "| MSVIPER |" in readme
    for rel in (
        "metrics.json",
        "trees/msviper.json",
        "trajectories/all.png",
        "plots/learning_curves.png",
    ):
        assert (out / rel).is_file()


def test_quiet_demo_prints_only_the_report_path(expert_zip, tmp_path, capsys) -> None:
    out = tmp_path / "q"
    assert (
        main(
            [
                "demo",
                "--quick",
                "--quiet",
                "--seed",
                "2",
                "--expert",
                str(expert_zip),
                "--out",
                str(out),
            ]
        )
        == 0
    )
    assert capsys.readouterr().out.strip() == str(out / "README.md")
    assert "--seed 2" in (out / "README.md").read_text()


def test_a_missing_expert_is_one_line(tmp_path, capsys) -> None:
    missing = tmp_path / "none.zip"
    assert main(["demo", "--expert", str(missing), "--out", str(tmp_path / "r")]) == 1
    err = one_line_error(capsys)
    assert f"expert file {str(missing)!r} does not exist" in err
    assert not (tmp_path / "r").exists()  # nothing was started
    assert main(["experiment", "table1", "--expert", str(missing)]) == 1
    assert "does not exist" in one_line_error(capsys)


def test_no_shipped_expert_says_how_to_pass_one(tmp_path, capsys, monkeypatch) -> None:
    import msviper_gym.resources

    def nothing_shipped(name: str) -> Path:
        raise FileNotFoundError(f"no shipped expert {name!r} (looked for x/expert.zip)")

    monkeypatch.setattr(msviper_gym.resources, "expert_path", nothing_shipped)
    assert main(["demo", "--quick", "--out", str(tmp_path / "r")]) == 1
    err = one_line_error(capsys)
    assert "no shipped expert 'indoor'" in err and "pass --expert ZIP" in err


def test_a_used_output_folder_is_refused(expert_zip, tmp_path, capsys) -> None:
    (tmp_path / "old.txt").write_text("a previous report")
    assert main(["demo", "--quick", "--expert", str(expert_zip), "--out", str(tmp_path)]) == 1
    assert "exists and is not empty" in one_line_error(capsys)


def test_option_errors(capsys) -> None:
    with pytest.raises(SystemExit) as info:
        main(["experiment", "table1", "--seeds", "a,b"])
    assert info.value.code == 2 and "expected an integer >= 0" in capsys.readouterr().err
    with pytest.raises(SystemExit) as info:
        main(["demo", "--seed", "-1"])
    assert info.value.code == 2
    capsys.readouterr()
    assert main(["experiment", "table1", "--n-iter", "3"]) == 1
    assert "give n_iter or budget, not both" in one_line_error(capsys)
    with pytest.raises(SystemExit) as info:
        main(["experiment"])
    assert info.value.code == 2


def test_both_commands_are_registered_once() -> None:
    parser = build_parser()
    table1 = EXPERIMENTS["table1"].config_from(parser.parse_args(["experiment", "table1"]))
    # N, M, n_s, n_cv are the presets' (our defaults), so the shared budget holds
    assert (table1.n_iter, table1.n_trajectories, table1.sample_size, table1.n_eval_episodes) == (
        None,
        None,
        None,
        None,
    )
    assert table1.seeds == (0, 1, 2) and (table1.budget, table1.max_leaf_nodes) == (400, 128)
    demo = EXPERIMENTS["demo"]
    assert demo.config_from(parser.parse_args(["demo"])) == DemoConfig()
    assert demo.config_from(parser.parse_args(["experiment", "demo", "--seed", "4"])).seed == 4
    quick = demo.config_from(parser.parse_args(["demo", "--quick", "--trajectories", "4"]))
    assert quick == replace(DemoConfig.quick_budget(), n_trajectories=4)


def test_old_option_spellings_still_parse() -> None:
    parser = build_parser()
    args = parser.parse_args(
        ["experiment", "table1", "--scenarios", "empty,crowd", "--n-trajectories", "3"]
    )
    config = EXPERIMENTS["table1"].config_from(args)
    assert config.curriculum == ("empty", "crowd") and config.n_trajectories == 3


@pytest.mark.slow
def test_table1_from_the_command_line(expert_zip, tmp_path, capsys) -> None:
    out = tmp_path / "t1"
    argv = [
        "experiment",
        "table1",
        "--expert",
        str(expert_zip),
        "--out",
        str(out),
        *TINY_TABLE1,
        "--quiet",
    ]
    assert main(argv) == 0
    assert capsys.readouterr().out.strip() == str(out / "README.md")
    readme = (out / "README.md").read_text()
    assert f"msviper experiment table1 --env MSViper/Indoor-v0 --expert {expert_zip}" in readme
    assert "--seeds 0,1" in readme and "--curriculum empty,crowd" in readme
    assert "## What the numbers show" in readme
    assert (out / "size_vs_samples.png").is_file() and (out / "results.json").is_file()
    assert (out / "capacity_sweep.png").is_file()


@pytest.fixture(scope="module")
def standard_expert_zip(tmp_path_factory: pytest.TempPathFactory) -> Path:
    """A tiny PPO on the 6-action env, with a manifest.json beside it naming that action set
    (as the shipped experts/indoor-standard does)."""
    import gymnasium as gym
    from stable_baselines3 import PPO

    import msviper_gym  # noqa: F401  (registers the env)

    env = gym.make("MSViper/Indoor-v0", scenario="empty", action_set="standard")
    model = PPO("MlpPolicy", env, n_steps=128, batch_size=64, n_epochs=1, seed=0, device="cpu",
                policy_kwargs={"net_arch": [16]})
    model.learn(128)
    folder = tmp_path_factory.mktemp("standard")
    model.save(folder / "expert.zip")
    env.close()
    (folder / "manifest.json").write_text(json.dumps({"env_kwargs": {"action_set": "standard"}}))
    return folder / "expert.zip"


def test_a_6_action_expert_runs_in_its_manifest_env(standard_expert_zip, tmp_path, capsys) -> None:
    out = tmp_path / "report"
    args = ["demo", "--quick", "--expert", str(standard_expert_zip), "--out", str(out),
            "--fix-always"]
    assert main(args) == 0, capsys.readouterr().err
    data = json.loads((out / "metrics.json").read_text())
    assert data["env_kwargs"] == {"action_set": "standard"}
    assert data["expert"]["env_kwargs"] == {"action_set": "standard"}
    # the paper's default fix rule (the 6-action set has no slow turns), so every action the
    # fixed and the repaired trees use exists in the env they run in
    assert data["fix_plan"]["options"] == {} and "paper's default rule" in data["fix_plan"]["why"]
    from msviper_gym.tree import DecisionTree

    for rel in ("trees/msviper.json", "trees/msviper_fixed.json",
                "verify/msviper_repaired.json"):
        if (out / rel).is_file():
            tree = DecisionTree.load(out / rel)
            assert int(tree.action[tree.is_leaf].max()) < 6, rel
    readme = (out / "README.md").read_text()
    assert "| env kwargs (from the expert's manifest.json) | `{'action_set': 'standard'}` |" \
        in readme
    assert "| action set | standard (6 actions) |" in readme
    assert "the paper's default rule" in readme


def test_a_manifest_with_bad_env_kwargs_is_one_line(standard_expert_zip, tmp_path,
                                                     capsys) -> None:
    folder = tmp_path / "bad"
    folder.mkdir()
    (folder / "expert.zip").write_bytes(standard_expert_zip.read_bytes())
    (folder / "manifest.json").write_text(json.dumps({"env_kwargs": ["standard"]}))
    args = ["demo", "--quick", "--expert", str(folder / "expert.zip"), "--out",
            str(tmp_path / "r")]
    assert main(args) == 1
    err = one_line_error(capsys)
    assert "env_kwargs must be a mapping" in err and "manifest.json" in err
