"""``msviper tree``: look at, check and export saved decision trees.

::

    msviper tree show FILE [--max-depth N] [--format text|summary] [--decimals D] [--samples]
    msviper tree export FILE --to text|dot|python|c [--name NAME] [-o OUT] [--max-depth N]
                        [--highlight IDS]
    msviper tree validate FILE

Output goes to stdout unless ``-o`` names a file; that file is written to a temporary file in the
same folder and renamed over the target, so it is either the complete export or untouched.
"""

from __future__ import annotations

import argparse
import contextlib
import os
import sys
import tempfile
from collections import Counter
from pathlib import Path
from typing import Any

from msviper_gym.errors import MsviperError
from msviper_gym.tree.core import LEAF, DecisionTree
from msviper_gym.tree.export import (
    _check_decimals,
    _walk,
    export_c,
    export_graphviz,
    export_python,
    export_text,
    iter_text,
    printable,
)

__all__ = ["TreeFileError", "TreeUsageError", "register"]

_FORMATS = ("text", "dot", "python", "c")


class TreeFileError(MsviperError, OSError):
    """A tree file cannot be read, or an output file cannot be written."""


class TreeUsageError(MsviperError, ValueError):
    """Command-line options that do not go together."""


# ---------------------------------------------------------------------------- helpers
def _load(path: str) -> DecisionTree:
    """Load a tree file; a missing or unreadable file becomes one clear message."""
    p = Path(path)
    if not p.exists():
        raise TreeFileError(f"no such tree file: {path}")
    if p.is_dir():
        raise TreeFileError(f"{path} is a folder, not a tree file")
    try:
        return DecisionTree.load(p)
    except MsviperError:
        raise
    except OSError as exc:
        raise TreeFileError(f"cannot read {path}: {exc.strerror or exc}") from exc


def _write_atomic(path: str, text: str) -> None:
    """Write ``text`` to ``path`` via a temporary file in the same folder and a rename."""
    target = Path(path)
    if target.is_dir():
        raise TreeFileError(f"cannot write {path}: it is a folder")
    folder = target.parent
    try:
        fd, tmp = tempfile.mkstemp(dir=folder, prefix=f".{target.name}.", suffix=".tmp")
    except OSError as exc:
        raise TreeFileError(f"cannot write {path}: {exc.strerror or exc}") from exc
    try:
        with os.fdopen(fd, "w", encoding="utf-8", newline="\n") as fh:
            fh.write(text)
            fh.flush()
            os.fsync(fh.fileno())
        if target.exists():
            mode = target.stat().st_mode & 0o7777
        else:
            umask = os.umask(0)
            os.umask(umask)
            mode = 0o666 & ~umask
        os.chmod(tmp, mode)
        os.replace(tmp, target)
    except BaseException as exc:
        with contextlib.suppress(OSError):
            os.unlink(tmp)
        if isinstance(exc, OSError):
            raise TreeFileError(f"cannot write {path}: {exc.strerror or exc}") from exc
        raise


def _emit(text: str, out: str | None) -> None:
    if out is None or out == "-":
        print(text, end="")
    else:
        _write_atomic(out, text)


def _facts(tree: DecisionTree) -> dict[str, Any]:
    """Counts over the nodes reachable from the root (checking the structure on the way)."""
    walk = _walk(tree)
    leaves = [i for i in walk.order if tree.left[i] == LEAF]
    splits = Counter(int(tree.feature[i]) for i in walk.order if tree.left[i] != LEAF)
    return {
        "nodes": tree.node_count,
        "reachable": len(walk.order),
        "leaves": len(leaves),
        "depth": walk.max_depth,
        "features": tree.n_features,
        "used": splits,
        "leaf_actions": Counter(int(tree.action[i]) for i in leaves),
    }


def _action_label(tree: DecisionTree, a: int) -> str:
    names = tree.action_names
    if 0 <= a < len(names) and names[a] != str(a):
        return f"{a} ({printable(names[a], 60)})"
    return str(a)


def _summary(path: str, tree: DecisionTree) -> str:
    f = _facts(tree)
    detached = f["nodes"] - f["reachable"]
    lines = [
        f"file:     {printable(path)}",
        f"nodes:    {f['nodes']}"
        + (f" ({f['reachable']} reachable, {detached} detached)" if detached else ""),
        f"leaves:   {f['leaves']}",
        f"depth:    {f['depth']}",
        f"features: {f['features']} ({len(f['used'])} used in splits)",
        f"actions:  {len(tree.action_names)}",
    ]
    if f["used"]:
        top = ", ".join(
            f"{printable(tree.feature_names[k], 60)} ({n})" for k, n in f["used"].most_common(5)
        )
        lines.append(f"most split features: {top}")
    lines.append(
        "leaves by action: "
        + ", ".join(f"{_action_label(tree, a)}: {n}" for a, n in sorted(f["leaf_actions"].items()))
    )
    lines.append(f"layout:   {'yes' if tree.layout else 'no'}")
    if tree.metadata:
        keys = sorted(str(k) for k in tree.metadata)
        shown = ", ".join(printable(k, 60) for k in keys[:20])
        lines.append("metadata: " + shown + (f", ... ({len(keys)} keys)" if len(keys) > 20 else ""))
    return "\n".join(lines) + "\n"


def _node_ids(text: str) -> list[int]:
    """Parse ``--highlight 3,7,12``."""
    try:
        return [int(part) for part in text.split(",") if part.strip()]
    except ValueError:
        raise argparse.ArgumentTypeError(
            f"expected comma-separated node ids like 3,7,12, got {text!r}"
        ) from None


def _check_output(path: str | None) -> None:
    """Fail in one line, before any work, when ``-o`` cannot be written."""
    if path is None or path == "-":
        return
    target = Path(path)
    folder = target.parent if str(target.parent) else Path(".")
    if target.is_dir():
        raise TreeFileError(f"cannot write {path}: it is a folder")
    if not folder.is_dir():
        raise TreeFileError(f"cannot write {path}: folder {str(folder)!r} does not exist")
    if not os.access(folder, os.W_OK | os.X_OK) or (
        target.exists() and not os.access(target, os.W_OK)
    ):
        raise TreeFileError(f"cannot write {path}: Permission denied")


def _non_negative(text: str) -> int:
    try:
        value = int(text)
    except ValueError:
        value = -1
    if value < 0:
        raise argparse.ArgumentTypeError(
            f"expected a non-negative integer, got {printable(text, 40)}"
        )
    return value


# ---------------------------------------------------------------------------- commands
def _cmd_show(args: argparse.Namespace) -> int:
    _check_decimals(args.decimals)  # before the file is read
    tree = _load(args.file)
    if args.format == "summary":
        print(_summary(args.file, tree), end="")
    else:  # streamed: a deep tree's text can be far larger than the tree
        lines = iter_text(
            tree, max_depth=args.max_depth, decimals=args.decimals, show_samples=args.samples
        )
        write = sys.stdout.write
        for line in lines:
            write(line)
            write("\n")
    return 0


def _cmd_export(args: argparse.Namespace) -> int:
    if args.name is not None and args.to == "text":
        raise TreeUsageError("--name applies to --to dot, python and c, not text")
    if args.highlight is not None and args.to != "dot":
        raise TreeUsageError(f"--highlight applies to --to dot only, not {args.to}")
    if args.max_depth is not None and args.to in ("python", "c"):
        raise TreeUsageError(
            f"--max-depth applies to --to text and dot; a {args.to} export is always complete"
        )
    _check_decimals(args.decimals)
    _check_output(args.output)
    tree = _load(args.file)
    if args.to == "text":
        text = export_text(tree, max_depth=args.max_depth, decimals=args.decimals)
    elif args.to == "dot":
        text = export_graphviz(
            tree,
            max_depth=args.max_depth,
            decimals=args.decimals,
            highlight=args.highlight,
            graph_name=args.name or "tree",
        )
    elif args.to == "python":
        text = export_python(tree, name=args.name or "policy")
    else:
        text = export_c(tree, name=args.name or "policy")
    _emit(text, args.output)
    return 0


def _cmd_validate(args: argparse.Namespace) -> int:
    tree = _load(args.file)
    validate = getattr(tree, "validate", None)
    if callable(validate):
        validate()
    f = _facts(tree)
    detached = f["nodes"] - f["reachable"]
    print(
        f"OK {args.file}: {f['nodes']} nodes"
        + (f" ({detached} detached)" if detached else "")
        + f", {f['leaves']} leaves, depth {f['depth']}, {f['features']} features "
        f"({len(f['used'])} used), {len(tree.action_names)} actions"
    )
    return 0


# ---------------------------------------------------------------------------- parser
def register(subparsers: argparse._SubParsersAction) -> None:  # type: ignore[type-arg]
    """Add ``msviper tree`` and its sub-commands ``show``, ``export`` and ``validate``."""
    tree = subparsers.add_parser(
        "tree",
        help="show, validate and export saved decision trees",
        description="Look at, check and export decision-tree files (the JSON that "
        "DecisionTree.save writes).",
    )
    commands = tree.add_subparsers(dest="tree_command", metavar="SUBCOMMAND")

    def _cmd_tree(args: argparse.Namespace) -> int:
        tree.print_help()
        return 2

    tree.set_defaults(func=_cmd_tree)

    show = commands.add_parser(
        "show", help="print the tree as text or a summary", description="Print a tree file."
    )
    show.add_argument("file", metavar="FILE", help="tree file (JSON)")
    show.add_argument(
        "--format",
        choices=("text", "summary"),
        default="text",
        help="text: the indented tree (default); summary: counts and names",
    )
    show.add_argument(
        "--max-depth",
        type=_non_negative,
        default=None,
        metavar="N",
        help="expand only the first N levels of splits",
    )
    show.add_argument(
        "--decimals", type=_non_negative, default=2, metavar="D", help="threshold decimals"
    )
    show.add_argument("--samples", action="store_true", help="show sample counts at leaves")
    show.set_defaults(func=_cmd_show)

    export = commands.add_parser(
        "export",
        help="write the tree as text, Graphviz DOT, Python or C",
        description="Export a tree file. Python and C exports are standalone functions that "
        "return exactly what the tree predicts.",
    )
    export.add_argument("file", metavar="FILE", help="tree file (JSON)")
    export.add_argument("--to", choices=_FORMATS, required=True, help="output format")
    export.add_argument(
        "--name",
        default=None,
        help="function name for python/c (default: policy), graph name for dot",
    )
    export.add_argument(
        "-o", "--output", default=None, metavar="OUT", help="write to OUT instead of stdout"
    )
    export.add_argument(
        "--max-depth",
        type=_non_negative,
        default=None,
        metavar="N",
        help="text/dot: expand only the first N levels of splits",
    )
    export.add_argument(
        "--decimals", type=_non_negative, default=2, metavar="D", help="text/dot: decimals"
    )
    export.add_argument(
        "--highlight",
        type=_node_ids,
        default=None,
        metavar="IDS",
        help="dot: comma-separated node ids to draw with a red border",
    )
    export.set_defaults(func=_cmd_export)

    validate = commands.add_parser(
        "validate",
        help="check a tree file and print its size",
        description="Load and check a tree file; print OK with its counts, or the error.",
    )
    validate.add_argument("file", metavar="FILE", help="tree file (JSON)")
    validate.set_defaults(func=_cmd_validate)
