"""The settings of a Table I run (:class:`Table1Config`), its methods and the paper's numbers."""

from __future__ import annotations

from dataclasses import dataclass
from typing import Any, ClassVar

from msviper_gym.experiments.spec import (
    EpisodeCaps,
    RunSpecError,
    int_list,
    name_list,
    positive_int,
    setting,
)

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
    "paper_row",
]

#: Table I of the paper, obstacle avoidance rows (runtime = the paper's "Runtime(s)" column).
PAPER_TABLE1: dict[str, dict[str, float | None]] = {
    "expert": {"reward_per_timestep": 0.29, "nodes": None, "depth": None, "episode_time": 7.81},
    "ssviper": {"reward_per_timestep": 0.23, "nodes": 2651, "depth": 25, "episode_time": 8.84},
    "msviper": {"reward_per_timestep": 0.30, "nodes": 411, "depth": 16, "episode_time": 7.59},
}

#: Table I of the paper, find & follow rows (the same columns).
PAPER_TABLE1_FINDFOLLOW: dict[str, dict[str, float | None]] = {
    "expert": {"reward_per_timestep": 0.464, "nodes": None, "depth": None,
               "episode_time": 90.3726},
    "ssviper": {"reward_per_timestep": 0.097, "nodes": 2073, "depth": 22, "episode_time": 51.00},
    "msviper": {"reward_per_timestep": 0.19, "nodes": 1681, "depth": 20, "episode_time": 34.02},
}


@dataclass(frozen=True)
class PaperRow:
    """The paper's Table I rows for one of our envs.

    Parameters
    ----------
    environment:
        The paper's name of its environment (its Table I's first column).
    rows:
        policy (``expert``, ``ssviper``, ``msviper``) -> ``reward_per_timestep``, ``nodes``,
        ``depth``, ``episode_time`` (the paper's "Runtime(s)").
    targets:
        Bars an issue set for MSVIPER on this env (``share`` of the expert's reward/ts,
        success within ``points`` of the expert's, at most ``max_nodes`` nodes), or ``None``.
    """

    environment: str
    rows: dict[str, dict[str, float | None]]
    targets: dict[str, float] | None = None

    def to_dict(self) -> dict[str, Any]:
        """The row as ``results.json`` keeps it."""
        return {"environment": self.environment, "rows": self.rows, "targets": self.targets}


#: The paper's Table I row of each env that has one (the key is the env id).
PAPER_ROWS: dict[str, PaperRow] = {
    "MSViper/Indoor-v0": PaperRow(
        "Obstacle Avoidance", PAPER_TABLE1,
        # issue 8: >= 95% of the expert's reward/ts, success within 5 points, <= 411 nodes
        targets={"share": 0.95, "points": 0.05, "max_nodes": 411}),
    "MSViper/FindFollow-v0": PaperRow("Find & Follow", PAPER_TABLE1_FINDFOLLOW),
}


def paper_row(env_id: str) -> PaperRow | None:
    """The paper's Table I row for ``env_id`` (:data:`PAPER_ROWS`), ``None`` for an env the
    paper has no row for (any other Gymnasium env)."""
    return PAPER_ROWS.get(env_id)

#: The measures of every test episode kept in ``results.json`` (beside them, the per-episode
#: info an env declares, e.g. FindFollow-v0's ``following_share``).
EPISODE_KEYS = ("seed", "length", "reward", "success", "collision", "timeout", "episode_time")

#: The distillation presets Table I can compare, in report order
#: (:mod:`msviper_gym.distill.presets`); ``bc-aggregated`` is the ablation (the old msviper).
METHODS = ("msviper", "ssviper", "viper", "bc", "bc-aggregated")
LABELS = {
    "expert": "Expert NN",
    "msviper": "MSVIPER",
    "ssviper": "SSVIPER",
    "viper": "VIPER",
    "bc": "BC",
    "bc-aggregated": "BC-aggregated (ablation)",
}
#: The capacities (max_leaf_nodes) of the sweep (our default).
CAPACITIES = (16, 32, 64, 128, 256, 512)
#: Final-stage sample counts of the tree-size-against-samples curve (our default).
CURVE_SAMPLES = (250, 500, 1000, 2000, 4000, 8000)


class Table1Error(RunSpecError):
    """Settings the experiment cannot run with."""


def positive_int_or_none(text: str) -> int | None:
    """An integer >= 1, or ``none``."""
    return None if text.strip().lower() == "none" else positive_int(text)


@dataclass(frozen=True)
class Table1Config(EpisodeCaps):
    """Every setting of a Table I run (written to the report).

    The :class:`~msviper_gym.experiments.spec.RunSpec` fields (env, expert, curriculum E,
    seeds, test episodes on the final stage per policy and seed, report folder), l_t and the
    step cap (:class:`~msviper_gym.experiments.spec.EpisodeCaps`), and

    Parameters
    ----------
    n_iter, n_trajectories, sample_size, n_eval_episodes:
        N, M, n_s, n_cv; ``None`` (the default): each preset's own (our defaults: M = 10,
        n_s = 30,000, n_cv = 20 on the final stage, N from the budget). Giving ``n_iter``
        needs ``budget=None`` (a budget sets the iterations).
    budget:
        Expert-labelled trajectories of every method's run (our default 400: 4 stages x 10
        iterations x 10 trajectories for MSVIPER; the single-stage methods spend all of it on
        the final stage).
    max_leaf_nodes:
        The capacity of every method's trees (our default 128 leaves, at most 255 nodes).
    methods:
        The presets compared (:data:`METHODS`).
    capacities, no_sweep:
        The capacity sweep's leaf counts, or none (see :mod:`.sweep`).
    curve_samples:
        The final-stage sample counts of the tree-size-against-samples curve (:mod:`.curves`).
    resume:
        Reuse ``out``: every distillation resumes from its run directory (``out/runs``), the
        report files are rewritten.
    """

    error: ClassVar[type[RunSpecError]] = Table1Error

    n_iter: int | None = setting(
        None, "iterations per stage N (default: from the budget)", check="positive_int_or_none",
        parse=positive_int, metavar="N")
    n_trajectories: int | None = setting(
        None, "trajectories per iteration M (default: the presets', 10)",
        check="positive_int_or_none", parse=positive_int, flag="--trajectories",
        aliases=("--n-trajectories",), metavar="M")
    sample_size: int | None = setting(
        None, "samples per tree n_s (default: the presets', 30000 for MSVIPER/SSVIPER)",
        check="positive_int_or_none", parse=positive_int, metavar="NS")
    n_eval_episodes: int | None = setting(
        None, "selection trials per candidate on the final stage n_cv (default: the presets', 20)",
        check="positive_int_or_none", parse=positive_int, flag="--eval-episodes",
        aliases=("--n-eval-episodes",), metavar="K")
    budget: int | None = setting(
        400, "expert-labelled trajectories per run, the same for every method (default 400; none: N x M per stage)",
        check="positive_int_or_none", parse=positive_int_or_none, metavar="B")
    max_leaf_nodes: int = setting(
        128, "capacity of every method's trees in leaves (default 128)", check="positive_int",
        parse=positive_int, metavar="L")
    methods: tuple[str, ...] = setting(
        METHODS, f"the methods compared (default {','.join(METHODS)})", check="some_of",
        choices=METHODS, parse=name_list, metavar="A,B,..")
    capacities: tuple[int, ...] = setting(
        CAPACITIES, "leaf counts of the capacity sweep (default 16,32,64,128,256,512)",
        check="positive_ints", parse=int_list, metavar="L,L,..")
    no_sweep: bool = setting(False, "skip the capacity sweep", check="bool")
    curve_samples: tuple[int, ...] = setting(
        CURVE_SAMPLES, "final-stage sample counts of the size-against-samples curve",
        check="positive_ints", parse=int_list, metavar="N,N,..")
    resume: bool = setting(False, "reuse --out: resume every distillation from out/runs",
                           check="bool")

    def check(self) -> None:
        """Budget or N, not both; every seed's test seeds inside their range."""
        from msviper_gym.seeds import SeedRangeError, test_seeds

        if self.n_iter is not None and self.budget is not None:
            raise Table1Error(
                f"give n_iter or budget, not both (n_iter={self.n_iter}, budget={self.budget}); "
                "a budget sets the iterations as budget / M"
            )
        if len(set(self.methods)) != len(self.methods):
            raise Table1Error(f"methods must be distinct, got {list(self.methods)}")
        try:
            test_seeds(max(self.seeds), self.n_test_episodes)
        except SeedRangeError as exc:
            raise Table1Error(str(exc)) from None
