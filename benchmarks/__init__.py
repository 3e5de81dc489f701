"""Benchmarks of msviper-gym: one ``bench_<name>.py`` module per part, each with ``main(argv)``.

Run them with ``python -m benchmarks [name ...] [options]`` (all of them when no name is given;
``python -m benchmarks --list`` names them). Options other than names (``--quick``) are passed on
to every benchmark's ``main``. Each benchmark prints its figures beside the project's targets,
marked PASS or SHORT; none asserts a time.
"""

from __future__ import annotations

import pkgutil
from pathlib import Path

__all__ = ["available"]

PREFIX = "bench_"


def available() -> list[str]:
    """Names (without the ``bench_`` prefix) of the benchmark modules in this folder, sorted."""
    return sorted(
        info.name[len(PREFIX) :]
        for info in pkgutil.iter_modules([str(Path(__file__).parent)])
        if info.name.startswith(PREFIX) and not info.ispkg
    )
