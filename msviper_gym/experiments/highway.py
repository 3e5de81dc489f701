"""The highway experiment: does one multi-scenario tree drive all four highway-env scenarios?

::

    msviper experiment highway --out reports/highway        # the shipped highway expert

The expert is a DQN trained over the four scenarios of ``envs/highway.toml`` (highway-fast,
merge, roundabout, intersection, one Kinematics observation and one DiscreteMetaAction action
config). For every distillation seed ``s`` (:func:`run_highway`), each method of
:data:`METHODS` distils it into a tree of the same capacity (``max_leaves``) from the same
budget of expert-labelled trajectories (``budget``), through the presets of
:mod:`msviper_gym.distill.presets`:

* ``msviper``: the curriculum E (all four scenarios), DAgger in each, D aggregated, stage
  weights growing to the final stage;
* ``ssviper``: the same on one scenario alone, once per scenario (``ssviper[<scenario>]``);
  the one on the final, hardest stage of E is the paper's SSVIPER baseline;
* ``viper`` and ``bc``: VIPER and behaviour cloning on the final stage.

Every tree and the expert are then tested on ``n_test_episodes`` held-out episodes of **every**
scenario (seeds :func:`msviper_gym.seeds.test_seeds` of ``s``, the same for every policy and
scenario; checked disjoint from every episode a distillation used): reward per timestep,
collision rate and mean speed (:func:`~msviper_gym.experiments.highway_env.measure_scenarios`),
with the tree's size. A single-scenario tree *fails* on a scenario where, on the same seeds,
its collision rate exceeds the expert's by more than ``fail_collision`` (10 points) or its
reward per timestep is below ``fail_reward`` (90%) of the expert's (:func:`fails`; the rule
was fixed before the first run).

The report (``README.md``, ``results.json``, ``trees/``) is rewritten after every finished
(seed, method), so a run cut short leaves the seeds it finished; its README says which.
"""

from __future__ import annotations

import sys
import time
from collections.abc import Mapping, Sequence
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any, ClassVar

from msviper_gym.experiments.spec import (
    RunSpec,
    RunSpecError,
    fraction,
    name_list,
    positive_int,
    setting,
)

__all__ = [
    "FAIL_COLLISION",
    "FAIL_REWARD",
    "METHODS",
    "HighwayConfig",
    "HighwayError",
    "HighwayResult",
    "fails",
    "method_names",
    "run_highway",
]

#: The methods compared (``ssviper`` stands for one tree per scenario).
METHODS = ("msviper", "ssviper", "viper", "bc")
#: A tree fails where its collision rate exceeds the expert's by more than this ...
FAIL_COLLISION = 0.10
#: ... or its reward per timestep is below this share of the expert's.
FAIL_REWARD = 0.90
#: What a run writes into its folder (replaced with ``overwrite``).
WRITTEN = ("README.md", "results.json", "trees/")


class HighwayError(RunSpecError):
    """Settings the highway experiment cannot run with."""


@dataclass(frozen=True)
class HighwayConfig(RunSpec):
    """Every setting of a highway run (written to the report): the
    :class:`~msviper_gym.experiments.spec.RunSpec` fields and

    Parameters
    ----------
    budget:
        Expert-labelled trajectories of each distillation, every method the same (MSVIPER
        spends ``budget / |E|`` per stage: N = budget / (M x |E|) iterations of M).

    The defaults (24 trajectories of M = 3, n_cv = 2, 10 test episodes per scenario, 32
    leaves) are sized for highway-env's speed on a busy 2-core machine (a few to ~15 env steps
    per second per process): a seed of all seven trees is ~600 episodes.
    max_leaves:
        The capacity of every tree, in leaves.
    methods:
        Some of :data:`METHODS`.
    selection:
        Where every candidate tree is scored: ``"final"`` (the final stage, the presets'
        choice) or ``"all"`` (the method's own stages, the ``n_cv`` trials dealt to them in
        turn; the single-stage methods have one, so it changes only MSVIPER).
    backend, n_workers:
        The rollout backend of the distillations and tests (highway-env is slow per step:
        the process backend runs episodes in ``n_workers`` processes).
    fail_collision, fail_reward:
        The failure rule of :func:`fails`.
    overwrite:
        Allow a non-empty ``out``.
    """

    error: ClassVar[type[RunSpecError]] = HighwayError

    env_id: str = setting("envs/highway.toml", "the highway scenario-set file", check="text",
                          flag="--env", metavar="TOML")
    expert: str | None = setting(
        None, "the expert's SB3 model .zip (default: the shipped highway expert)",
        check="text_or_none", metavar="ZIP")
    n_iter: int | None = setting(  # type: ignore[assignment]
        None, "iterations per stage N, replacing the budget (default: budget / (M x |E|))",
        check="positive_int_or_none", parse=positive_int, metavar="N")
    n_trajectories: int = setting(
        3, "expert-labelled trajectories per iteration M (default 3)", check="positive_int",
        parse=positive_int, flag="--trajectories", metavar="M")
    budget: int | None = setting(
        24, "expert-labelled trajectories per distillation (default 24)",
        check="positive_int_or_none", parse=positive_int, metavar="B")
    sample_size: int = setting(5_000, "samples per tree n_s (default 5000)",
                               check="positive_int", parse=positive_int, metavar="NS")
    n_eval_episodes: int = setting(
        2, "selection trials per candidate tree n_cv (default 2)", check="positive_int",
        parse=positive_int, flag="--eval-episodes", metavar="K")
    n_test_episodes: int = setting(
        10, "held-out test episodes per policy and scenario (default 10)",
        check="positive_int", parse=positive_int, flag="--test-episodes", metavar="T")
    max_leaves: int = setting(32, "capacity of every tree in leaves (default 32)",
                              check="positive_int", parse=positive_int, metavar="L")
    selection: str = setting(
        "final", "the stages every candidate tree is scored on: final (the presets' choice) or "
        "all (each of the method's stages in turn)", check="one_of", choices=("final", "all"),
        metavar="S")
    methods: tuple[str, ...] = setting(
        METHODS, f"methods to run, some of {','.join(METHODS)} (default all)", check="some_of",
        choices=METHODS, parse=name_list, metavar="M,M,..")
    backend: str = setting("process", "rollout backend", check="one_of",
                           choices=("inprocess", "process", "ray"), metavar="B")
    n_workers: int = setting(4, "rollout worker processes (default 4)", check="positive_int",
                             parse=positive_int, metavar="W")
    fail_collision: float = setting(
        FAIL_COLLISION, "a tree fails where its collision rate exceeds the expert's by more "
        "than this (default 0.1)", check="fraction", parse=fraction, metavar="F")
    fail_reward: float = setting(
        FAIL_REWARD, "... or its reward/ts is below this share of the expert's (default 0.9)",
        check="fraction", parse=fraction, metavar="F")
    overwrite: bool = setting(False, "replace a report in --out", check="bool")

    def check(self) -> None:
        """A budget or N; the test seeds inside their range."""
        from msviper_gym.seeds import SeedRangeError, test_seeds

        if self.budget is None and self.n_iter is None:
            raise HighwayError("give budget or n_iter (both are None)")
        try:
            test_seeds(max(self.seeds), self.n_test_episodes)
        except SeedRangeError as exc:
            raise HighwayError(str(exc)) from None


@dataclass
class HighwayResult:
    """What :func:`run_highway` measured; the report is in ``out``.

    ``per_seed[seed][policy][scenario]`` holds the kept summary and the episode rows of a
    policy (``"expert"`` or a name of :func:`method_names`) on a scenario; ``trees[seed]
    [method]`` its size and fit time; ``aggregate[policy][scenario][measure]`` the mean and
    95% t interval over the finished seeds."""

    config: HighwayConfig
    out: Path
    curriculum: list[str]
    hardest: str
    per_seed: dict[int, dict[str, dict[str, Any]]] = field(default_factory=dict)
    trees: dict[int, dict[str, dict[str, Any]]] = field(default_factory=dict)
    aggregate: dict[str, dict[str, dict[str, Any]]] = field(default_factory=dict)
    failures: dict[str, dict[str, Any]] = field(default_factory=dict)
    finished_seeds: list[int] = field(default_factory=list)
    wall_time: float = 0.0
    command: str = ""
    #: The report folders a merged result came from (:func:`~msviper_gym.experiments.
    #: highway_report.merge_reports`); empty for one run.
    sources: list[str] = field(default_factory=list)


def method_names(methods: Sequence[str], curriculum: Sequence[str]) -> list[str]:
    """The trees of a run, in the order they are distilled: ``msviper``, SSVIPER on the final
    stage, ``viper``, ``bc``, then SSVIPER on each other scenario (``ssviper[<scenario>]``)."""
    hardest = curriculum[-1]
    order = []
    for m in ("msviper", "ssviper", "viper", "bc"):
        if m in methods:
            order.append(f"ssviper[{hardest}]" if m == "ssviper" else m)
    if "ssviper" in methods:
        order += [f"ssviper[{sc}]" for sc in curriculum[:-1]]
    return order


def fails(tree: Mapping[str, Any], expert: Mapping[str, Any], *,
          collision: float = FAIL_COLLISION, reward: float = FAIL_REWARD) -> bool:
    """Whether a tree's measurement fails against the expert's on the same seeds: its collision
    rate exceeds the expert's by more than ``collision``, or its reward per timestep is below
    ``reward`` x the expert's."""
    worse_collisions = tree["collision_rate"] - expert["collision_rate"] > collision
    lower_reward = tree["reward_per_timestep"] < reward * expert["reward_per_timestep"]
    return bool(worse_collisions or lower_reward)


def _log(verbose: bool, text: str) -> None:
    if verbose:
        print(f"[highway] {time.strftime('%H:%M:%S')} {text}", file=sys.stderr, flush=True)


def _distiller(method: str, config: HighwayConfig, curriculum: list[str], seed: int) -> Any:
    from msviper_gym.distill import make_distiller

    size: dict[str, Any] = ({"n_iter": config.n_iter, "budget": None} if config.n_iter is not None
                            else {"budget": config.budget})
    common = dict(max_leaf_nodes=config.max_leaves, n_eval_episodes=config.n_eval_episodes,
                  eval_scenarios=config.selection, seed=seed, backend=config.backend,
                  n_workers=config.n_workers, **size)
    if method == "bc":  # one iteration of the whole budget (M = budget)
        if config.n_iter is not None:
            common.update(budget=config.n_iter * config.n_trajectories, n_iter=None)
        return make_distiller("bc", scenarios=curriculum, **common)
    common["n_trajectories"] = config.n_trajectories
    if method == "msviper":
        return make_distiller("msviper", scenarios=curriculum, sample_size=config.sample_size,
                              **common)
    if method == "viper":
        return make_distiller("viper", scenarios=curriculum, **common)
    scenario = method[len("ssviper["):-1]
    return make_distiller("ssviper", scenarios=[scenario], sample_size=config.sample_size,
                          **common)


# ---------------------------------------------------------------------------- the run
def run_highway(
    config: HighwayConfig | None = None,
    *,
    expert: Any = None,
    command: str = "",
    verbose: bool = True,
) -> HighwayResult:
    """Run the highway experiment and write its report; see the module docstring. ``expert``
    (an Expert, SB3 model or callable) replaces loading ``config.expert``."""
    from msviper_gym import resources
    from msviper_gym.experiments.expert import load_run_expert
    from msviper_gym.experiments.highway_env import HighwayFactory, highway_file, measure_scenarios
    from msviper_gym.experiments.highway_report import aggregate, cross_failures, write_report
    from msviper_gym.report import prepare_output_dir, write_tree_files
    from msviper_gym.rollouts import RolloutEngine
    from msviper_gym.seeds import distiller_seeds, test_seeds

    config = config or HighwayConfig()
    config.validate()
    started = time.perf_counter()
    try:
        env_file = highway_file(config.env_id)
    except FileNotFoundError as exc:
        raise HighwayError(f"--env {config.env_id}: {exc}") from None
    expert_path = resources.resolve_expert_path(
        config.expert if expert is None else None, expert, error=HighwayError, default="highway")
    factory = HighwayFactory(env_file)
    factory.check_spaces()
    curriculum = list(config.curriculum or factory.scenario_names())
    for sc in curriculum:
        factory.scenario_set.stage(sc)  # an unknown name: one line with the nearest
    out = prepare_output_dir(config.out, prefix="highway", overwrite=config.overwrite,
                             written=WRITTEN)
    expert_obj = load_run_expert(expert_path, expert)
    result = HighwayResult(config=config, out=out, curriculum=curriculum,
                           hardest=curriculum[-1], command=command)
    methods = method_names(config.methods, curriculum)
    context = {"expert_path": expert_path, "env_file": env_file}

    def write() -> None:
        result.aggregate = aggregate(result)
        result.failures = cross_failures(result)
        result.wall_time = time.perf_counter() - started
        write_report(result, **context)

    with RolloutEngine(config.backend, config.n_workers) as engine:
        for seed in config.seeds:
            tests = test_seeds(seed, config.n_test_episodes)
            t0 = time.perf_counter()
            result.per_seed[seed] = {
                "expert": measure_scenarios(expert_obj, factory, curriculum, tests, engine=engine)}
            result.trees[seed] = {}
            _log(verbose, f"seed {seed}: expert tested ({time.perf_counter() - t0:.0f} s): "
                 + ", ".join(f"{sc} {m['reward_per_timestep']:.3f}/{m['collision_rate']:.0%}"
                             for sc, m in result.per_seed[seed]["expert"].items()))
            for method in methods:
                t0 = time.perf_counter()
                d = _distiller(method, config, curriculum, seed)
                d.fit(expert_obj, factory)
                fit_seconds = time.perf_counter() - t0
                used = set().union(*distiller_seeds(d))
                if used & set(tests):
                    raise HighwayError(f"seed {seed}, {method}: the test seeds overlap the "
                                       "distillation's episodes")
                tree = d.tree_
                t1 = time.perf_counter()
                result.per_seed[seed][method] = measure_scenarios(
                    tree, factory, curriculum, tests, engine=engine)
                result.trees[seed][method] = {
                    "n_nodes": int(tree.n_nodes), "n_leaves": int(tree.n_leaves),
                    "depth": int(tree.depth), "fit_seconds": round(fit_seconds, 1),
                    "test_seconds": round(time.perf_counter() - t1, 1),
                    "n_samples": int(d.dataset_["n_samples"]),
                    "samples_per_scenario": d.dataset_["samples_per_scenario"],
                    "selected": d.history_[d.best_index_]["scenario"],
                }
                write_tree_files(tree, out / "trees", f"seed{seed}-{_stem(method)}")
                _log(verbose, f"seed {seed}: {method} {tree.n_nodes} nodes, fit "
                     f"{fit_seconds:.0f} s, test {time.perf_counter() - t1:.0f} s: "
                     + ", ".join(f"{sc} {m['reward_per_timestep']:.3f}/{m['collision_rate']:.0%}"
                                 for sc, m in result.per_seed[seed][method].items()))
                write()
            result.finished_seeds.append(seed)
            write()
    write()
    return result


def _stem(method: str) -> str:
    return method.replace("[", "-").replace("]", "")
