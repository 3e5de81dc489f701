"""Table II's settings (:class:`Table2Config`) and what a run measured (:class:`Table2Result`)."""

from __future__ import annotations

from dataclasses import dataclass, field
from pathlib import Path
from typing import Any, ClassVar

from msviper_gym.experiments.spec import (
    RunSpec,
    RunSpecError,
    int_list,
    name_list,
    positive_int,
    setting,
)
from msviper_gym.experiments.table2.rows import ROWS, RowSpec

__all__ = ["Table2Config", "Table2Error", "Table2Result"]


class Table2Error(RunSpecError):
    """Settings the experiment cannot run with."""


def _fraction(text: str) -> float:
    import argparse

    try:
        return float(text)
    except ValueError:
        raise argparse.ArgumentTypeError(f"expected a number in [0, 1], got {text!r}") from None


@dataclass(frozen=True)
class Table2Config(RunSpec):
    """Every setting of a Table II run (written to the report): the
    :class:`~msviper_gym.experiments.spec.RunSpec` fields (env, expert, curriculum, seeds, N, M,
    n_cv of the ``msviper`` preset, held-out episodes of the fix scenario, report folder) and

    Parameters
    ----------
    budget:
        Expert-labelled trajectories of each distillation (the ``msviper`` preset's shared
        budget, default 400: N = budget / (M x |E|) iterations per stage).
    n_iter:
        N iterations per stage; given, it replaces the budget (default ``None``: N from the
        budget).
    sample_size:
        n_s of every row; ``None`` (the default): each row's own, the paper's (5,000 freezing,
        30,000 oscillation).
    overwrite:
        Allow a non-empty ``out`` (the files this experiment writes are replaced).
    rows:
        Names of :data:`~msviper_gym.experiments.table2.rows.ROWS` to run.
    stress:
        The env's stress stages (measured beside the curriculum).
    n_detection_episodes:
        Detection episodes per scenario (option choice; the oscillation detector runs on the
        first ``n_e`` of them).
    oscillation_detection_episodes:
        The ``n_e`` values of Algorithm 4 tried.
    n_side_episodes, n_expert_episodes:
        Held-out episodes per scenario for the per-scenario rates of trees and of the expert.
    max_success_drop:
        Success a fix may lose on the detection seeds (fraction) and still be chosen.
    """

    error: ClassVar[type[RunSpecError]] = Table2Error

    n_iter: int | None = setting(  # type: ignore[assignment]
        None, "iterations per stage N, replacing the budget (default: budget / (M x |E|))",
        check="positive_int_or_none", parse=positive_int, metavar="N")
    budget: int | None = setting(
        400, "expert-labelled trajectories per distillation, the msviper preset's shared "
        "budget (default 400)", check="positive_int_or_none", parse=positive_int, metavar="B")
    sample_size: int | None = setting(
        None, "samples per tree n_s of every row (default: each row's, the paper's: 5000 "
        "freezing, 30000 oscillation)", check="positive_int_or_none", parse=positive_int,
        metavar="NS")
    n_test_episodes: int = setting(
        200, "held-out episodes of the fix scenario, before and after (default 200)",
        check="positive_int", parse=positive_int, flag="--test-episodes", metavar="T")
    overwrite: bool = setting(False, "replace a report in --out", check="bool")
    rows: tuple[str, ...] = setting(
        ("freezing", "freezing+stress", "oscillation"),
        f"rows to run, some of {','.join(ROWS)} (default all)", check="some_of",
        choices=tuple(ROWS), parse=name_list, metavar="R,R,..")
    stress: tuple[str, ...] = setting(
        ("blockade", "doorway"), "the env's stress stages (default blockade,doorway)",
        check="names", parse=name_list, metavar="A,B,..")
    n_detection_episodes: int = setting(
        100, "detection episodes per scenario, for the option choice (default 100)",
        check="positive_int", parse=positive_int, flag="--detection-episodes", metavar="D")
    oscillation_detection_episodes: tuple[int, ...] = setting(
        (50, 100), "n_e values tried by the oscillation detector (default 50,100)",
        check="positive_ints", parse=int_list, flag="--oscillation-ne", metavar="N,N,..")
    n_side_episodes: int = setting(
        100, "held-out episodes per scenario for the trees' per-scenario rates (default 100)",
        check="positive_int", parse=positive_int, flag="--side-episodes", metavar="T")
    n_expert_episodes: int = setting(
        50, "held-out episodes per scenario for the expert's rates (default 50)",
        check="positive_int", parse=positive_int, flag="--expert-episodes", metavar="T")
    max_success_drop: float = setting(
        0.02, "success a fix may lose on the detection seeds and still be chosen (default "
        "0.02)", check="fraction", parse=_fraction, metavar="F")

    def n_s(self, row: RowSpec) -> int:
        """n_s of ``row``: :attr:`sample_size` when given, else the row's own."""
        return self.sample_size or row.sample_size

    def check(self) -> None:
        """The n_e values within the detection episodes, and every seed's detection and
        held-out seeds inside their ranges."""
        from msviper_gym.seeds import SeedRangeError, detection_seeds, heldout_seeds

        if self.budget is None and self.n_iter is None:
            raise Table2Error(
                "give budget or n_iter (both are None): a budget sets N as budget / (M x |E|)"
            )

        if any(n > self.n_detection_episodes for n in self.oscillation_detection_episodes):
            raise Table2Error(
                "oscillation_detection_episodes must be integers in 1.."
                f"{self.n_detection_episodes} (n_detection_episodes), got "
                f"{list(self.oscillation_detection_episodes)}"
            )
        largest = max(self.n_test_episodes, self.n_side_episodes, self.n_expert_episodes)
        try:
            detection_seeds(max(self.seeds), self.n_detection_episodes)
            heldout_seeds(max(self.seeds), largest)
        except SeedRangeError as exc:
            raise Table2Error(str(exc)) from None


@dataclass
class Table2Result:
    """What :func:`~msviper_gym.experiments.table2.run_table2` measured; the report is in
    ``out``."""

    config: Table2Config
    out: Path
    curriculum: list[str]
    #: per row, per seed: the fix (held-out before/after, sizes, efficiencies), the options
    #: chosen and every candidate tried, the per-scenario rates and the anatomy
    per_seed: dict[str, dict[int, dict[str, Any]]] = field(default_factory=dict)
    #: per row: mean/std/values over seeds of every table measure
    aggregate: dict[str, dict[str, Any]] = field(default_factory=dict)
    #: the expert on every scenario (held-out seeds of the first distillation seed)
    expert: dict[str, Any] = field(default_factory=dict)
    findings: list[str] = field(default_factory=list)
    wall_time: float = 0.0
    command: str = ""
