"""The fix modules import only downward: nothing from reporting, experiments, verify or the CLI
(lazy imports inside functions included), and nothing from the re-export shims."""

from __future__ import annotations

import ast
from pathlib import Path

import msviper_gym.fixes

#: Layers above fixes, and the shims that re-export fixes (importing them would be a cycle).
FORBIDDEN = (
    "msviper_gym.report", "msviper_gym.reporting", "msviper_gym.experiments", "msviper_gym.cli",
    "msviper_gym.verify", "msviper_gym.demo", "msviper_gym.demo_report", "msviper_gym.plugins",
    "msviper_gym.testing",
)


def _imports(path: Path) -> list[tuple[int, str]]:
    tree = ast.parse(path.read_text(encoding="utf-8"))
    out: list[tuple[int, str]] = []
    for node in ast.walk(tree):
        if isinstance(node, ast.Import):
            out += [(node.lineno, a.name) for a in node.names]
        elif isinstance(node, ast.ImportFrom) and node.module and node.level == 0:
            out.append((node.lineno, node.module))
            if node.module == "msviper_gym":
                out += [(node.lineno, f"msviper_gym.{a.name}") for a in node.names]
    return out


def test_fix_modules_import_only_downward() -> None:
    root = Path(msviper_gym.fixes.__file__).parent
    bad = [
        f"{path.name}:{line}: {name}"
        for path in sorted(root.glob("*.py"))
        for line, name in _imports(path)
        if any(name == f or name.startswith(f + ".") for f in FORBIDDEN)
    ]
    assert not bad, "msviper_gym.fixes imports upward:\n" + "\n".join(bad)
