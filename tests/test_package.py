"""The top-level package: a curated, lazily imported public API."""

from __future__ import annotations

import subprocess
import sys
from pathlib import Path

import pytest

import msviper_gym


@pytest.mark.parametrize("name", sorted(set(msviper_gym.__all__) - {"__version__"}))
def test_every_public_name_resolves(name: str) -> None:
    assert getattr(msviper_gym, name) is not None


def test_unknown_attribute_is_an_attribute_error() -> None:
    with pytest.raises(AttributeError, match="no attribute 'Nope'"):
        _ = msviper_gym.Nope


def _loaded_after(code: str) -> list[str]:
    probe = (
        f"import sys; {code}; "
        "print(' '.join(m for m in ('torch', 'sklearn', 'stable_baselines3') if m in sys.modules))"
    )
    out = subprocess.run([sys.executable, "-c", probe], capture_output=True, text=True, check=True)
    return out.stdout.split()


def test_import_does_not_load_torch_or_sklearn() -> None:
    assert _loaded_after("import msviper_gym") == []
    assert _loaded_after("import msviper_gym; msviper_gym.get_feature_layout; msviper_gym.expert_path") == []


def test_a_public_name_loads_its_dependencies_when_used() -> None:
    assert "torch" in _loaded_after("import msviper_gym; msviper_gym.TreePolicy")


def test_all_is_short_sorted_and_listed_by_dir() -> None:
    public = [n for n in msviper_gym.__all__ if n != "__version__"]
    assert public == sorted(public)
    assert len(msviper_gym.__all__) <= 20
    assert set(msviper_gym.__all__) <= set(dir(msviper_gym))


def test_resolve_expert_path(tmp_path) -> None:
    from msviper_gym.resources import expert_path, resolve_expert_path

    assert resolve_expert_path(None) == expert_path("indoor")
    zip_path = tmp_path / "e.zip"
    zip_path.write_bytes(b"")
    assert resolve_expert_path(str(zip_path)) == zip_path
    with pytest.raises(FileNotFoundError, match=r"expert file '.*nope.zip' does not exist"):
        resolve_expert_path(str(tmp_path / "nope.zip"))
    with pytest.raises(ValueError, match=r"unknown shipped expert 'indor'.*pass --expert ZIP"):
        resolve_expert_path(None, error=ValueError, default="indor")

    class Named:
        name = "mine"

    assert resolve_expert_path(None, Named()) == Path("mine")
    assert resolve_expert_path(str(tmp_path / "label.zip"), Named()) == tmp_path / "label.zip"
