"""Table II of the paper: fixing freezing and oscillation by editing distilled trees.

::

    python -m msviper_gym.experiments.table2 --out reports/table2      # the committed report
    python -m msviper_gym.experiments.table2 --seeds 0 --rows oscillation --test-episodes 50

Every number comes from trees that MSVIPER distilled from the trained expert, never from a
hand-built tree. For every distillation seed ``s`` and every row of :data:`ROWS`, top to bottom
(:func:`run_table2`):

1. **distil** with the ``msviper`` preset and seed ``s`` (DAgger per stage, linear stage
   weights, its default capacity of 128 leaves): a budget of 400 expert-labelled trajectories
   (M per iteration, N = budget / (M x |E|) iterations on every stage of the scenario list E;
   ``n_iter`` replaces the budget), ``n_s`` samples per tree, the best of all candidates by
   ``n_cv`` trials on the final stage. E is the env's curriculum, plus, for the ``freezing+stress`` row, the
   stress stage ``blockade`` (MSVIPER's own multi-scenario idea applied to the stage in which
   freezing shows). ``n_s`` is the paper's for each row (5,000 freezing, 30,000 oscillation);
2. **choose the plugin options on detection seeds**: every candidate of the row's grid
   (:func:`freezing_grid`, :func:`oscillation_grid`: the detectors' and modifiers' documented
   options) is detected, applied to a copy of the tree, and measured on the detection episodes
   of the fix scenario and of the final curriculum stage. :func:`select_candidate` keeps the
   candidates that change at least one node and lose at most ``max_success_drop`` of success in
   either scenario, and among them takes the lowest target metric (ties: fewer N+, then grid
   order). When none keeps success, the lowest target metric is taken and the report says so;
3. **judge on held-out seeds**: :func:`msviper_gym.fixes.fix_tree` with the chosen options
   measures the tree before and after on held-out episodes of the fix scenario (seeds disjoint
   from the detection seeds and from every distillation episode, checked): the target metric
   M1 → M2, N1, N2, N+, e_O, e_R, success and collision;
4. **show where the behaviour arises**: the expert and every tree (before and after its fix) on
   held-out episodes of every curriculum and stress scenario, and what the frozen and
   oscillating episodes look like (:func:`freeze_anatomy`, :func:`oscillation_coverage`).

The target metrics (:data:`~msviper_gym.experiments.table2.rows.BEHAVIOUR_METRICS`, the first of
each): for freezing the paper's freezing rate (share of episodes that time out without success
or collision), reported beside the stall rate (no translation for 3 s); for oscillation the
share of timesteps turning back and forth (:func:`msviper_gym.metrics.reversal_mask`: two turn
reversals of at least ω_max within 10 steps), reported beside the share of episodes that do,
both forms of the paper's ``C_osc`` with the authors' 5-action sign rule (share of timesteps,
share of episodes) and the mean ``|Δω|`` (``C_osc``'s second form), each with its own M1, M2,
cut, e_O and e_R. The held-out episodes' rows are kept, so the report gives every M1, M2 and
cut pooled over seeds with a 95% paired bootstrap interval
(:mod:`~msviper_gym.experiments.table2.intervals`), and :func:`rewrite_report` rebuilds the
summaries and README from ``results.json`` alone.

Seeds: detection episodes of distillation seed ``s`` are reset with
``DETECTION_SEED_BASE + 10_000 s + k``, held-out ones with ``HELDOUT_SEED_BASE + 10_000 s + k``
(:data:`msviper_gym.seeds.TABLE2_DETECTION`, :data:`msviper_gym.seeds.TABLE2_HELDOUT`); both lie
between the distiller's training seeds (below 2**30 + M) and its selection seeds (from 2**31).
The expert is one policy for all seeds, so it is measured once, on the held-out seeds of the
first distillation seed.

The modules, by what they do: :mod:`~msviper_gym.experiments.table2.rows` (the paper's
figures, the rows, the metrics kept), :mod:`~msviper_gym.experiments.table2.config` (settings
and result), :mod:`~msviper_gym.experiments.table2.search` (option grids and the choice),
:mod:`~msviper_gym.experiments.table2.measure` (episodes, summaries, efficiency, anatomy),
:mod:`~msviper_gym.experiments.table2.findings` (statistics and statements),
:mod:`~msviper_gym.experiments.table2.intervals` (95% intervals),
:mod:`~msviper_gym.experiments.table2.readme` (the report) and
:mod:`~msviper_gym.experiments.table2.run` (the pipeline and its command line).
"""


from __future__ import annotations

from msviper_gym.experiments.table2.config import Table2Config, Table2Error, Table2Result
from msviper_gym.experiments.table2.findings import findings, summarize_values
from msviper_gym.experiments.table2.intervals import paired_bootstrap, pooled_value, t_interval
from msviper_gym.experiments.table2.measure import freeze_anatomy, oscillation_coverage
from msviper_gym.experiments.table2.readme import load_result, rewrite_report
from msviper_gym.experiments.table2.rows import (
    BEHAVIOUR_METRICS,
    METRICS,
    PAPER_TABLE2,
    ROWS,
    TAIL_STEPS,
    RowSpec,
)
from msviper_gym.experiments.table2.run import build_parser, config_from_args, main, run_table2
from msviper_gym.experiments.table2.search import (
    freezing_grid,
    oscillation_grid,
    select_candidate,
)
from msviper_gym.seeds import (
    TABLE2_DETECTION,
    TABLE2_HELDOUT,
    TABLE2_STRIDE,
    detection_seeds,
    heldout_seeds,
)

#: First detection seed (distillation seed ``s`` adds ``SEED_STRIDE * s``).
DETECTION_SEED_BASE = TABLE2_DETECTION.start
#: First held-out seed (distillation seed ``s`` adds ``SEED_STRIDE * s``).
HELDOUT_SEED_BASE = TABLE2_HELDOUT.start
SEED_STRIDE = TABLE2_STRIDE

__all__ = [
    "BEHAVIOUR_METRICS",
    "DETECTION_SEED_BASE",
    "HELDOUT_SEED_BASE",
    "METRICS",
    "PAPER_TABLE2",
    "ROWS",
    "SEED_STRIDE",
    "TAIL_STEPS",
    "RowSpec",
    "Table2Config",
    "Table2Error",
    "Table2Result",
    "build_parser",
    "config_from_args",
    "detection_seeds",
    "findings",
    "freeze_anatomy",
    "freezing_grid",
    "heldout_seeds",
    "load_result",
    "main",
    "oscillation_coverage",
    "oscillation_grid",
    "paired_bootstrap",
    "pooled_value",
    "rewrite_report",
    "run_table2",
    "select_candidate",
    "summarize_values",
    "t_interval",
]
