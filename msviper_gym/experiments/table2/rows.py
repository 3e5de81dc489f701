"""What Table II is made of: the paper's figures, the rows and the metrics kept.

Its seed ranges are :data:`msviper_gym.seeds.TABLE2_DETECTION` and
:data:`msviper_gym.seeds.TABLE2_HELDOUT`.
"""

from __future__ import annotations

from collections.abc import Sequence
from dataclasses import dataclass

__all__ = ["BEHAVIOUR_METRICS", "METRICS", "PAPER_TABLE2", "ROWS", "TAIL_STEPS", "RowSpec"]

PAPER_TABLE2: dict[str, dict[str, float]] = {
    "freezing": {"n_s": 5000, "N1": 319, "N2": 319, "N+": 12, "M1": 1.00, "M2": 0.05,
                 "e_O": 0.079, "e_R": 25.25},
    "oscillation": {"n_s": 30000, "N1": 1429, "N2": 1429, "N+": 11, "M1": 0.96, "M2": 0.06,
                    "e_O": 0.085, "e_R": 121.7},
}

#: Metrics kept from every evaluation.
METRICS = ("n_episodes", "success_rate", "collision_rate", "freezing_rate", "timeout_rate",
           "oscillation_rate", "oscillating_episode_rate", "mean_abs_delta_omega",
           "reward_per_timestep", "mean_length", "reversal_oscillation_rate",
           "reversal_oscillating_episode_rate", "stall_rate")
#: Per behaviour: the target metric (what the option choice lowers) and every measure of the
#: behaviour reported with its own M1, M2, cut, e_O and e_R.
BEHAVIOUR_METRICS: dict[str, tuple[str, ...]] = {
    "freezing": ("freezing_rate", "stall_rate"),
    "oscillation": ("reversal_oscillation_rate", "reversal_oscillating_episode_rate",
                    "oscillation_rate", "oscillating_episode_rate", "mean_abs_delta_omega"),
}
#: Steps at the end of a frozen episode that :func:`freeze_anatomy` looks at.
TAIL_STEPS = 100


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
