"""``msviper distill`` and ``msviper evaluate`` end to end on CartPole with a tiny PPO expert."""

from __future__ import annotations

import json
from pathlib import Path

import pytest

from msviper_gym.cli import main
from msviper_gym.tree import DecisionTree

SMALL = ["--trajectories", "2", "--length", "30", "--sample-size", "50", "--eval-episodes", "2"]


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


def distill(expert: Path, out: Path, *extra: str, n_iter: str | None = "2") -> int:
    iters = ["--n-iter", n_iter] if n_iter else []
    argv = ["distill", "--env", "CartPole-v1", "--expert", str(expert), "--out", str(out)]
    return main([*argv, *SMALL, *iters, *extra])


def test_distill_writes_a_run_and_prints_the_history(expert_zip, tmp_path, capsys) -> None:
    out = tmp_path / "run"
    assert distill(expert_zip, out, "--algo", "msviper") == 0
    printed = capsys.readouterr().out
    assert "[1/2]" in printed and "[2/2]" in printed  # progress lines (verbose by default)
    assert "best tree:" in printed and "reward/ts" in printed
    tree = DecisionTree.load(out / "best_tree.json")
    result = json.loads((out / "result.json").read_text())
    assert tree.node_count == result["best"]["nodes"]
    # the finished run resumes to the same answer; starting over in it is refused
    assert distill(expert_zip, out, "--algo", "msviper", "--resume", "--quiet") == 0
    assert DecisionTree.load(out / "best_tree.json").to_dict() == tree.to_dict()
    capsys.readouterr()
    assert distill(expert_zip, out, "--algo", "msviper", "--quiet") == 1
    err = capsys.readouterr().err
    assert "already holds a distillation run" in err and "--resume" in err
    assert len(err.strip().splitlines()) == 1
    # a different setting on resume is a clear error
    assert distill(expert_zip, out, "--algo", "msviper", "--resume", "--quiet", "--seed", "1") == 1
    assert "different settings (seed: run has 0, now 1)" in capsys.readouterr().err


def test_presets_and_backends_from_the_command_line(expert_zip, tmp_path, capsys) -> None:
    assert distill(expert_zip, tmp_path / "bc", "--algo", "bc", "--quiet", n_iter=None) == 0
    assert len((tmp_path / "bc" / "history.jsonl").read_text().splitlines()) == 1
    assert (
        distill(
            expert_zip,
            tmp_path / "p",
            "--algo",
            "ssviper",
            "--quiet",
            "--backend",
            "process",
            "--workers",
            "2",
        )
        == 0
    )
    with pytest.raises(SystemExit) as info:
        distill(expert_zip, tmp_path / "x", "--algo", "vipr")
    assert info.value.code == 2
    assert "invalid choice: 'vipr'" in capsys.readouterr().err


def test_unwritable_out_fails_before_any_work(tmp_path, capsys) -> None:
    blocker = tmp_path / "file"
    blocker.write_text("x")
    rc = distill(tmp_path / "missing-expert.zip", blocker / "run", "--quiet")
    assert rc == 1
    err = capsys.readouterr().err
    assert "not writable" in err and "missing-expert" not in err


def test_bad_scenario_is_one_line(expert_zip, tmp_path, capsys) -> None:
    assert distill(expert_zip, tmp_path / "run", "--scenarios", "crowd", "--quiet") == 1
    err = capsys.readouterr().err.strip()
    assert err.startswith("msviper: error:") and "does not take a scenario" in err


def test_evaluate_a_tree_and_a_zip(expert_zip, tmp_path, capsys) -> None:
    out = tmp_path / "run"
    assert distill(expert_zip, out, "--quiet") == 0
    capsys.readouterr()
    report = tmp_path / "eval.json"
    args = ["--env", "CartPole-v1", "--episodes", "3", "--seed", "5", "--max-steps", "60"]
    assert main(["evaluate", str(out / "best_tree.json"), *args, "--json", str(report)]) == 0
    printed = capsys.readouterr().out
    for label in (
        "reward / timestep",
        "success",
        "collision",
        "timeout",
        "episode time",
        "freezing",
        "oscillation",
    ):
        assert label in printed
    data = json.loads(report.read_text())
    assert data["summary"]["n_episodes"] == 3 and len(data["episodes"]) == 3
    assert [e["seed"] for e in data["episodes"]] == [5, 6, 7]
    assert data["info"]["env"] == "CartPole-v1" and data["info"]["actor"] == "student"
    assert main(["evaluate", str(expert_zip), *args]) == 0
    assert "ppo.zip" in capsys.readouterr().out


def test_evaluate_errors(expert_zip, tmp_path, capsys) -> None:
    assert main(["evaluate", str(tmp_path / "nope.json"), "--env", "CartPole-v1"]) == 1
    assert "no such policy file" in capsys.readouterr().err
    assert (
        main(
            [
                "evaluate",
                str(expert_zip),
                "--env",
                "CartPole-v1",
                "--json",
                str(tmp_path / "no" / "x.json"),
            ]
        )
        == 1
    )
    assert "does not exist" in capsys.readouterr().err
    for flag in ("--episodes", "--max-steps", "--workers"):
        with pytest.raises(SystemExit) as info:
            main(["evaluate", str(expert_zip), "--env", "CartPole-v1", flag, "0"])
        assert info.value.code == 2
        assert f"argument {flag}: expected a positive integer, got '0'" in capsys.readouterr().err


@pytest.mark.parametrize(
    ("expert", "extra", "message"),
    [
        ("missing.zip", [], "does not exist"),
        ("corrupt.zip", [], "corrupt zip"),
        ("notsb3.zip", [], "without a 'data' entry"),
        ("good", ["--expert-algo", "PP0"], "unknown algorithm 'PP0'"),
        ("good", ["--vecnormalize", "missing.pkl"], "does not exist"),
    ],
)
def test_a_refused_distill_leaves_no_run_directory(
    expert_zip, tmp_path, capsys, expert: str, extra: list, message: str
) -> None:
    import zipfile

    (tmp_path / "corrupt.zip").write_bytes(expert_zip.read_bytes()[:3000])
    with zipfile.ZipFile(tmp_path / "notsb3.zip", "w") as z:
        z.writestr("hello.txt", "hi")
    path = expert_zip if expert == "good" else tmp_path / expert
    extra = [str(tmp_path / e) if e.endswith(".pkl") else e for e in extra]
    out = tmp_path / "out" / "run"
    assert distill(path, out, "--quiet", *extra) == 1
    err = capsys.readouterr().err
    assert message in err and len(err.strip().splitlines()) == 1
    assert not (tmp_path / "out").exists()


@pytest.mark.parametrize("flag", ["--n-iter", "--trajectories", "--length", "--sample-size",
                                  "--eval-episodes", "--max-depth", "--workers"])  # fmt: skip
def test_distill_integers_are_checked_before_anything_is_created(
    expert_zip, tmp_path, capsys, flag: str
) -> None:
    with pytest.raises(SystemExit):
        main(["distill", "--env", "CartPole-v1", "--expert", str(expert_zip), "--out",
              str(tmp_path / "run"), flag, "0"])  # fmt: skip
    assert "expected a positive integer" in capsys.readouterr().err
    assert not (tmp_path / "run").exists()


def test_a_busy_run_directory_is_refused_in_one_line(expert_zip, tmp_path, capsys) -> None:
    from msviper_gym.distill.rundir import RunDir, RunDirBusyError

    out = tmp_path / "run"
    assert distill(expert_zip, out, "--quiet", n_iter="1") == 0
    holder = RunDir(out)
    holder.lock()  # a run still writing the directory
    try:
        with pytest.raises(RunDirBusyError, match="in use by another distillation run"):
            RunDir(out).lock()
        assert distill(expert_zip, out, "--quiet", "--resume", n_iter="1") == 1
        err = capsys.readouterr().err
        assert "in use by another distillation run" in err and len(err.strip().splitlines()) == 1
    finally:
        holder.unlock()
    assert distill(expert_zip, out, "--quiet", "--resume", n_iter="1") == 0  # free again


def test_resume_refuses_a_lost_manifest_and_a_damaged_one_before_deleting(
    expert_zip, tmp_path, capsys
) -> None:
    out = tmp_path / "run"
    assert distill(expert_zip, out, "--quiet") == 0
    files = sorted(p.name for p in (out / "data").iterdir())
    assert files == ["iter_00000.npz", "iter_00001.npz"]
    manifest = json.loads((out / "manifest.json").read_text())
    damaged = json.loads(json.dumps(manifest))
    damaged["iterations"][0]["chunk"] = "data/elsewhere.npz"
    (out / "manifest.json").write_text(json.dumps(damaged))
    capsys.readouterr()
    assert distill(expert_zip, out, "--quiet", "--resume") == 1
    assert "the manifest is damaged" in capsys.readouterr().err
    assert sorted(p.name for p in (out / "data").iterdir()) == files  # nothing deleted
    (out / "manifest.json").unlink()
    assert distill(expert_zip, out, "--quiet", "--resume") == 1
    err = capsys.readouterr().err
    assert "manifest.json is missing, but the run directory holds committed iterations" in err
    assert sorted(p.name for p in (out / "data").iterdir()) == files
    (out / "manifest.json").write_text(json.dumps(manifest))
    assert distill(expert_zip, out, "--quiet", "--resume") == 0


def test_the_api_checks_the_expert_before_creating_the_run_directory(tmp_path) -> None:
    from msviper_gym.distill import make_distiller
    from msviper_gym.experts import ExpertError

    distiller = make_distiller("bc", run_dir=tmp_path / "run", verbose=0)
    with pytest.raises(ExpertError, match="does not exist"):
        distiller.fit(tmp_path / "missing.zip", env_id="CartPole-v1")
    assert not (tmp_path / "run").exists()
