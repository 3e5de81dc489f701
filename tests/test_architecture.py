"""The package's layers import one way (the import-linter contract in ``pyproject.toml``)."""

from __future__ import annotations

import pkgutil
import shutil
import subprocess
import sys
from pathlib import Path

import pytest

import msviper_gym

if sys.version_info >= (3, 11):
    import tomllib
else:  # pragma: no cover - Python 3.10 only
    import tomli as tomllib

ROOT = Path(__file__).resolve().parent.parent
LINT_IMPORTS = shutil.which("lint-imports", path=str(Path(sys.executable).parent)) or shutil.which(
    "lint-imports"
)


def _contract() -> dict:
    config = tomllib.loads((ROOT / "pyproject.toml").read_text(encoding="utf-8"))["tool"]["importlinter"]
    (contract,) = [c for c in config["contracts"] if c["type"] == "layers"]
    return contract


def test_every_module_of_the_package_is_in_a_layer() -> None:
    layered = {name.strip() for layer in _contract()["layers"] for name in layer.replace("|", ":").split(":")}
    top = {info.name for info in pkgutil.iter_modules(msviper_gym.__path__)}
    assert top - layered == set(), "give these modules a layer in [tool.importlinter]"
    assert layered - top == set(), "these layers name modules that do not exist"


@pytest.mark.skipif(LINT_IMPORTS is None, reason="import-linter is not installed (dev extra)")
def test_the_layers_contract_is_kept() -> None:
    out = subprocess.run([LINT_IMPORTS], cwd=ROOT, capture_output=True, text=True)
    assert out.returncode == 0, out.stdout[-4000:] + out.stderr[-2000:]
