"""``msviper detect``, ``msviper fix`` and ``msviper plugins``: tree modification from the shell.

.. code-block:: text

    msviper detect freezing tree.json [--env MSViper/Indoor-v0 --scenario blockade]
    msviper fix oscillation tree.json --env MSViper/Indoor-v0 --scenario doorway \\
        --episodes 20 --seed 0 --out fixed.json
    msviper plugins list

``detect`` lists the flagged nodes with their evidence. ``fix`` writes the edited tree to
``--out`` and a report beside it (``<out stem>.report.json`` and ``.report.md``): the nodes
found and changed, N1, N2, N+, the target metric and success/collision before and after on
held-out seeds (by default the seeds right after the detection seeds), e_O and e_R. A
modifier whose result is not a valid tree (or uses actions the env lacks) is refused and
nothing is written. Plugin options are given as ``--option KEY=VALUE`` (VALUE read as JSON
when it parses, a comma-separated list of such values, else text), e.g. ``--option m_a=2
--option rule=forced --option stop_actions=1,3,5,7,8``; the options not given take the defaults
the plugins declare, and the report's ``options`` records every value used. Options whose values
are actions (``stop_actions``, ``right_action``, ``left_action``, ``allowed_actions``, and those a
plugin names in ``action_options``) take action ids or the env's action names
(``--option stop_actions=stop,spin+left``) and are checked against the env's actions (without
``--env``, the expanded table) before any episode runs: an id out of range or an unknown name is
refused in one line that names the valid ids and names and the nearest one. The vibration
modifier's ``mapping`` (``--option 'mapping={"3": 14}'``) is checked against them too.
"""

from __future__ import annotations

import argparse
import json
import os
from pathlib import Path
from typing import Any

from msviper_gym.cli._types import positive_int
from msviper_gym.errors import MsviperError
from msviper_gym.tree import DecisionTree

__all__ = ["FixFileError", "register", "report_paths"]


class FixFileError(MsviperError, OSError):
    """A tree file that cannot be read, or a report that cannot be written."""


def _load(path: str) -> DecisionTree:
    p = Path(path)
    if not p.exists():
        raise FixFileError(f"no such tree file: {path}")
    if p.is_dir():
        raise FixFileError(f"{path} is a folder, not a tree file")
    try:
        return DecisionTree.load(p)
    except MsviperError:
        raise
    except OSError as exc:
        raise FixFileError(f"cannot read {path}: {exc.strerror or exc}") from exc


def _option(text: str) -> tuple[str, Any]:
    key, sep, value = text.partition("=")
    if not sep or not key.strip():
        raise argparse.ArgumentTypeError(f"expected KEY=VALUE, got {text!r}")
    return key.strip(), _value(value)


def _value(text: str) -> Any:
    """A JSON value (``2``, ``true``, ``[1, 3]``), a comma-separated list of them (``1,3,5``),
    or else the text itself."""
    try:
        return json.loads(text)
    except json.JSONDecodeError:
        pass
    if "," in text:
        return [_value(part.strip()) for part in text.split(",") if part.strip()]
    return text


def _options(args: argparse.Namespace) -> dict[str, Any]:
    """The plugin options: every ``--option``, and ``--spec`` as the option ``spec``."""
    options = dict(args.option)
    if getattr(args, "spec", None) is not None:
        options["spec"] = args.spec
    return options


def _env(env_id: str | None) -> Any:
    if env_id is None:
        return None
    from msviper_gym.rollouts import env_factory

    # an env id (an unknown one fails here, with the nearest registered one) or a scenario-set
    # file (*.toml, its stages' spaces checked)
    return env_factory(env_id)


def report_paths(out: str | os.PathLike[str]) -> tuple[Path, Path]:
    """Where ``msviper fix --out OUT`` writes its report: ``<stem>.report.json`` / ``.md``."""
    p = Path(out)
    stem = p.name[: -len(p.suffix)] if p.suffix else p.name
    return p.with_name(f"{stem}.report.json"), p.with_name(f"{stem}.report.md")


def _write_text(path: Path, text: str) -> None:
    tmp = path.with_name(f".{path.name}.tmp")
    try:
        tmp.write_text(text, encoding="utf-8")
        os.replace(tmp, path)
    except OSError as exc:
        tmp.unlink(missing_ok=True)
        raise FixFileError(f"cannot write {path}: {exc.strerror or exc}") from exc


def _short_json(value: Any, limit: int = 160) -> str:
    text = json.dumps(value, separators=(", ", "="))
    text = text.strip("{}").replace('"', "")
    return text if len(text) <= limit else text[: limit - 3] + "..."


# ---------------------------------------------------------------------------- commands
def _cmd_detect(args: argparse.Namespace) -> int:
    from msviper_gym.fixes import detect_tree

    tree = _load(args.tree)
    findings = detect_tree(
        tree, args.name, make_env=_env(args.env), scenario=args.scenario,
        n_episodes=args.episodes, seed=args.seed, options=_options(args),
    )
    if args.json:
        print(json.dumps(findings.to_dict(), indent=2))
        return 0
    print(
        f"detector {findings.detector}: {len(findings)} of {tree.n_nodes} nodes flagged "
        f"in {args.tree}"
    )
    for f in findings.items:
        print(f"  node {f.node:>6}  {f.reason}")
        if f.evidence:
            print(f"               {_short_json(f.to_dict()['evidence'])}")
    summary = findings.to_dict()["summary"]
    if summary:
        print(f"summary: {_short_json(summary, 400)}")
    return 0


def _cmd_fix(args: argparse.Namespace) -> int:
    from msviper_gym.fixes import fix_tree

    if args.env is None and args.spec is None:  # only a fix against a spec needs no env
        args.fix_parser.error("the following arguments are required: --env")
    json_path, md_path = report_paths(args.out)
    out_dir = Path(args.out).resolve().parent
    if not out_dir.is_dir():  # checked before the detection and the evaluations run
        raise FixFileError(f"cannot write {args.out}: folder {out_dir} does not exist")
    if Path(args.out).is_dir():
        raise FixFileError(f"cannot write {args.out}: it is a folder")
    for target in (Path(args.out), json_path, md_path):
        if not os.access(out_dir, os.W_OK | os.X_OK) or (
            target.exists() and not os.access(target, os.W_OK)
        ):
            raise FixFileError(f"cannot write {target}: Permission denied")
    tree = _load(args.tree)
    report = fix_tree(
        tree, args.name, args.modifier, make_env=_env(args.env), scenario=args.scenario,
        n_episodes=args.episodes, seed=args.seed, eval_episodes=args.eval_episodes,
        eval_seed=args.eval_seed, options=_options(args),
    )
    data = report.to_dict()
    data["sources"] = {"tree": str(args.tree), "out": str(args.out)}
    report.tree.save(args.out)
    _write_text(json_path, json.dumps(data, indent=2) + "\n")
    _write_text(md_path, report.to_markdown())

    def fmt(v: Any) -> str:
        return "–" if v is None else f"{v:.4g}" if isinstance(v, float) else str(v)

    print(
        f"{report.detector} → {report.modifier}: {len(report.findings)} nodes found, "
        f"N1={data['N1']} N2={data['N2']} N+={data['N+']}"
    )
    if report.target_metric is not None:
        print(f"{report.target_metric}: {fmt(data['M1'])} → {fmt(data['M2'])}")
    if report.before is not None and report.after is not None:
        for key in ("success_rate", "collision_rate"):
            print(f"{key}: {fmt(report.before.get(key))} → {fmt(report.after.get(key))}")
    print(f"e_O={fmt(report.e_o)} e_R={fmt(report.e_r)}"
          + (f" ({report.efficiency_note})" if report.efficiency_note else ""))
    print(f"wrote {args.out}, {json_path}, {md_path}")
    return 0


def _cmd_plugins_list(args: argparse.Namespace) -> int:
    from msviper_gym.fixes.discovery import plugin_registry

    infos = plugin_registry().infos()
    if args.json:
        print(json.dumps([i.to_dict() for i in infos], indent=2))
        return 0
    rows = [("NAME", "KIND", "DISTRIBUTION", "VERSION", "STATUS")]
    rows += [
        (i.name, i.kind, i.distribution or "?", i.version or "?", i.status_text)
        for i in sorted(infos, key=lambda i: (i.kind, i.name))
    ]
    widths = [max(len(r[k]) for r in rows) for k in range(4)]
    for r in rows:
        print("  ".join(c.ljust(w) for c, w in zip(r[:4], widths, strict=True)) + "  " + r[4])
    return 0


# ---------------------------------------------------------------------------- parsers
def _common(p: argparse.ArgumentParser, *, env_required: bool) -> None:
    p.add_argument("name", metavar="NAME", help="detector name (see `msviper plugins list`)")
    p.add_argument("tree", metavar="TREE", help="tree file (JSON)")
    p.add_argument(
        "--env", metavar="ID", required=env_required,
        help="Gymnasium env id or scenario-set file (.toml) to run the tree in (e.g. MSViper/Indoor-v0)",
    )
    p.add_argument("--scenario", metavar="S", default=None, help="scenario of the env")
    p.add_argument(
        "--episodes", metavar="K", type=positive_int, default=10,
        help="episodes for detection (default 10)",
    )
    p.add_argument(
        "--seed", metavar="S", type=int, default=0,
        help="first detection seed; episode k is reset with S + k (default 0)",
    )
    p.add_argument(
        "--option", metavar="KEY=VALUE", type=_option, action="append", default=[],
        help="plugin option (repeatable); VALUE is JSON, a comma-separated list, or text; "
        "action options take the env's action ids or names (stop_actions=stop,3)",
    )
    p.add_argument(
        "--spec", metavar="FILE", default=None,
        help="property file for verified-repair (msviper verify); the same as --option spec=FILE",
    )


def register(subparsers: argparse._SubParsersAction) -> None:  # type: ignore[type-arg]
    """Add the ``detect``, ``fix`` and ``plugins`` commands."""
    detect = subparsers.add_parser(
        "detect", help="list the nodes a detector flags",
        description="Run a detector on a tree and list the flagged nodes with their evidence.",
    )
    _common(detect, env_required=False)
    detect.add_argument("--json", action="store_true", help="print the findings as JSON")
    detect.set_defaults(func=_cmd_detect)

    fix = subparsers.add_parser(
        "fix", help="detect, edit the tree, and report before/after",
        description=(
            "Detect with NAME, modify with the modifier of the same name (or --modifier), "
            "evaluate before and after on held-out seeds, write the tree and a report."
        ),
    )
    _common(fix, env_required=False)  # required unless --spec: checked in _cmd_fix
    fix.add_argument("--out", metavar="NEW", required=True, help="where to write the new tree")
    fix.add_argument("--modifier", metavar="NAME", default=None, help="modifier (default: NAME)")
    fix.add_argument(
        "--eval-episodes", metavar="K", type=positive_int, default=None,
        help="evaluation episodes before and after (default: --episodes)",
    )
    fix.add_argument(
        "--eval-seed", metavar="S", type=int, default=None,
        help="first evaluation seed (default: right after the detection seeds)",
    )
    fix.set_defaults(func=_cmd_fix, fix_parser=fix)

    plugins = subparsers.add_parser(
        "plugins", help="list detector and modifier plugins",
        description="Plugins found in the entry-point groups msviper_gym.detectors/modifiers.",
    )
    sub = plugins.add_subparsers(dest="plugins_command", metavar="COMMAND")
    listing = sub.add_parser("list", help="name, kind, distribution, version, status")
    listing.add_argument("--json", action="store_true", help="print JSON")
    listing.set_defaults(func=_cmd_plugins_list)

    def _plugins_help(args: argparse.Namespace) -> int:
        plugins.print_help()
        return 2

    plugins.set_defaults(func=_plugins_help)
