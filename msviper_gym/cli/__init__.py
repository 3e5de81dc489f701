"""The ``msviper`` command line.

Each command group lives in its own module under :mod:`msviper_gym.cli` and exposes
``register(subparsers)``, which adds its parser and sets ``func`` (a callable taking the parsed
arguments and returning an exit code). A failing command prints one line, ``msviper: error: ...``,
and exits non-zero; ``--debug`` shows the traceback instead.
"""

from __future__ import annotations

import argparse
import importlib
import sys
from collections.abc import Sequence

from msviper_gym._version import __version__

__all__ = ["build_parser", "main"]

#: Longest error line the CLI prints (longer messages are cut, their length said).
_MAX_MESSAGE = 2000

# Command group -> module that registers it.
_COMMANDS: dict[str, str] = {
    "envs": "msviper_gym.cli.envs",
    "tree": "msviper_gym.cli.tree",
    "distill": "msviper_gym.cli.distill",
    "train": "msviper_gym.cli.train",
    "fix": "msviper_gym.cli.fix",
    "verify": "msviper_gym.cli.verify",
    "demo": "msviper_gym.cli.experiment",
    "experiment": "msviper_gym.cli.experiment",
}


def build_parser() -> argparse.ArgumentParser:
    """Build the ``msviper`` argument parser with every command group."""
    parser = argparse.ArgumentParser(
        prog="msviper",
        description=(
            "Distil RL navigation policies into decision trees you can read, verify and fix "
            "(MSVIPER)."
        ),
    )
    parser.add_argument("--version", action="version", version=f"msviper-gym {__version__}")
    parser.add_argument(
        "--debug", action="store_true", help="show the full traceback when a command fails"
    )
    subparsers = parser.add_subparsers(dest="command", metavar="COMMAND")
    for module in dict.fromkeys(_COMMANDS.values()):  # a module may register several commands
        importlib.import_module(module).register(subparsers)
    return parser


def main(argv: Sequence[str] | None = None) -> int:
    """Run the ``msviper`` command line; return the exit code."""
    parser = build_parser()
    args = parser.parse_args(argv)
    if getattr(args, "func", None) is None:
        parser.print_help()
        return 2
    try:
        return int(args.func(args) or 0)
    except KeyboardInterrupt:
        print("msviper: interrupted", file=sys.stderr)
        return 130
    except Exception as exc:  # one line for the user; --debug for the traceback
        if args.debug:
            raise
        message = str(exc).strip().splitlines()[0] if str(exc).strip() else type(exc).__name__
        if len(message) > _MAX_MESSAGE:  # a huge value pasted into a message: keep one line
            message = f"{message[:_MAX_MESSAGE]}... ({len(message)} chars)"
        print(f"msviper: error: {message} (run with --debug for the traceback)", file=sys.stderr)
        return 1


if __name__ == "__main__":  # pragma: no cover
    sys.exit(main())
