"""``msviper verify`` (exit 0 / 1 / 2, JSON, witness pictures) and ``msviper fix
verified-repair`` (no env needed with --spec)."""

from __future__ import annotations

import json
from pathlib import Path

import pytest

from msviper_gym.cli import main
from msviper_gym.fixes.testing import synthetic_tree
from msviper_gym.tree import DecisionTree

ROOT = Path(__file__).resolve().parents[2]


def spec_text(*blocks: str) -> str:
    return "version = 1\n\n" + "\n".join(blocks)


FAILS = spec_text("[[property]]\nname = 'no-forward-near'\nnever = ['forward']\n"
                  "[property.where]\ncells = { lags = [0], rings = [0], occupied = 'any' }\n")
HOLDS = spec_text("[[property]]\nname = 'trivial'\nalways = ['stop', 'moving']\n")


@pytest.fixture
def files(tmp_path: Path) -> dict[str, Path]:
    tree = synthetic_tree(seed=0)
    out = {"tree": tmp_path / "t.json", "fails": tmp_path / "f.toml", "holds": tmp_path / "h.toml"}
    tree.save(out["tree"])
    out["fails"].write_text(FAILS, encoding="utf-8")
    out["holds"].write_text(HOLDS, encoding="utf-8")
    return out


def test_exit_codes_and_text(capsys, files, tmp_path: Path) -> None:
    assert main(["verify", str(files["tree"]), "--spec", str(files["holds"])]) == 0
    out = capsys.readouterr().out
    assert "HOLDS" in out and "1 hold, 0 violated" in out
    assert main(["verify", str(files["tree"]), "--spec", str(files["fails"])]) == 1
    out = capsys.readouterr().out
    assert "VIOLATED no-forward-near" in out and "leaf" in out
    bad = tmp_path / "bad.toml"
    bad.write_text(spec_text("[[property]]\nname = 'p'\nnever = [1]\n[property.where]\n"
                             "goal_distanse = '> 1'\n"), encoding="utf-8")
    assert main(["verify", str(files["tree"]), "--spec", str(bad)]) == 2
    err = capsys.readouterr().err
    assert err.count("\n") == 1 and "Did you mean 'goal_distance'" in err and ":7:" in err
    assert main(["verify", str(tmp_path / "none.json"), "--spec", str(bad)]) == 2
    assert "no such tree file" in capsys.readouterr().err
    assert main(["verify", str(files["tree"]), "--spec", str(tmp_path / "none.toml")]) == 2
    assert "no such spec file" in capsys.readouterr().err


def test_json_and_witness_pictures(capsys, files, tmp_path: Path) -> None:
    wd = tmp_path / "w"
    rc = main(["verify", str(files["tree"]), "--spec", str(files["fails"]), "--json",
               "--witness-dir", str(wd), "--max-witnesses", "2"])
    assert rc == 1
    data = json.loads(capsys.readouterr().out)
    (prop,) = data["properties"]
    assert prop["status"] == "violated" and len(prop["violations"]) <= 2
    assert len(prop["violating_leaves"]) >= len(prop["violations"])
    pics = sorted(wd.glob("*.png"))
    assert pics and len(pics) == len(prop["violations"])
    listed = json.loads((wd / "witnesses.json").read_text())
    assert {p["picture"] for p in listed} == {p.name for p in pics}


def test_a_spec_for_another_layout_exits_2(capsys, files) -> None:
    rc = main(["verify", str(files["tree"]), "--spec", str(ROOT / "specs" / "indoor-safety.toml")])
    assert rc == 2
    assert "another layout" in capsys.readouterr().err


def test_fix_verified_repair_without_env(capsys, files, tmp_path: Path) -> None:
    new = tmp_path / "new.json"
    rc = main(["fix", "verified-repair", str(files["tree"]), "--spec", str(files["fails"]),
               "--out", str(new)])
    assert rc == 0, capsys.readouterr().err
    out = capsys.readouterr().out
    assert "N+=" in out
    assert main(["verify", str(new), "--spec", str(files["fails"])]) == 0
    report = json.loads((tmp_path / "new.report.json").read_text())
    assert report["N+"] == DecisionTree.load(new).n_plus() > 0
    # without --spec, fix still needs an env
    with pytest.raises(SystemExit):
        main(["fix", "oscillation", str(files["tree"]), "--out", str(new)])
    capsys.readouterr()
