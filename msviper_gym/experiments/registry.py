"""The one registry of experiments: what ``msviper experiment NAME`` (and ``msviper demo``)
iterate.

Each :class:`Experiment` names the module that implements it, its config class (a
:class:`~msviper_gym.experiments.spec.RunSpec`, whose fields give the command-line options)
and its run function (``run(config, *, command, verbose)`` returning a result with ``out``, the
report folder). The modules load on first use, so listing the experiments imports none of them.
A new experiment is one more entry in :data:`EXPERIMENTS`.
"""

from __future__ import annotations

import argparse
import importlib
from collections.abc import Callable
from dataclasses import dataclass
from typing import Any

from msviper_gym.experiments.spec import RunSpec, add_arguments, command_line, from_arguments

__all__ = ["EXPERIMENTS", "Experiment", "get_experiment"]


@dataclass(frozen=True)
class Experiment:
    """One experiment: ``name``, where it lives, and its one-line and long descriptions."""

    name: str
    module: str
    config: str
    run: str
    help: str
    description: str

    def config_class(self) -> type[RunSpec]:
        """The experiment's config class (imports its module)."""
        return getattr(importlib.import_module(self.module), self.config)

    def runner(self) -> Callable[..., Any]:
        """The experiment's run function (imports its module)."""
        return getattr(importlib.import_module(self.module), self.run)

    def add_arguments(self, parser: argparse.ArgumentParser) -> None:
        """The experiment's options (one per config field) and ``--quiet``."""
        add_arguments(parser, self.config_class())
        parser.add_argument(
            "--quiet", action="store_true", help="no progress display; print only the report's path"
        )

    def config_from(self, args: argparse.Namespace) -> RunSpec:
        """The config the parsed ``args`` give (the config's defaults for the rest)."""
        return from_arguments(self.config_class(), args)

    def run_from(self, args: argparse.Namespace, words: list[str]) -> Any:
        """Validate the config of ``args``, run the experiment and return its result; the report
        records ``words`` (the command) and every option explicit."""
        config = self.config_from(args)
        config.validate()
        command = command_line(words, config)
        return self.runner()(config, command=command, verbose=not args.quiet)


#: Every experiment, by name.
EXPERIMENTS: dict[str, Experiment] = {
    e.name: e
    for e in (
        Experiment(
            "demo",
            "msviper_gym.experiments.demo",
            "DemoConfig",
            "run_demo",
            "distil the env's shipped expert with SSVIPER and MSVIPER, test, fix, write a report",
            "The whole pipeline on one expert: SSVIPER and MSVIPER distillation at the presets' "
            "defaults (400 expert-labelled trajectories each, 128 leaves; within five minutes on "
            "two cores; a smaller budget in Terrain-v0), tests on held-out "
            "seeds, the env's fix (freezing; vibration in Terrain-v0), and a report directory "
            "with tables, plots, a picture of the tree's top levels, trajectory images and the "
            "trees.",
        ),
        Experiment(
            "table1",
            "msviper_gym.experiments.table1",
            "Table1Config",
            "run_table1",
            "Table I: expert vs MSVIPER vs SSVIPER vs VIPER vs BC over several seeds",
            "Table I over several seeds: every method at one capacity and one budget of "
            "expert-labelled trajectories (our defaults: 128 leaves, 400 trajectories; the "
            "paper gives neither), reward/ts, success, nodes and depth with 95% intervals beside "
            "the paper's numbers, a capacity sweep (refit on each method's data) and tree size "
            "against samples of the final stage.",
        ),
        Experiment(
            "table2",
            "msviper_gym.experiments.table2",
            "Table2Config",
            "run_table2",
            "Table II: freezing and oscillation fixed in distilled trees, before/after",
            "Table II on trees MSVIPER distils from the expert: freezing (blockade) and "
            "oscillation (doorway) before and after the fix on held-out seeds, with n_s, "
            "N1, N2, N+, e_O, e_R and success/collision.",
        ),
        Experiment(
            "table3",
            "msviper_gym.experiments.table3",
            "Table3Config",
            "run_table3",
            "Table III: vibration and oscillation fixed in a Terrain tree, before/after",
            "Table III on trees MSVIPER distils from the Terrain expert (n_s = 10,000): both "
            "vibration fixes and the oscillation fix, options chosen on detection seeds, V_b "
            "and the oscillation measures before/after on held-out seeds with N1, N2, N+, e_O, "
            "e_R, success and time to goal, beside the paper's numbers.",
        ),
        Experiment(
            "highway",
            "msviper_gym.experiments.highway",
            "HighwayConfig",
            "run_highway",
            "highway-env: MSVIPER vs SSVIPER (each scenario alone) vs VIPER vs BC over four "
            "scenarios",
            "The multi-scenario claim in a second domain: the shipped highway expert (DQN over "
            "highway-fast, merge, roundabout and intersection of envs/highway.toml) distilled by "
            "MSVIPER over all four, by SSVIPER on each scenario alone, by VIPER and BC on the "
            "hardest, at one capacity and one budget; every tree tested on held-out episodes of "
            "every scenario (reward/ts, collision rate, mean speed, tree size), and which trees "
            "fail on which scenarios.",
        ),
    )
}


def get_experiment(name: str) -> Experiment:
    """The experiment called ``name``; an unknown name is a one-line error with the nearest
    valid one."""
    from msviper_gym.errors import unknown_name_message
    from msviper_gym.experiments.spec import RunSpecError

    if name not in EXPERIMENTS:
        raise RunSpecError(unknown_name_message("experiment", name, EXPERIMENTS))
    return EXPERIMENTS[name]
