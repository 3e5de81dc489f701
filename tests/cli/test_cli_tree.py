"""``msviper tree show|export|validate`` on good files, broken files and unwritable outputs."""

from __future__ import annotations

import json
import os
import subprocess
import sys
from pathlib import Path

import numpy as np
import pytest
from sklearn.tree import DecisionTreeClassifier

from msviper_gym.cli import main
from msviper_gym.tree import DecisionTree
from msviper_gym.tree.export import export_c, export_graphviz, export_python, export_text

FEATURES = ["goal_dist", "goal_angle", "ring0", "prev"]
ACTIONS = ["fwd", "left", "right", "stop"]


def make_tree(seed: int = 0, max_depth: int = 4) -> DecisionTree:
    rng = np.random.default_rng(seed)
    X = rng.normal(size=(400, 4))
    y = (X[:, 0] > 0).astype(int) + (X[:, 1] > 0.4) * 2
    y[rng.random(400) < 0.1] = 3
    clf = DecisionTreeClassifier(max_depth=max_depth, random_state=seed).fit(X, y)
    return DecisionTree.from_sklearn(
        clf, feature_names=FEATURES, action_names=ACTIONS, metadata={"env": "MSViper/Indoor-v0"}
    )


@pytest.fixture
def good(tmp_path: Path) -> Path:
    path = tmp_path / "good.json"
    make_tree().save(path)
    return path


def run(capsys: pytest.CaptureFixture[str], *argv: str) -> tuple[int, str, str]:
    code = main(list(argv))
    out, err = capsys.readouterr()
    return code, out, err


def one_error_line(err: str) -> str:
    lines = err.strip().splitlines()
    assert len(lines) == 1, err
    assert lines[0].startswith("msviper: error: ")
    assert "Traceback" not in err
    return lines[0]


# ---------------------------------------------------------------------------- broken files
def write_bad(tmp_path: Path, good: Path, kind: str) -> Path:
    text = good.read_text()
    data = json.loads(text)
    path = tmp_path / f"{kind}.json"
    if kind == "truncated":
        path.write_text(text[: len(text) // 2])
    elif kind == "malformed":
        path.write_text("{'format': 'msviper-gym/tree',}")
    elif kind == "cycle":
        inner = [i for i, f in enumerate(data["nodes"]["feature"]) if f >= 0 and i != 0]
        data["nodes"]["left"][inner[0]] = 0  # an inner node pointing back at the root
        path.write_text(json.dumps(data))
    elif kind == "nan-threshold":
        data["nodes"]["threshold"][0] = float("nan")
        path.write_text(json.dumps(data))  # json writes the bare constant NaN
    elif kind == "not-a-tree":
        path.write_text("[1, 2, 3]")
    elif kind == "empty":
        path.write_text("")
    return path


BAD = {
    "truncated": "malformed JSON",
    "malformed": "malformed JSON",
    "cycle": "node",
    "nan-threshold": "NaN",
    "not-a-tree": "expected a JSON object",
    "empty": "malformed JSON",
}


@pytest.mark.parametrize("kind", list(BAD))
@pytest.mark.parametrize("command", ["validate", "show", "export"])
def test_bad_files_fail_with_one_line(
    kind: str, command: str, good: Path, tmp_path: Path, capsys: pytest.CaptureFixture[str]
) -> None:
    path = write_bad(tmp_path, good, kind)
    argv = ["tree", command, str(path)] + (["--to", "c"] if command == "export" else [])
    code, out, err = run(capsys, *argv)
    assert code == 1
    assert out == ""
    line = one_error_line(err)
    assert BAD[kind] in line and path.name in line


def test_cycle_is_named(good: Path, tmp_path: Path, capsys: pytest.CaptureFixture[str]) -> None:
    code, _, err = run(capsys, "tree", "validate", str(write_bad(tmp_path, good, "cycle")))
    assert code == 1 and ("cycle" in err or "two parents" in err or "reached" in err), err


def test_missing_file_and_folder(tmp_path: Path, capsys: pytest.CaptureFixture[str]) -> None:
    code, out, err = run(capsys, "tree", "validate", str(tmp_path / "nope.json"))
    assert code == 1 and out == ""
    assert "no such tree file" in one_error_line(err) and "nope.json" in err
    code, _, err = run(capsys, "tree", "show", str(tmp_path))
    assert code == 1 and "is a folder" in one_error_line(err)


# ---------------------------------------------------------------------------- validate and show
def test_validate_good_file(good: Path, capsys: pytest.CaptureFixture[str]) -> None:
    tree = DecisionTree.load(good)
    code, out, err = run(capsys, "tree", "validate", str(good))
    assert code == 0 and err == ""
    used = len({int(f) for f in tree.feature if f >= 0})
    assert out == (
        f"OK {good}: {tree.node_count} nodes, {tree.n_leaves} leaves, depth {tree.depth}, "
        f"4 features ({used} used), 4 actions\n"
    )


def test_validate_counts_detached_nodes(tmp_path: Path, capsys: pytest.CaptureFixture[str]) -> None:
    tree = make_tree()
    gone = tree.prune(int(tree.right[0]))
    path = tmp_path / "pruned.json"
    tree.save(path)
    code, out, _ = run(capsys, "tree", "validate", str(path))
    assert code == 0
    assert f"{tree.node_count} nodes ({len(gone)} detached), {tree.n_leaves} leaves" in out
    code, out, _ = run(capsys, "tree", "show", str(path), "--format", "summary")
    assert f"({tree.n_nodes} reachable, {len(gone)} detached)" in out


def test_show_text_and_depth(good: Path, capsys: pytest.CaptureFixture[str]) -> None:
    tree = DecisionTree.load(good)
    code, out, _ = run(capsys, "tree", "show", str(good))
    assert code == 0 and out == export_text(tree)
    assert "|--- goal_dist <= " in out and "action: fwd" in out
    code, out, _ = run(capsys, "tree", "show", str(good), "--max-depth", "1", "--samples")
    assert out == export_text(tree, max_depth=1, show_samples=True)
    assert "truncated branch of depth" in out


def test_show_summary(good: Path, capsys: pytest.CaptureFixture[str]) -> None:
    tree = DecisionTree.load(good)
    code, out, _ = run(capsys, "tree", "show", str(good), "--format", "summary")
    assert code == 0
    assert f"nodes:    {tree.node_count}\n" in out
    assert f"leaves:   {tree.n_leaves}\n" in out and f"depth:    {tree.depth}\n" in out
    assert "0 (fwd): " in out and "metadata: env" in out and "goal_dist (" in out


def test_bad_options_are_argparse_errors(good: Path, capsys: pytest.CaptureFixture[str]) -> None:
    for argv in (
        ["tree", "show", str(good), "--max-depth", "-1"],
        ["tree", "show", str(good), "--format", "html"],
        ["tree", "export", str(good)],  # --to is required
        ["tree", "export", str(good), "--to", "rust"],
        ["tree", "export", str(good), "--to", "dot", "--highlight", "1,x"],
    ):
        with pytest.raises(SystemExit) as info:
            main(argv)
        assert info.value.code == 2
    capsys.readouterr()
    assert main(["tree"]) == 2
    assert "validate" in capsys.readouterr().out


# ---------------------------------------------------------------------------- export
@pytest.mark.parametrize("fmt", ["text", "dot", "python", "c"])
def test_export_to_stdout_and_file(
    fmt: str, good: Path, tmp_path: Path, capsys: pytest.CaptureFixture[str]
) -> None:
    tree = DecisionTree.load(good)
    expected = {
        "text": export_text(tree),
        "dot": export_graphviz(tree),
        "python": export_python(tree),
        "c": export_c(tree),
    }[fmt]
    code, out, err = run(capsys, "tree", "export", str(good), "--to", fmt)
    assert code == 0 and err == "" and out == expected
    target = tmp_path / f"policy.{fmt}"
    code, out, _ = run(capsys, "tree", "export", str(good), "--to", fmt, "-o", str(target))
    assert code == 0 and out == ""
    assert target.read_text() == expected
    assert target.stat().st_mode & 0o777 == 0o666 & ~_umask()
    assert sorted(p.name for p in tmp_path.iterdir()) == sorted(["good.json", target.name])


def _umask() -> int:
    mask = os.umask(0)
    os.umask(mask)
    return mask


def test_export_options(good: Path, capsys: pytest.CaptureFixture[str]) -> None:
    tree = DecisionTree.load(good)
    _, out, _ = run(capsys, "tree", "export", str(good), "--to", "python", "--name", "drive")
    assert out == export_python(tree, name="drive")
    namespace: dict = {}
    exec(out, namespace)
    X = np.random.default_rng(1).normal(size=(500, 4))
    assert [namespace["drive"](row) for row in X.tolist()] == tree.predict(X).tolist()
    _, out, _ = run(capsys, "tree", "export", str(good), "--to", "c", "--name", "drive")
    assert "int drive(const float *obs)" in out
    _, out, _ = run(capsys, "tree", "export", str(good), "--to", "dot", "--highlight", "0,2",
                    "--max-depth", "2", "--name", "g")  # fmt: skip
    assert out == export_graphviz(tree, highlight=[0, 2], max_depth=2, graph_name="g")
    for argv, message in (
        (["--to", "python", "--name", "class"], "keyword"),
        (["--to", "c", "--name", "9x"], "identifier"),
        (["--to", "text", "--name", "x"], "--name"),
        (["--to", "python", "--highlight", "1"], "--highlight"),
        (["--to", "c", "--max-depth", "2"], "--max-depth"),
        (["--to", "dot", "--highlight", "100000"], "highlight"),
    ):
        code, out, err = run(capsys, "tree", "export", str(good), *argv)
        assert code == 1 and out == ""
        assert message in one_error_line(err)


def test_unwritable_output_leaves_nothing(
    good: Path, tmp_path: Path, capsys: pytest.CaptureFixture[str]
) -> None:
    missing_dir = tmp_path / "no" / "such" / "dir" / "policy.c"
    code, out, err = run(capsys, "tree", "export", str(good), "--to", "c", "-o", str(missing_dir))
    assert code == 1 and out == ""
    assert f"cannot write {missing_dir}" in one_error_line(err)
    assert not (tmp_path / "no").exists()
    code, _, err = run(capsys, "tree", "export", str(good), "--to", "c", "-o", str(tmp_path))
    assert code == 1 and "is a folder" in one_error_line(err)


def test_failed_write_keeps_the_old_file(
    good: Path, tmp_path: Path, capsys: pytest.CaptureFixture[str], monkeypatch: pytest.MonkeyPatch
) -> None:
    """A write that fails half way (disk full) leaves the target as it was and no temp file."""
    target = tmp_path / "policy.py"
    target.write_text("# the previous export\n")

    def disk_full(fd: int) -> None:
        raise OSError(28, "No space left on device")

    monkeypatch.setattr(os, "fsync", disk_full)
    code, out, err = run(capsys, "tree", "export", str(good), "--to", "python", "-o", str(target))
    assert code == 1 and out == ""
    assert "No space left on device" in one_error_line(err)
    assert target.read_text() == "# the previous export\n"
    assert sorted(p.name for p in tmp_path.iterdir()) == ["good.json", "policy.py"]


@pytest.mark.skipif(os.name != "posix" or os.geteuid() == 0, reason="needs a non-root POSIX user")
def test_read_only_folder(good: Path, tmp_path: Path, capsys: pytest.CaptureFixture[str]) -> None:
    folder = tmp_path / "ro"
    folder.mkdir()
    folder.chmod(0o500)
    try:
        code, _, err = run(capsys, "tree", "export", str(good), "--to", "c", "-o",
                           str(folder / "p.c"))  # fmt: skip
        assert code == 1 and "Permission denied" in one_error_line(err)
        assert list(folder.iterdir()) == []
    finally:
        folder.chmod(0o700)


# ---------------------------------------------------------------------------- a real process
def msviper_command() -> list[str]:
    script = Path(sys.executable).with_name("msviper")
    return [str(script)] if script.exists() else [sys.executable, "-m", "msviper_gym"]


def test_real_process_error_and_debug(good: Path, tmp_path: Path) -> None:
    bad = write_bad(tmp_path, good, "truncated")
    proc = subprocess.run([*msviper_command(), "tree", "validate", str(bad)],
                          capture_output=True, text=True, check=False)  # fmt: skip
    assert proc.returncode != 0
    assert proc.stdout == ""
    assert len(proc.stderr.strip().splitlines()) == 1
    assert proc.stderr.startswith("msviper: error: ") and "Traceback" not in proc.stderr
    proc = subprocess.run([*msviper_command(), "--debug", "tree", "validate", str(bad)],
                          capture_output=True, text=True, check=False)  # fmt: skip
    assert proc.returncode != 0
    assert "Traceback" in proc.stderr and "TreeFormatError" in proc.stderr
    proc = subprocess.run([*msviper_command(), "tree", "validate", str(good)],
                          capture_output=True, text=True, check=False)  # fmt: skip
    assert proc.returncode == 0 and proc.stdout.startswith("OK ")


# ---------------------------------------------------------------------------- hostile content
def test_names_are_printed_sanitised(tmp_path: Path, capsys: pytest.CaptureFixture[str]) -> None:
    """A newline, an escape code or a lone surrogate in a name cannot fake lines, colour the
    terminal or make show fail where validate says OK."""
    tree = make_tree()
    names = list(FEATURES)
    names[0] = "goal\nfake line\x1b[31m"
    tree = DecisionTree(
        feature=tree.feature, threshold=tree.threshold, left=tree.left, right=tree.right,
        action=tree.action, n_features=4, feature_names=names,
        action_names=["fwd\x1b[2J", "left", "right", "st\ud800op"],
        metadata={"key\nwith newline": 1, "esc\x1b]0;title\x07": 2, "sur\udc80": 3},
    )  # fmt: skip
    path = tmp_path / "hostile.json"
    tree.save(path)
    code, out, err = run(capsys, "tree", "validate", str(path))
    assert code == 0
    for fmt in ("summary", "text"):
        code, out, err = run(capsys, "tree", "show", str(path), "--format", fmt)
        assert code == 0 and err == ""
        assert "\x1b" not in out and "\x07" not in out
        out.encode("utf-8")  # no lone surrogate reaches stdout
        assert "fake line" not in out.splitlines()
    code, out, _ = run(capsys, "tree", "show", str(path), "--format", "summary")
    assert "key\\nwith newline" in out and "sur\\udc80" in out
    assert len(out.splitlines()) == 10


def test_show_streams_a_deep_chain(
    tmp_path: Path, capsys: pytest.CaptureFixture[str], monkeypatch: pytest.MonkeyPatch
) -> None:
    from msviper_gym.cli import tree as cli_tree

    depth = 5000
    n = 2 * depth + 1
    feature, left, right = np.full(n, -1), np.full(n, -1), np.full(n, -1)
    for d in range(depth):
        feature[2 * d], left[2 * d], right[2 * d] = 0, 2 * d + 1, 2 * d + 2
    chain = DecisionTree(feature=feature, threshold=np.arange(n, dtype=float), left=left,
                         right=right, action=np.zeros(n, dtype=int), n_features=1)  # fmt: skip
    path = tmp_path / "chain.json"
    chain.save(path)
    expected = export_text(chain, max_depth=300)

    def whole_text(*args, **kwargs):
        raise AssertionError("tree show built the whole text")

    monkeypatch.setattr(cli_tree, "export_text", whole_text)
    code, out, _ = run(capsys, "tree", "show", str(path), "--max-depth", "300")
    assert code == 0 and out == expected
    code, out, _ = run(capsys, "tree", "show", str(path))
    assert code == 0 and len(out.splitlines()) == 3 * depth + 1


def test_huge_decimals_is_one_line(good: Path, capsys: pytest.CaptureFixture[str]) -> None:
    code, out, err = run(capsys, "tree", "show", str(good), "--decimals", "1000000000")
    assert code == 1 and out == ""
    assert "decimals must be an integer from 0 to 40, got 1000000000" in one_error_line(err)
    code, _, err = run(capsys, "tree", "export", str(good), "--to", "dot", "--decimals", "99")
    assert code == 1 and "decimals" in one_error_line(err)


def test_unwritable_output_is_found_before_the_tree_is_read(
    tmp_path: Path, capsys: pytest.CaptureFixture[str]
) -> None:
    code, _, err = run(capsys, "tree", "export", str(tmp_path / "missing.json"), "--to", "c",
                       "-o", str(tmp_path / "no" / "p.c"))  # fmt: skip
    assert code == 1 and "cannot write" in one_error_line(err) and "does not exist" in err


def test_fix_and_envs_show_check_their_output_before_the_work(
    good: Path, tmp_path: Path, capsys: pytest.CaptureFixture[str], monkeypatch: pytest.MonkeyPatch
) -> None:
    import msviper_gym.fixes
    from msviper_gym.cli import envs as cli_envs

    def no_work(*args, **kwargs):
        raise AssertionError("the work ran before the output was checked")

    monkeypatch.setattr(msviper_gym.fixes, "fix_tree", no_work)
    monkeypatch.setattr(cli_envs, "rollout_frames", no_work)
    out = tmp_path / "no" / "fixed.json"
    code, _, err = run(capsys, "fix", "freezing", str(good), "--env", "MSViper/Indoor-v0",
                       "--out", str(out))  # fmt: skip
    assert code == 1 and "does not exist" in one_error_line(err)
    code, _, err = run(capsys, "fix", "freezing", str(good), "--env", "MSViper/Indoor-v0",
                       "--out", str(tmp_path))  # fmt: skip
    assert code == 1 and "is a folder" in one_error_line(err)
    code, _, err = run(capsys, "envs", "show", "MSViper/Indoor-v0", "-o", str(out.with_suffix(".gif")))
    assert code == 1 and "does not exist" in one_error_line(err)


def test_error_lines_are_capped(
    good: Path, tmp_path: Path, capsys: pytest.CaptureFixture[str], monkeypatch: pytest.MonkeyPatch
) -> None:
    from msviper_gym.cli import tree as cli_tree
    from msviper_gym.errors import MsviperError

    data = json.loads(good.read_text())
    data["metadata"] = {"k" * 20_000: float("nan")}
    bad = tmp_path / "long_key.json"
    bad.write_text(json.dumps(data).replace("NaN", "1e999"))
    code, _, err = run(capsys, "tree", "validate", str(bad))
    assert code == 1 and len(one_error_line(err)) < 600

    def huge(path: str):
        raise MsviperError("v" * 1_500_000)

    monkeypatch.setattr(cli_tree, "_load", huge)
    code, _, err = run(capsys, "tree", "validate", str(good))
    line = one_error_line(err)
    assert code == 1 and len(line) < 2200 and "(1500000 chars)" in line
