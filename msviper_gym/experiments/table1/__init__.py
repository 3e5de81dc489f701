"""Table I of the paper on our env: expert vs MSVIPER vs SSVIPER vs VIPER vs BC (and the
BC-aggregated ablation), at one capacity, with a capacity sweep and tree size against samples.

::

    msviper experiment table1 --seeds 0,1,2 --out reports/table1/indoor-15
    msviper experiment table1 --env MSViper/FindFollow-v0 \\
        --expert experts/findfollow/expert.zip --out reports/table1/findfollow

The paper's numbers shown beside ours are its Table I row for the env (:func:`.paper_row`:
obstacle avoidance for ``MSViper/Indoor-v0``, find & follow for ``MSViper/FindFollow-v0``;
none for any other env).

Modules: :mod:`.config` (the settings), :mod:`.run` (the run), :mod:`.sweep` (the capacity
sweep's refit protocol), :mod:`.curves` (tree size against final-stage samples),
:mod:`.intervals` (95% intervals), :mod:`.findings` (the statements) and :mod:`.write` (the
report).
"""

from msviper_gym.experiments.table1.config import (
    CAPACITIES,
    LABELS,
    METHODS,
    PAPER_ROWS,
    PAPER_TABLE1,
    PAPER_TABLE1_FINDFOLLOW,
    PaperRow,
    Table1Config,
    Table1Error,
    paper_row,
)
from msviper_gym.experiments.table1.run import Table1Result, run_table1

__all__ = [
    "CAPACITIES",
    "LABELS",
    "METHODS",
    "PAPER_ROWS",
    "PAPER_TABLE1",
    "PAPER_TABLE1_FINDFOLLOW",
    "PaperRow",
    "Table1Config",
    "Table1Error",
    "Table1Result",
    "paper_row",
    "run_table1",
]
