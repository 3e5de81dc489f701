"""What Table II is made of: the paper's figures, the rows, the metrics kept, the seed ranges.

Part of :mod:`msviper_gym.experiments.table2` (which re-exports every name here).
"""

from __future__ import annotations

from collections.abc import Sequence
from dataclasses import dataclass
from typing import Any

from msviper_gym.errors import MsviperError

PAPER_TABLE2: dict[str, dict[str, float]] = {
    "freezing": {"n_s": 5000, "N1": 319, "N2": 319, "N+": 12, "M1": 1.00, "M2": 0.05,
                 "e_O": 0.079, "e_R": 25.25},
    "oscillation": {"n_s": 30000, "N1": 1429, "N2": 1429, "N+": 11, "M1": 0.96, "M2": 0.06,
                    "e_O": 0.085, "e_R": 121.7},
}

#: First detection seed (distillation seed ``s`` adds ``SEED_STRIDE * s``).
DETECTION_SEED_BASE = 2**30 + 2**26
#: First held-out seed (distillation seed ``s`` adds ``SEED_STRIDE * s``).
HELDOUT_SEED_BASE = 2**30 + 2**28
SEED_STRIDE = 10_000
_SEED_CEILING = 2**31  # the distiller's selection seeds start here

#: Metrics kept from every evaluation.
METRICS = ("n_episodes", "success_rate", "collision_rate", "freezing_rate", "timeout_rate",
           "oscillation_rate", "oscillating_episode_rate", "mean_abs_delta_omega",
           "reward_per_timestep", "mean_length")
#: Steps at the end of a frozen episode that :func:`freeze_anatomy` looks at.
TAIL_STEPS = 100


class Table2Error(MsviperError, ValueError):
    """Settings the experiment cannot run with."""


@dataclass(frozen=True)
class RowSpec:
    """One row of the table: a behaviour, where it is fixed, and how its tree is distilled.

    ``extra_scenarios`` are appended to the curriculum to form E; ``sample_size`` is ``n_s``.
    """

    name: str
    behaviour: str
    scenario: str
    extra_scenarios: tuple[str, ...]
    sample_size: int
    paper: str

    def scenarios(self, curriculum: Sequence[str]) -> list[str]:
        """E: the curriculum, then the extra stages."""
        return [*curriculum, *self.extra_scenarios]


#: The rows, by name.
ROWS: dict[str, RowSpec] = {
    "freezing": RowSpec("freezing", "freezing", "blockade", (), 5000, "freezing"),
    "freezing+stress": RowSpec("freezing+stress", "freezing", "blockade", ("blockade",), 5000,
                               "freezing"),
    "oscillation": RowSpec("oscillation", "oscillation", "doorway", (), 30000, "oscillation"),
}


# ---------------------------------------------------------------------------- seeds
def detection_seeds(seed: int, n: int) -> range:
    """The ``n`` detection seeds of distillation seed ``seed``."""
    start = DETECTION_SEED_BASE + SEED_STRIDE * int(seed)
    return range(start, start + int(n))


def heldout_seeds(seed: int, n: int) -> range:
    """The ``n`` held-out seeds of distillation seed ``seed``."""
    start = HELDOUT_SEED_BASE + SEED_STRIDE * int(seed)
    return range(start, start + int(n))


def _distiller_seeds(distiller: Any) -> set[int]:
    """Every episode seed a fitted distiller trained or selected on (from ``history_``)."""
    used: set[int] = set()
    m = int(distiller.n_trajectories)
    for row in distiller.history_:
        used.update(range(int(row["rollout_seed"]), int(row["rollout_seed"]) + m))
        used.update(int(tr["seed"]) for tr in row.get("eval_trials", []))
    return used
