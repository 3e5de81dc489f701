"""The README's Python examples run as written, in order, in a scratch directory."""

from __future__ import annotations

import re
from pathlib import Path

import pytest

README = Path(__file__).resolve().parent.parent / "README.md"


def python_blocks() -> list[str]:
    return re.findall(r"```python\n(.*?)```", README.read_text(encoding="utf-8"), flags=re.S)


def test_readme_has_examples() -> None:
    assert len(python_blocks()) >= 4


@pytest.mark.slow
def test_readme_examples_run(tmp_path: Path, monkeypatch: pytest.MonkeyPatch, capsys) -> None:
    monkeypatch.chdir(tmp_path)
    namespace: dict = {}
    for block in python_blocks():
        exec(compile(block, str(README), "exec"), namespace)
    assert (tmp_path / "tree.json").is_file() and (tmp_path / "ppo_tree.zip").is_file()
    assert type(namespace["model"].policy).__name__ == "TreePolicy"
    assert 1 <= namespace["msviper"].tree_.n_nodes <= 255
    assert (tmp_path / "runs" / "msviper" / "history.jsonl").is_file()
    assert "|---" in capsys.readouterr().out  # export_text printed the tree


def test_readme_imports_come_from_the_top_level_package() -> None:
    import msviper_gym

    imported = []
    for block in python_blocks():
        for module, names in re.findall(r"^from (msviper_gym[\w.]*) import (.+)$", block, flags=re.M):
            assert module == "msviper_gym", f"the README imports from {module}; use msviper_gym"
            imported += [n.strip() for n in names.split(",")]
    assert imported
    assert set(imported) <= set(msviper_gym.__all__)
