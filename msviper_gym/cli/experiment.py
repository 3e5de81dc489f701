"""``msviper demo`` and ``msviper experiment NAME``: the experiments of
:data:`msviper_gym.experiments.EXPERIMENTS`, with options generated from their config fields.

::

    msviper demo [--expert ZIP] [--out DIR] [--seed S] [--quick] [--quiet] [...]
    msviper experiment table1 [--seeds 0,1,2] [--n-iter N] [--trajectories M] [...]
    msviper experiment table2 [--seeds 0,1,2] [--rows freezing,oscillation] [...]
    msviper experiment NAME --help                  # every option of an experiment

``demo`` distils the expert (default: the shipped expert of ``--env``, Indoor's by default) with
SSVIPER and MSVIPER, tests
the expert and both trees on held-out seeds and writes a report directory (default
``reports/demo-<timestamp>``); see :mod:`msviper_gym.experiments.demo`. ``experiment NAME`` runs
one experiment of the registry (``experiment demo`` is ``demo``). Every report records the
command with every option explicit; each prints where the report is when it finishes.
"""

from __future__ import annotations

import argparse
from typing import Any

__all__ = ["register"]


def _runner(name: str, words: list[str]) -> Any:
    def run(args: argparse.Namespace) -> int:
        from msviper_gym.experiments import get_experiment

        result = get_experiment(name).run_from(args, words)
        if args.quiet:
            print(result.out / "README.md")
        return 0

    return run


def _add(subparsers: Any, name: str, words: list[str], **texts: str) -> None:
    from msviper_gym.experiments import get_experiment

    experiment = get_experiment(name)
    parser = subparsers.add_parser(
        words[-1], help=experiment.help, description=experiment.description, **texts
    )
    experiment.add_arguments(parser)
    parser.set_defaults(func=_runner(name, words))


def register(subparsers: Any) -> None:
    """Add ``demo`` and ``experiment`` to the ``msviper`` parser, each once however often this
    is called (the CLI's command table lists both commands with this module)."""
    from msviper_gym.experiments import EXPERIMENTS

    if "demo" not in subparsers.choices:
        _add(subparsers, "demo", ["msviper", "demo"])
    if "experiment" not in subparsers.choices:
        experiment = subparsers.add_parser(
            "experiment",
            help=f"reproduce a result of the paper ({', '.join(EXPERIMENTS)})",
            description="Run one of the experiments and write its report directory.",
        )
        inner = experiment.add_subparsers(dest="experiment", metavar="NAME", required=True)
        for name in EXPERIMENTS:
            _add(inner, name, ["msviper", "experiment", name])
