"""The top-level package: a curated, lazily imported public API."""

from __future__ import annotations

import subprocess
import sys

import pytest

import msviper_gym


@pytest.mark.parametrize("name", sorted(set(msviper_gym.__all__) - {"__version__"}))
def test_every_public_name_resolves(name: str) -> None:
    assert getattr(msviper_gym, name) is not None


def test_unknown_attribute_is_an_attribute_error() -> None:
    with pytest.raises(AttributeError, match="no attribute 'Nope'"):
        _ = msviper_gym.Nope


def test_import_does_not_load_torch_or_sklearn() -> None:
    code = "import sys, msviper_gym; print('torch' in sys.modules, 'sklearn' in sys.modules)"
    out = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True, check=True)
    assert out.stdout.split() == ["False", "False"]
