"""The wheel carries registry.toml and envs/*.toml, and a non-editable install finds them."""

from __future__ import annotations

import subprocess
import sys
import sysconfig
import zipfile
from pathlib import Path

import pytest

ROOT = Path(__file__).resolve().parent.parent


@pytest.fixture(scope="module")
def wheel(tmp_path_factory: pytest.TempPathFactory) -> Path:
    out = tmp_path_factory.mktemp("dist")
    subprocess.run(
        [sys.executable, "-m", "build", "--wheel", "--no-isolation", "--outdir", str(out), str(ROOT)],
        check=True,
        capture_output=True,
    )
    (path,) = out.glob("msviper_gym-*.whl")
    return path


@pytest.mark.slow
def test_wheel_contains_data_files(wheel: Path) -> None:
    names = set(zipfile.ZipFile(wheel).namelist())
    assert "msviper_gym/_data/registry.toml" in names
    for scenario_file in (ROOT / "envs").glob("*.toml"):
        assert f"msviper_gym/_data/envs/{scenario_file.name}" in names
    for spec_file in (ROOT / "specs").glob("*.toml"):
        assert f"msviper_gym/_data/specs/{spec_file.name}" in names
    assert not any(name.startswith("tests/") for name in names)


@pytest.mark.slow
def test_non_editable_install_finds_data(wheel: Path, tmp_path: Path) -> None:
    """Install the wheel (not editable) into a scratch venv and import it from elsewhere.

    The scratch venv gets the dependencies from this interpreter's site-packages through a
    plain path entry, which does not process the editable install's .pth file, so the only
    msviper_gym it can import is the one from the wheel.
    """
    venv = tmp_path / "venv"
    subprocess.run([sys.executable, "-m", "venv", "--without-pip", str(venv)], check=True)
    scratch_python = venv / "bin" / "python"
    site = Path(
        subprocess.run(
            [str(scratch_python), "-c", "import sysconfig; print(sysconfig.get_paths()['purelib'])"],
            check=True,
            capture_output=True,
            text=True,
        ).stdout.strip()
    )
    subprocess.run(
        [sys.executable, "-m", "pip", "install", "--quiet", "--no-deps", "--target", str(site), str(wheel)],
        check=True,
        capture_output=True,
    )
    (site / "_deps.pth").write_text(sysconfig.get_paths()["purelib"] + "\n")
    probe = (
        "import msviper_gym, gymnasium as gym\n"
        "from msviper_gym.registration import load_registry\n"
        "from msviper_gym.resources import data_dir, registry_path\n"
        "print(msviper_gym.__file__)\n"
        "print(data_dir())\n"
        "print(all(r.id in gym.registry for r in load_registry()))\n"
        "print(sorted(p.name for p in (data_dir() / 'envs').glob('*.toml')))\n"
    )
    result = subprocess.run(
        [str(scratch_python), "-c", probe], cwd=tmp_path, check=True, capture_output=True, text=True
    )
    module_file, data, all_registered, envs = result.stdout.strip().splitlines()
    assert Path(module_file).is_relative_to(site)
    assert Path(data) == site / "msviper_gym" / "_data"
    assert all_registered == "True"
    assert envs == str(sorted(p.name for p in (ROOT / "envs").glob("*.toml")))
