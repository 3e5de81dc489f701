"""How a result was made: package versions, the git commit and the command line.

Every manifest and report of msviper-gym records its provenance through this module, so they
all name the same packages under the same keys::

    provenance()
    # {"versions": {"msviper-gym": "0.1.0", "python": "3.11.9", "gymnasium": "1.0.0", ...},
    #  "commit": "81aa283...", "command": ["msviper", "train", ...], "platform": "Linux-..."}

Versions are read from the installed distributions' metadata (``importlib.metadata``), so asking
for them imports neither torch nor scikit-learn.
"""

from __future__ import annotations

import platform
import subprocess
import sys
from collections.abc import Sequence
from importlib.metadata import PackageNotFoundError, version
from pathlib import Path
from typing import Any

__all__ = ["DISTRIBUTIONS", "command_line", "git_commit", "package_versions", "provenance"]

#: The distributions whose versions a manifest records, besides msviper-gym and Python.
DISTRIBUTIONS = ("gymnasium", "stable-baselines3", "scikit-learn", "numpy", "torch")


def package_versions(distributions: Sequence[str] = DISTRIBUTIONS) -> dict[str, str]:
    """``{"msviper-gym": ..., "python": ..., <distribution>: <version>}``; a distribution that is
    not installed is left out."""
    from msviper_gym._version import __version__

    out = {"msviper-gym": __version__, "python": platform.python_version()}
    for dist in distributions:
        try:
            out[dist] = version(dist)
        except PackageNotFoundError:
            continue
    return out


def git_commit(path: str | Path | None = None) -> str | None:
    """The commit checked out where ``path`` lies (default: this package's source), or ``None``
    outside a git checkout or without git."""
    where = Path(path) if path is not None else Path(__file__).resolve().parent
    try:
        out = subprocess.run(
            ["git", "rev-parse", "HEAD"],
            cwd=where,
            capture_output=True,
            text=True,
            timeout=10,
            check=True,
        )
    except (OSError, subprocess.SubprocessError):
        return None
    return out.stdout.strip() or None


def command_line(argv: Sequence[str] | None = None) -> list[str]:
    """The command that is running, as a list: the program's file name, then its arguments."""
    argv = list(sys.argv if argv is None else argv)
    if not argv:
        return []
    return [Path(argv[0]).name, *argv[1:]]


def provenance(argv: Sequence[str] | None = None) -> dict[str, Any]:
    """Versions, commit, command line and platform in one JSON-ready dict."""
    return {
        "versions": package_versions(),
        "commit": git_commit(),
        "command": command_line(argv),
        "platform": platform.platform(),
    }
