"""Experiments that reproduce the paper's results, each writing a report directory.

========== ==========================================================================
name       what it runs
========== ==========================================================================
``table1`` Table I: expert vs SSVIPER vs MSVIPER vs BC (and optionally VIPER) on
           Indoor-v0 over several seeds: reward/ts (test), nodes, depth, episode time,
           and tree size against total samples (the paper's sample-size figure)
``table2`` Table II: freezing (``blockade``) and oscillation (``doorway``) of trees
           distilled from the expert, before and after the fix, on held-out seeds
========== ==========================================================================

Run one with ``msviper experiment NAME`` or from Python
(``msviper_gym.experiments.table1.run_table1``). The modules load on first use.
"""

from __future__ import annotations

__all__ = ["EXPERIMENTS"]

#: Experiment name -> module that implements it (``run_<name>`` and ``<Name>Config``).
EXPERIMENTS: dict[str, str] = {
    "table1": "msviper_gym.experiments.table1",
    "table2": "msviper_gym.experiments.table2",
}
