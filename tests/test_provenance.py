"""Provenance capture (``msviper_gym._provenance``)."""

from __future__ import annotations

import json
import subprocess
import sys
from pathlib import Path

from msviper_gym import __version__
from msviper_gym._provenance import command_line, git_commit, package_versions, provenance


def test_versions_name_the_package_python_and_the_stack() -> None:
    versions = package_versions()
    assert versions["msviper-gym"] == __version__
    assert versions["python"].count(".") == 2
    assert {"gymnasium", "numpy"} <= set(versions)
    assert "not-a-distribution-xyz" not in package_versions(("not-a-distribution-xyz",))


def test_command_line_is_the_program_name_and_its_arguments() -> None:
    assert command_line(["/usr/bin/msviper", "train", "--seed", "3"]) == ["msviper", "train", "--seed", "3"]
    assert command_line([]) == []


def test_git_commit_outside_a_checkout_is_none(tmp_path: Path) -> None:
    assert git_commit(tmp_path) is None
    commit = git_commit()
    assert commit is None or len(commit) == 40


def test_provenance_is_json_ready() -> None:
    json.dumps(provenance(["x", "y"]), allow_nan=False)


def test_asking_for_versions_imports_no_heavy_package() -> None:
    code = (
        "import sys; from msviper_gym._provenance import provenance; provenance(); "
        "print(sorted(m for m in ('torch', 'sklearn', 'stable_baselines3') if m in sys.modules))"
    )
    out = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True, check=True)
    assert out.stdout.strip() == "[]"
