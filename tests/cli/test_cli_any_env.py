"""The commands on an env of nobody's making: CartPole-v1 from an SB3 zip, named features, a
scenario-set file, and the one-line errors for envs a tree cannot drive."""

from __future__ import annotations

from pathlib import Path

import gymnasium as gym
import numpy as np
import pytest

from msviper_gym.cli import main
from msviper_gym.tree import DecisionTree

SMALL = ["--n-iter", "1", "--trajectories", "2", "--length", "30", "--sample-size", "50",
         "--eval-episodes", "2", "--quiet"]
NAMES = "cart_x,cart_v,pole_angle,pole_omega"


@pytest.fixture(scope="module")
def expert_zip(tmp_path_factory: pytest.TempPathFactory) -> Path:
    from stable_baselines3 import PPO

    model = PPO(
        "MlpPolicy", "CartPole-v1", n_steps=32, batch_size=32, n_epochs=1, seed=0, device="cpu"
    )
    model.learn(32)
    path = tmp_path_factory.mktemp("expert") / "ppo.zip"
    model.save(path)
    return path


def test_named_features_flow_through_distill_tree_evaluate_and_verify(
    expert_zip, tmp_path, capsys
) -> None:
    out = tmp_path / "run"
    argv = ["distill", "--env", "CartPole-v1", "--expert", str(expert_zip), "--out", str(out)]
    assert main([*argv, *SMALL, "--feature-names", NAMES]) == 0
    tree = DecisionTree.load(out / "best_tree.json")
    assert list(tree.feature_names) == NAMES.split(",")
    capsys.readouterr()
    assert main(["tree", "show", str(out / "best_tree.json")]) == 0
    shown = capsys.readouterr().out
    assert any(name in shown for name in NAMES.split(",")) and "x[" not in shown
    assert main(["evaluate", str(out / "best_tree.json"), "--env", "CartPole-v1",
                 "--episodes", "2", "--max-steps", "30"]) == 0
    capsys.readouterr()
    spec = tmp_path / "spec.toml"
    spec.write_text(
        'version = 1\n[[property]]\nname = "any-action"\nalways = [0, 1]\n'
        '[property.where]\npole_angle = "> 0.1"\n'
    )
    assert main(["verify", str(out / "best_tree.json"), "--spec", str(spec)]) == 0
    assert "HOLDS    any-action" in capsys.readouterr().out
    # a claim about the named feature is decided (proved or refuted), not refused as bad input
    spec.write_text(
        'version = 1\n[[property]]\nname = "push-right"\nalways = [1]\n'
        '[property.where]\npole_angle = "> 0.1"\npole_omega = "> 0.5"\n'
    )
    assert main(["verify", str(out / "best_tree.json"), "--spec", str(spec)]) in (0, 1)
    assert "push-right" in capsys.readouterr().out


def test_a_scenario_set_file_is_an_env(expert_zip, tmp_path, capsys) -> None:
    path = tmp_path / "cartpole.toml"
    path.write_text(
        'schema_version = 1\n[layout]\nnames = ["x", "v", "a", "w"]\n'
        '[[stages]]\nname = "short"\nenv_id = "CartPole-v1"\nkwargs = {max_episode_steps = 20}\n'
        '[[stages]]\nname = "long"\nenv_id = "CartPole-v1"\nkwargs = {max_episode_steps = 40}\n'
    )
    out = tmp_path / "run"
    argv = ["distill", "--env", str(path), "--expert", str(expert_zip), "--out", str(out)]
    assert main([*argv, *SMALL]) == 0
    tree = DecisionTree.load(out / "best_tree.json")
    assert list(tree.feature_names) == ["x", "v", "a", "w"]
    capsys.readouterr()
    assert main(["evaluate", str(out / "best_tree.json"), "--env", str(path),
                 "--scenario", "long", "--episodes", "2"]) == 0
    assert "long" in capsys.readouterr().out
    # the detectors run the tree in the scenario set's envs too
    assert main(["detect", "oscillation", str(out / "best_tree.json"), "--env", str(path),
                 "--scenario", "short"]) == 0
    assert "detector oscillation" in capsys.readouterr().out


@pytest.mark.parametrize(
    ("env", "words"),
    [
        ("Pendulum-v1", "needs a Discrete action space"),
        ("Acrobot-v1", "expects observations Box(shape=(4,)"),
    ],
)
def test_envs_a_tree_cannot_drive_are_one_line(expert_zip, tmp_path, capsys, env, words) -> None:
    out = tmp_path / "run"
    argv = ["distill", "--env", env, "--expert", str(expert_zip), "--out", str(out)]
    assert main([*argv, *SMALL]) == 1
    err = capsys.readouterr().err
    assert words in err and len(err.strip().splitlines()) == 1
    assert not (out / "history.jsonl").exists()


def test_a_scenario_set_with_different_spaces_is_one_line(expert_zip, tmp_path, capsys) -> None:
    path = tmp_path / "mixed.toml"
    path.write_text(
        'schema_version = 1\n[[stages]]\nname = "cart"\nenv_id = "CartPole-v1"\n'
        '[[stages]]\nname = "acro"\nenv_id = "Acrobot-v1"\n'
    )
    tree_run = tmp_path / "run"
    argv = ["distill", "--env", str(path), "--expert", str(expert_zip), "--out", str(tree_run)]
    assert main([*argv, *SMALL]) == 1
    err = capsys.readouterr().err
    assert "scenario 'acro' has observation space Box((6,))" in err and "'cart'" in err
    assert len(err.strip().splitlines()) == 1
    assert main(["evaluate", str(expert_zip), "--env", str(path)]) == 1
    err = capsys.readouterr().err
    assert "stage 'acro' has observation space" in err and len(err.strip().splitlines()) == 1


class TableEnv(gym.Env):
    """A (2, 2) Box observation (a table, as highway-env's Kinematics is) and 2 actions;
    reward 1 when the action is the sign of the top-right entry."""

    observation_space = gym.spaces.Box(-1.0, 1.0, (2, 2), np.float32)
    action_space = gym.spaces.Discrete(2)

    def reset(self, *, seed=None, options=None):
        super().reset(seed=seed)
        self.t = 0
        return self._obs(), {}

    def _obs(self):
        self.table = self.np_random.uniform(-1, 1, (2, 2)).astype(np.float32)
        return self.table

    def step(self, action):
        reward = float(int(action) == int(self.table[0, 1] > 0))
        self.t += 1
        return self._obs(), reward, False, self.t >= 10, {}


def test_an_sb3_expert_of_a_table_observation_is_fed_tables(tmp_path, capsys) -> None:
    from stable_baselines3 import PPO

    if "AnyEnvTest/Table-v0" not in gym.registry:
        gym.register("AnyEnvTest/Table-v0", entry_point=TableEnv, max_episode_steps=10)
    model = PPO("MlpPolicy", TableEnv(), n_steps=32, batch_size=32, n_epochs=1, seed=0,
                device="cpu")
    model.learn(32)
    path = tmp_path / "table.zip"
    model.save(path)
    out = tmp_path / "run"
    argv = ["distill", "--env", "AnyEnvTest/Table-v0", "--expert", str(path), "--out", str(out)]
    assert main([*argv, *SMALL]) == 0
    assert DecisionTree.load(out / "best_tree.json").n_features == 4  # trained on flat rows
    capsys.readouterr()
    assert main(["evaluate", str(path), "--env", "AnyEnvTest/Table-v0", "--episodes", "2"]) == 0
    assert "table.zip" in capsys.readouterr().out
