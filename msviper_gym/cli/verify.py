"""``msviper verify``: prove a tree's properties, or show where they fail.

.. code-block:: text

    msviper verify TREE --spec FILE [--json] [--witness-dir DIR] [--max-witnesses N]
                        [--actions standard|expanded]

Each property of the spec (:mod:`msviper_gym.verify.spec`) is decided exactly on the tree's
leaf boxes (linear constraints by HiGHS) and printed as ``holds`` (proved), ``violated`` (the
number of violating leaves, and for the first few the sub-box and a witness) or ``unknown``.
``--witness-dir`` draws the witnesses as occupancy-grid pictures beside their property
(``<property>-leaf<id>.png``) and writes ``witnesses.json``.

Exit status: 0 every property holds, 1 some property is violated or unknown, 2 bad input (a
missing tree or spec, a bad spec, a spec for another layout); the message is one line, and
``--debug`` shows the traceback.
"""

from __future__ import annotations

import argparse
import json
import math
import sys
from pathlib import Path
from typing import Any

import numpy as np

from msviper_gym.cli._types import non_negative_int
from msviper_gym.errors import MsviperError

__all__ = ["VerifyFileError", "register"]


class VerifyFileError(MsviperError, OSError):
    """A tree file that cannot be read, or a witness folder that cannot be written."""


def _load_tree(path: str) -> Any:
    from msviper_gym.tree import DecisionTree

    p = Path(path)
    if not p.exists():
        raise VerifyFileError(f"no such tree file: {path}")
    if p.is_dir():
        raise VerifyFileError(f"{path} is a folder, not a tree file")
    try:
        return DecisionTree.load(p)
    except OSError as exc:
        raise VerifyFileError(f"cannot read {path}: {exc.strerror or exc}") from exc


def _fmt_box(narrowed: dict[str, list[float]], first: set[str], limit: int = 6) -> str:
    """The sub-box, the features the region constrains first."""
    parts = []
    order = sorted(narrowed.items(), key=lambda kv: kv[0] not in first)
    for name, (lo, hi) in order[:limit]:
        if lo == hi:
            parts.append(f"{name}={lo:g}")
        else:
            a = "" if math.isinf(lo) else f"{lo:.4g} <= "
            b = "" if math.isinf(hi) else f" <= {hi:.4g}"
            parts.append(f"{a}{name}{b}")
    more = len(narrowed) - limit
    return ", ".join(parts) + (f", ... ({more} more)" if more > 0 else "")


def _run(args: argparse.Namespace) -> int:
    from msviper_gym.actions import action_table
    from msviper_gym.verify import compile_for_tree, load_spec, verify
    from msviper_gym.verify.pictures import draw_witness, witness_filename

    tree = _load_tree(args.tree)
    spec = load_spec(args.spec)
    compiled = compile_for_tree(tree, spec, actions=action_table(args.actions))
    n_w = args.max_witnesses
    result = verify(tree, compiled, max_witnesses=None)
    dom = compiled.domain
    pictures: list[dict[str, Any]] = []
    if args.witness_dir is not None:
        out = Path(args.witness_dir)
        try:
            out.mkdir(parents=True, exist_ok=True)
        except OSError as exc:
            raise VerifyFileError(
                f"cannot create witness folder {out}: {exc.strerror or exc}"
            ) from exc
        for r in result:
            for v in r.violations[:n_w]:
                path = draw_witness(v, compiled, out / witness_filename(v))
                pictures.append({**v.to_dict(dom), "picture": path.name})
        (out / "witnesses.json").write_text(json.dumps(pictures, indent=2) + "\n",
                                            encoding="utf-8")
    if args.json:
        data = result.to_dict(max_violations=n_w)
        data["tree"] = str(args.tree)
        data["spec"] = str(args.spec)
        print(json.dumps(data, indent=2))
    else:
        c = result.counts()
        print(
            f"{args.tree}: {len(result.results)} properties on {len(result.boxes)} leaves — "
            f"{c['holds']} hold, {c['violated']} violated, {c['unknown']} unknown"
        )
        names = compiled.layout.names
        for r in result:
            cp = compiled.get(r.name)
            first = {names[i] for i in cp.features.tolist()}
            first |= {names[i] for i in np.flatnonzero(np.any(cp.A != 0, axis=0))}
            extra = ""
            if r.status == "violated":
                extra = f": {len(r.violating)} of {r.meeting} leaves meeting the region break it"
            elif r.status == "holds":
                extra = f" (proved over the {r.meeting} leaves meeting the region)"
            else:
                extra = f": {len(r.undecided)} leaves undecided"
            print(f"  {r.status.upper():8} {r.name} [{r.backend}]{extra}")
            for v in r.violations[:n_w]:
                print(f"           leaf {v.leaf} ({v.action_name}) where "
                      f"{_fmt_box(v.narrowed(dom), first)}")
        if pictures:
            print(f"wrote {len(pictures)} witness pictures to {args.witness_dir}")
    return 0 if result.all_hold else 1


def _cmd_verify(args: argparse.Namespace) -> int:
    try:
        return _run(args)
    except MsviperError as exc:  # bad input: one line, exit 2
        if getattr(args, "debug", False):
            raise
        message = str(exc).strip().splitlines()[0] if str(exc).strip() else type(exc).__name__
        print(f"msviper: error: {message}", file=sys.stderr)
        return 2


def register(subparsers: argparse._SubParsersAction) -> None:  # type: ignore[type-arg]
    """Add the ``verify`` command."""
    p = subparsers.add_parser(
        "verify", help="prove properties of a tree over regions of states",
        description=(
            "Decide every property of a spec exactly on the tree's leaf boxes: holds (a proof), "
            "violated (with witnesses) or unknown. Exit 0 all hold, 1 some fail, 2 bad input."
        ),
    )
    p.add_argument("tree", metavar="TREE", help="tree file (JSON, with its feature layout)")
    p.add_argument("--spec", metavar="FILE", required=True,
                   help="property file (TOML), e.g. specs/indoor-safety.toml")
    p.add_argument("--json", action="store_true", help="print the result as JSON")
    p.add_argument("--witness-dir", metavar="DIR", default=None,
                   help="draw witnesses as occupancy-grid pictures into DIR")
    p.add_argument("--max-witnesses", metavar="N", type=non_negative_int, default=3,
                   help="witnesses shown (and drawn) per property (default 3)")
    p.add_argument("--actions", metavar="TABLE", default="expanded",
                   choices=("standard", "expanded"),
                   help="action table of the tree's ids (default expanded; ids 0-5 agree)")
    p.set_defaults(func=_cmd_verify)
