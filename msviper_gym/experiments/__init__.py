"""The experiments: the demo and the paper's results, each writing a report directory.

========== ==========================================================================
name       what it runs
========== ==========================================================================
``demo``   the whole pipeline on one expert: SSVIPER and MSVIPER, tests on held-out
           seeds, the freezing fix, plots and trajectory images (``msviper demo``)
``table1`` Table I: expert vs SSVIPER vs MSVIPER vs BC (and optionally VIPER) on
           Indoor-v0 over several seeds: reward/ts (test), nodes, depth, episode time,
           and tree size against total samples (the paper's sample-size figure)
``table2`` Table II: freezing (``blockade``) and oscillation (``doorway``) of trees
           distilled from the expert, before and after the fix, on held-out seeds
========== ==========================================================================

Run one with ``msviper experiment NAME`` or from Python
(``msviper_gym.experiments.table1.run_table1``). Every experiment's config extends the one run
specification (:class:`~msviper_gym.experiments.spec.RunSpec`: env, expert, curriculum, seeds,
budgets, test episodes, report folder); :data:`EXPERIMENTS`
(:mod:`msviper_gym.experiments.registry`) lists them, and the command line is generated from
it. Shared pieces: :mod:`~msviper_gym.experiments.curriculum` (the stages E),
:mod:`~msviper_gym.experiments.expert` (the expert file), :mod:`msviper_gym.seeds` (every seed
range) and :mod:`msviper_gym.report` (tables, plots, files). The modules load on first use.
"""

from __future__ import annotations

from msviper_gym.experiments.registry import EXPERIMENTS, Experiment, get_experiment

__all__ = ["EXPERIMENTS", "Experiment", "get_experiment"]
