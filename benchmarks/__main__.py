"""``python -m benchmarks [name ...] [--quick] [--list]``: run the benchmark modules by name.

A name is the module's name with or without its ``bench_`` prefix (``tree`` or ``bench_tree``).
Every argument that is not a name (``--quick`` and the like) goes to each benchmark's
``main(argv)``.
"""

from __future__ import annotations

import argparse
import importlib
import sys
import time
from collections.abc import Sequence

from benchmarks import PREFIX, available


def _did_you_mean(name: str, valid: Sequence[str]) -> str:
    import difflib

    match = difflib.get_close_matches(name, list(valid), n=1, cutoff=0.5)
    return f" Did you mean {match[0]!r}?" if match else ""


def main(argv: Sequence[str] | None = None) -> int:
    """Run the named benchmarks (all when none is named); return the exit status."""
    parser = argparse.ArgumentParser(
        prog="python -m benchmarks",
        description="Run msviper-gym benchmarks; unknown options are passed to each one.",
    )
    parser.add_argument("names", nargs="*", help="benchmarks to run (default: all)")
    parser.add_argument("--list", action="store_true", help="list the benchmarks and exit")
    args, passthrough = parser.parse_known_args(argv)
    names = available()
    if args.list:
        print("\n".join(names))
        return 0
    chosen = []
    for raw in args.names:
        name = raw.removeprefix(PREFIX).removesuffix(".py")
        if name not in names:
            print(
                f"error: no benchmark named {raw!r}; expected one of {names}."
                + _did_you_mean(name, names),
                file=sys.stderr,
            )
            return 2
        chosen.append(name)
    for name in chosen or names:
        module = importlib.import_module(f"benchmarks.{PREFIX}{name}")
        print(f"== {PREFIX}{name} ==", flush=True)
        start = time.perf_counter()
        module.main(list(passthrough))
        print(f"== {PREFIX}{name}: {time.perf_counter() - start:.1f} s ==\n", flush=True)
    return 0


if __name__ == "__main__":
    sys.exit(main())
