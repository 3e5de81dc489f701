"""``msviper demo`` and ``msviper experiment``: the whole pipeline, and the paper's experiments.

::

    msviper demo [--expert ZIP] [--out DIR] [--seed S] [--quick] [--quiet]
    msviper experiment table1 [--expert ZIP] [--out DIR] [--seeds 0,1,2] [--n-iter N]
                       [--trajectories M] [--sample-size NS] [--eval-episodes K]
                       [--test-episodes T] [--with-viper] [--viper-iter V] [--scenarios a,b,c]
                       [--length L] [--max-steps S] [--quiet]

``demo`` distils the expert (default: the shipped Indoor expert) with SSVIPER and MSVIPER, tests
the expert and both trees on held-out seeds and writes a report directory (default
``reports/demo-<timestamp>``); see :mod:`msviper_gym.demo`. ``experiment table1`` runs Table I
over several seeds with the paper's settings unless told otherwise; see
:mod:`msviper_gym.experiments.table1`. Both print where the report is when they finish.
"""

from __future__ import annotations

import argparse
import shlex
from collections.abc import Callable
from dataclasses import dataclass
from typing import Any

from msviper_gym.cli._types import non_negative_int, positive_int
from msviper_gym.errors import MsviperError

__all__ = ["CliDemoError", "register"]


class CliDemoError(MsviperError, ValueError):
    """Bad command-line input for ``demo`` or ``experiment``."""


def _seed_list(text: str) -> tuple[int, ...]:
    parts = [p.strip() for p in text.split(",") if p.strip()]
    if not parts:
        raise argparse.ArgumentTypeError(f"expected seeds separated by commas, got {text!r}")
    return tuple(non_negative_int(p) for p in parts)


def _names(text: str) -> tuple[str, ...]:
    names = tuple(p.strip() for p in text.split(",") if p.strip())
    if not names:
        raise argparse.ArgumentTypeError(f"expected names separated by commas, got {text!r}")
    return names


@dataclass(frozen=True)
class _Option:
    """One command-line option; the same table builds the parser and the report's command."""

    flag: str
    dest: str
    help: str
    type: Callable[[str], Any] | None = None
    default: Any = None
    metavar: str | None = None
    switch: bool = False  # a store_true flag

    def add_to(self, parser: argparse.ArgumentParser) -> None:
        if self.switch:
            parser.add_argument(self.flag, dest=self.dest, action="store_true", help=self.help)
        else:
            parser.add_argument(
                self.flag,
                dest=self.dest,
                type=self.type,
                default=self.default,
                metavar=self.metavar,
                help=self.help,
            )

    def render(self, value: Any) -> list[str]:
        if self.switch:
            return [self.flag] if value else []
        if value is None:
            return []
        if isinstance(value, tuple | list):
            value = ",".join(str(v) for v in value)
        return [self.flag, str(value)]


def _common(what: str) -> list[_Option]:
    return [
        _Option(
            "--expert",
            "expert",
            "the expert's SB3 model .zip (default: the shipped Indoor expert)",
            metavar="ZIP",
        ),
        _Option(
            "--out",
            "out",
            f"report directory, new or empty (default: reports/{what}-<timestamp>)",
            metavar="DIR",
        ),
    ]


_QUIET = _Option(
    "--quiet", "quiet", "no progress display; print only the report's path", switch=True
)

DEMO_OPTIONS: list[_Option] = [
    *_common("demo"),
    _Option("--seed", "seed", "the one seed of the run (default 0)", non_negative_int, 0, "S"),
    _Option("--quick", "quick", "a tiny budget (seconds): checks the pipeline", switch=True),
    _QUIET,
]

TABLE1_OPTIONS: list[_Option] = [
    *_common("table1"),
    _Option(
        "--seeds", "seeds", "distillation seeds (default 0,1,2)", _seed_list, (0, 1, 2), "S,S,.."
    ),
    _Option("--n-iter", "n_iter", "iterations per stage N (default 10)", positive_int, 10, "N"),
    _Option(
        "--trajectories",
        "trajectories",
        "trajectories per iteration M (default 10)",
        positive_int,
        10,
        "M",
    ),
    _Option(
        "--sample-size",
        "sample_size",
        "samples per tree n_s (default 30000)",
        positive_int,
        30_000,
        "NS",
    ),
    _Option(
        "--eval-episodes",
        "eval_episodes",
        "selection trials per candidate n_cv (default 20)",
        positive_int,
        20,
        "K",
    ),
    _Option(
        "--test-episodes",
        "test_episodes",
        "held-out test episodes per policy and seed (default 50)",
        positive_int,
        50,
        "T",
    ),
    _Option("--with-viper", "with_viper", "also run VIPER", switch=True),
    _Option(
        "--viper-iter",
        "viper_iter",
        "VIPER iterations (default: N x stages, as many as MSVIPER; the reference is 80)",
        positive_int,
        None,
        "V",
    ),
    _Option(
        "--scenarios",
        "scenarios",
        "the curriculum (default: the env's own order)",
        _names,
        None,
        "A,B,..",
    ),
    _Option(
        "--length",
        "length",
        "trajectory length l_t (default: the env's time limit)",
        positive_int,
        None,
        "L",
    ),
    _Option(
        "--max-steps",
        "max_steps",
        "step cap of selection and test episodes (default: the env's time limit)",
        positive_int,
        None,
        "S",
    ),
    _Option(
        "--max-depth",
        "max_depth",
        "CART depth cap of every tree (default: none, grown to purity as in Algorithm 1)",
        positive_int,
        None,
        "D",
    ),
    _QUIET,
]


def _command(words: list[str], options: list[_Option], args: argparse.Namespace) -> str:
    """The command line with every option explicit (defaults included), for the report."""
    parts = ["msviper", *words]
    for option in options:
        if option is not _QUIET:
            parts += option.render(getattr(args, option.dest))
    return shlex.join(parts)


# ---------------------------------------------------------------------------- running
def _run_demo(args: argparse.Namespace) -> int:
    from msviper_gym.demo import DemoConfig, run_demo

    settings: dict[str, Any] = {"expert": args.expert, "out": args.out, "seed": args.seed}
    config = DemoConfig.quick_budget(**settings) if args.quick else DemoConfig(**settings)
    run = run_demo(config, command=_command(["demo"], DEMO_OPTIONS, args), verbose=not args.quiet)
    if args.quiet:
        print(run.out / "README.md")
    return 0


def _run_table1(args: argparse.Namespace) -> int:
    from msviper_gym.experiments.table1 import Table1Config, run_table1

    if args.viper_iter is not None and not args.with_viper:
        raise CliDemoError("--viper-iter needs --with-viper")
    config = Table1Config(
        expert=args.expert,
        out=args.out,
        seeds=args.seeds,
        scenarios=args.scenarios,
        n_iter=args.n_iter,
        n_trajectories=args.trajectories,
        sample_size=args.sample_size,
        n_eval_episodes=args.eval_episodes,
        n_test_episodes=args.test_episodes,
        with_viper=args.with_viper,
        viper_iter=args.viper_iter,
        trajectory_length=args.length,
        max_steps=args.max_steps,
        max_depth=args.max_depth,
    )
    command = _command(["experiment", "table1"], TABLE1_OPTIONS, args)
    result = run_table1(config, command=command, verbose=not args.quiet)
    if args.quiet:
        print(result.out / "README.md")
    return 0


def _run_table2(args: argparse.Namespace) -> int:
    from msviper_gym.experiments.table2 import config_from_args, run_table2

    skip = {"func", "debug", "command", "experiment"}
    words = []
    for key, value in vars(args).items():
        if key in skip or value is None or value is False:
            continue
        flag = "--" + key.replace("_", "-")
        if value is True:
            words.append(flag)
        else:
            text = ",".join(map(str, value)) if isinstance(value, (list, tuple)) else str(value)
            words += [flag, text]
    command = shlex.join(["msviper", "experiment", "table2", *words])
    result = run_table2(config_from_args(args), command=command, verbose=not args.quiet)
    if args.quiet:
        print(result.out / "README.md")
    return 0


def register(subparsers: Any) -> None:
    """Add ``demo`` and ``experiment`` to the ``msviper`` parser, each once however often this
    is called (the CLI's command table lists both commands with this module)."""
    if "demo" not in subparsers.choices:
        demo = subparsers.add_parser(
            "demo",
            help="distil the shipped expert with SSVIPER and MSVIPER, test, write a report",
            description=(
                "The whole pipeline on one expert: SSVIPER and MSVIPER distillation at a modest "
                "budget (about five minutes on two cores), tests on held-out seeds, and a report "
                "directory with tables, plots, trajectory images and the trees."
            ),
        )
        for option in DEMO_OPTIONS:
            option.add_to(demo)
        demo.set_defaults(func=_run_demo)
    if "experiment" not in subparsers.choices:
        experiment = subparsers.add_parser(
            "experiment",
            help="reproduce a result of the paper (table1, table2)",
            description="Run one of the paper's experiments and write its report directory.",
        )
        inner = experiment.add_subparsers(dest="experiment", metavar="NAME", required=True)
        table1 = inner.add_parser(
            "table1",
            help="Table I: expert vs SSVIPER vs MSVIPER vs BC over several seeds",
            description=(
                "Table I over several seeds: reward/ts (test), nodes, depth and episode time as "
                "mean ± std beside the paper's numbers, and tree size against total samples. "
                "The defaults are the paper's settings (N=10, M=10, n_s=30,000, n_cv=20)."
            ),
        )
        for option in TABLE1_OPTIONS:
            option.add_to(table1)
        table1.set_defaults(func=_run_table1)
        from msviper_gym.experiments.table2 import build_parser as table2_parser

        table2 = inner.add_parser(
            "table2",
            parents=[table2_parser()],
            add_help=False,
            help="Table II: freezing and oscillation fixed in distilled trees, before/after",
            description=(
                "Table II on trees MSVIPER distils from the expert: freezing (blockade) and "
                "oscillation (doorway) before and after the fix on held-out seeds, with n_s, "
                "N1, N2, N+, e_O, e_R and success/collision."
            ),
        )
        table2.set_defaults(func=_run_table2)
