"""The distiller: Algorithm 1 of the paper (MSVIPER), with VIPER, SSVIPER and BC as settings.

:class:`Distiller` is a scikit-learn style estimator. Its constructor only stores settings;
:meth:`Distiller.fit` validates them and runs, top to bottom::

    D <- {}
    for stage e in E:                            # scenarios, in order (repetition allowed)
        for i in 1..N_e:                         # n_iter, or the budget's share of stage e
            D_i <- M trajectories of length l_t in e, acted by the expert / the current tree /
                   a beta-mixture (rollout_policy), every state labelled by the expert (DAgger)
            D   <- D ∪ D_i                       # appended to disk when run_dir is set
            D'  <- n_s samples drawn from D      # stage e's share w_e (stage_weights), minus
                                                 # the held-out trajectories (holdout_fraction)
            tree_i <- CART(D', sample_weight=w)  # weighting: none / q_gap / logprob_top2 / ...
                                                 # capacity: max_leaf_nodes (or "auto")
            fidelity_i <- agreement with the expert on the held-out trajectories
            evaluate tree_i for n_cv trials      # held-out seeds, eval_scenarios
    return the best tree_i by mean episode reward (selection: best-of-all or successive halving)

The run's size is either N iterations per stage (``n_iter``) or a *budget*: ``budget``
expert-labelled trajectories for the whole run, the same for every method (see ``budget``).

Every random number of iteration ``t`` comes from seeds derived from ``(seed, t)``, never from a
generator carried between iterations, and the student an iteration acts with is the previous
iteration's tree as saved. So a run resumed from its run directory (``fit(..., resume=True)``)
gives exactly the result of an uninterrupted run.
"""

from __future__ import annotations

import math
import time
import warnings
from collections.abc import Sequence
from dataclasses import dataclass
from typing import Any

import numpy as np
from numpy.typing import NDArray
from sklearn.base import BaseEstimator

from msviper_gym.distill.capacity import (
    CAPACITY_GRID,
    CapacityError,
    check_capacity,
    check_capacity_grid,
    fidelity,
)
from msviper_gym.distill.dataset import AggregatedDataset, Chunk
from msviper_gym.distill.rundir import RunDir, RunDirError
from msviper_gym.distill.sampling import (
    StageWeightError,
    check_stage_weights,
    draw_training_set,
    holdout_mask,
    stage_weights,
)
from msviper_gym.distill.weighting import check_weighting, resolve_weighting, weights_from_gap
from msviper_gym.errors import MsviperError, unknown_name_message
from msviper_gym.evaluation import evaluate_trials, round_robin, summarize
from msviper_gym.experts import Expert, as_expert
from msviper_gym.rollouts import (
    BetaMixture,
    ExpertActor,
    RolloutEngine,
    Rollouts,
    StudentActor,
    adapt_expert,
    as_env_factory,
    check_backend,
    describe_factory,
    probe_env,
)
from msviper_gym.rollouts.any_env import feature_names_layout
from msviper_gym.seeds import EVAL_BASE as _EVAL_BASE
from msviper_gym.seeds import EVAL_SPAN as _EVAL_SPAN
from msviper_gym.seeds import TRAIN_SPAN as _TRAIN_SPAN
from msviper_gym.seeds import derive_seed

__all__ = [
    "ROLLOUT_POLICIES",
    "SELECTIONS",
    "WEIGHT_APPLICATIONS",
    "Distiller",
    "DistillerParamError",
    "derive_seed",
]

ROLLOUT_POLICIES = ("expert", "student", "beta")
SELECTIONS = ("best", "halving")
WEIGHT_APPLICATIONS = ("sample_weight", "resample")
SCENARIO_SUBSETS = ("all", "final")
#: ``n_trajectories`` value: the whole budget in one iteration per stage (behaviour cloning).
ALL_TRAJECTORIES = "all"
CRITERIA = ("gini", "entropy", "log_loss")

# Seed streams (see derive_seed). Training episodes get seeds below _TRAIN_SPAN (+ M), evaluation
# episodes at or above _EVAL_BASE, so the two never share an episode (msviper_gym.seeds).
_STREAM_ROLLOUT, _STREAM_SAMPLE, _STREAM_CART, _STREAM_EVAL = 1, 2, 3, 4
# Settings that do not change a run's result, so a resume may change them.
_NOT_PINNED = ("verbose", "n_workers", "run_dir", "backend")


class DistillerParamError(MsviperError, ValueError):
    """A Distiller setting with an invalid value."""


def _choice(name: str, value: Any, valid: Sequence[str]) -> None:
    if value not in valid:
        raise DistillerParamError(unknown_name_message(name, value, valid))


def _positive_int(name: str, value: Any, *, allow_none: bool = False, minimum: int = 1) -> None:
    if value is None and allow_none:
        return
    if isinstance(value, bool) or not isinstance(value, int | np.integer) or value < minimum:
        expected = f"an integer >= {minimum}" + (" or None" if allow_none else "")
        raise DistillerParamError(f"{name} must be {expected}, got {value!r}")


class Distiller(BaseEstimator):
    """Distil an expert policy into a decision tree (VIPER / SSVIPER / MSVIPER / BC).

    Parameters (the paper's symbols in brackets)
    ----------
    scenarios:
        The ordered scenario list [E], repetition allowed. ``None``: the env's curriculum (the
        factory's ``scenario_names()``) or, for an env without scenarios, its one default.
    scenario_subset:
        ``"all"`` uses E as given; ``"final"`` only its last scenario (SSVIPER, VIPER, BC).
    n_iter:
        Iterations per scenario [N]; ``None``: 10 (our default; the paper does not give N for
        Table I), or derived from ``budget``.
    n_trajectories:
        Trajectories collected per iteration [M] (our default 10), or ``"all"``: the whole
        ``budget`` in ``n_iter`` (default 1) iterations per stage, as behaviour cloning does.
    budget:
        Expert-labelled trajectories of the whole run, all stages together; ``None``: no
        budget (``n_iter`` x M per stage). With a budget and an integer M, the run has
        ``budget / M`` iterations, spread evenly over the stages of E, any remainder going to
        the last stages (so the final stage never has fewer); ``n_iter`` must then be ``None``.
        Every preset uses the same budget, so every method labels the same number of
        trajectories (their sample counts differ with episode lengths and are recorded per
        stage in ``history_``).
    trajectory_length:
        Steps per trajectory at most [l_t]; ``None``: the env's ``max_episode_steps`` (else 1000).
    sample_size:
        Samples drawn from D to train each tree [n_s] (our default 30,000: the paper gives
        30,000 for Table II only); ``None``: all of D.
    max_samples:
        Cap on the training set drawn from D (VIPER's 200,000); ``None``: no cap.
    n_eval_episodes:
        Evaluation trials per candidate tree [n_cv] (our default 20), spread round-robin over
        ``eval_scenarios``
        and reset with held-out seeds (never used for training); the same seeds for every
        candidate.
    eval_scenarios:
        Scenarios to evaluate on: a list, ``"final"`` (the last of E), or ``"all"``/``None``
        (every distinct scenario of the, possibly subset, E).
    eval_max_steps:
        Step cap of an evaluation episode; ``None``: the env's ``max_episode_steps``, else l_t.
    rollout_policy:
        Who acts while collecting: ``"expert"`` (behaviour cloning), ``"student"`` (DAgger as
        in VIPER: the expert in the run's first iteration, the latest tree after, across stage
        boundaries too), or ``"beta"`` (DAgger's mixture).
    beta:
        For ``"beta"``: probability that the expert acts at a step. A number ``b`` gives DAgger's
        schedule ``beta_t = b ** t`` (t = iteration, so the first is all expert); a sequence
        gives ``beta_t = beta[min(t, len - 1)]``.
    weighting:
        ``"none"``, ``"q_gap"`` (max - min Q, DQN), ``"logprob_top2"`` (the gap between the
        expert's two most likely actions, PPO/A2C), ``"logprob_range"`` (max - min
        log-probability) or ``"auto"`` (``q_gap`` or ``logprob_top2`` by the expert's
        capability); see :mod:`msviper_gym.rollouts.labels`.
    weight_epsilon:
        Floor of every weight, so no state gets weight 0.
    weight_application:
        ``"sample_weight"`` (weights passed to CART's ``fit``) or ``"resample"`` (D' drawn
        with probability proportional to weight, with replacement, as VIPER's code does).
    stage_weights:
        The per-scenario weights w_e: each stage's share of D'. ``"linear"`` (w_e grows with
        the stage's position, the final stage largest), ``"uniform"``, ``"data"`` (D' uniform
        over D: no stage weights) or one positive number per stage of E; see
        :mod:`msviper_gym.distill.sampling`.
    holdout_fraction:
        Share of each iteration's trajectories held out of training to measure each
        candidate's fidelity (agreement with the expert); 0: none.
    max_leaf_nodes:
        Capacity: at most this many leaves, ``None`` (grown to purity) or ``"auto"`` (the
        value of ``capacity_grid`` with the best hold-out fidelity, per candidate); see
        :mod:`msviper_gym.distill.capacity`.
    capacity_grid:
        The leaf counts ``"auto"`` chooses from.
    max_depth, min_samples_leaf, criterion, ccp_alpha:
        CART settings (:class:`sklearn.tree.DecisionTreeClassifier`).
    selection:
        ``"best"``: every candidate gets ``n_eval_episodes`` trials, the best mean reward wins
        (ties: the earlier). ``"halving"``: successive halving: every candidate gets
        ``halving_min_episodes`` trials when trained, then the better half gets twice as many
        trials, and so on, up to ``n_eval_episodes``.
    halving_min_episodes:
        First-round trials for ``"halving"``; ``None``: ``n_eval_episodes / 2**rounds``.
    backend, n_workers:
        Rollout backend (``"inprocess"``, ``"process"``, ``"ray"``) and its workers. Neither
        changes the result, so a resumed run may use others.
    seed:
        Seed of everything random in the run.
    run_dir:
        Directory to save every iteration to (and resume from); ``None``: nothing saved.
    verbose:
        0: silent; 1: progress bar and a line per iteration.

    Attributes (after ``fit``)
    ----------
    tree_:
        The selected :class:`~msviper_gym.tree.DecisionTree` (as scikit-learn names a fitted
        tree).
    policy_:
        The selected tree as an SB3 policy (:class:`~msviper_gym.policy.TreePolicy`).
    decision_tree_:
        Deprecated alias of ``tree_`` (kept for one release).
    best_index_:
        Index of the selected candidate (= iteration).
    candidates_:
        Every iteration's tree.
    history_:
        One dict per iteration: scenario, stage, trajectories, samples, the stages' weights
        w_e and sample counts (``stages``), capacity, hold-out fidelity, nodes, depth, times,
        evaluation.
    selection_:
        How the winner was chosen: trials and mean reward per round, and per candidate its
        mean reward, fidelity, capacity, nodes, depth, per-stage samples and w_e.
    dataset_:
        Summary of the aggregated dataset D.
    scenarios_, eval_scenarios_, weighting_:
        The resolved scenario lists and weighting.

    A fitted run's tree can be refit at another capacity on the data the run collected
    (:meth:`refit`).
    """

    def __init__(
        self,
        *,
        scenarios: Sequence[str | None] | None = None,
        scenario_subset: str = "all",
        n_iter: int | None = None,
        n_trajectories: int | str = 10,
        budget: int | None = None,
        trajectory_length: int | None = None,
        sample_size: int | None = 30_000,
        max_samples: int | None = None,
        n_eval_episodes: int = 20,
        eval_scenarios: Sequence[str | None] | str | None = None,
        eval_max_steps: int | None = None,
        rollout_policy: str = "expert",
        beta: float | Sequence[float] = 0.5,
        weighting: str = "none",
        weight_epsilon: float = 1e-3,
        weight_application: str = "sample_weight",
        stage_weights: str | Sequence[float] = "data",
        holdout_fraction: float = 0.0,
        max_depth: int | None = None,
        min_samples_leaf: int = 1,
        max_leaf_nodes: int | str | None = None,
        capacity_grid: Sequence[int] = CAPACITY_GRID,
        criterion: str = "gini",
        ccp_alpha: float = 0.0,
        selection: str = "best",
        halving_min_episodes: int | None = None,
        backend: str = "inprocess",
        n_workers: int | None = None,
        seed: int = 0,
        run_dir: str | None = None,
        verbose: int = 0,
    ) -> None:
        self.scenarios = scenarios
        self.scenario_subset = scenario_subset
        self.n_iter = n_iter
        self.n_trajectories = n_trajectories
        self.budget = budget
        self.trajectory_length = trajectory_length
        self.sample_size = sample_size
        self.max_samples = max_samples
        self.n_eval_episodes = n_eval_episodes
        self.eval_scenarios = eval_scenarios
        self.eval_max_steps = eval_max_steps
        self.rollout_policy = rollout_policy
        self.beta = beta
        self.weighting = weighting
        self.weight_epsilon = weight_epsilon
        self.weight_application = weight_application
        self.stage_weights = stage_weights
        self.holdout_fraction = holdout_fraction
        self.max_depth = max_depth
        self.min_samples_leaf = min_samples_leaf
        self.max_leaf_nodes = max_leaf_nodes
        self.capacity_grid = capacity_grid
        self.criterion = criterion
        self.ccp_alpha = ccp_alpha
        self.selection = selection
        self.halving_min_episodes = halving_min_episodes
        self.backend = backend
        self.n_workers = n_workers
        self.seed = seed
        self.run_dir = run_dir
        self.verbose = verbose

    # ------------------------------------------------------------------ validation
    def _validate_params(self) -> None:
        _choice("scenario_subset", self.scenario_subset, SCENARIO_SUBSETS)
        _choice("rollout_policy", self.rollout_policy, ROLLOUT_POLICIES)
        _choice("weight_application", self.weight_application, WEIGHT_APPLICATIONS)
        _choice("criterion", self.criterion, CRITERIA)
        _choice("selection", self.selection, SELECTIONS)
        check_weighting(self.weighting)
        try:
            check_backend(self.backend)
        except MsviperError as exc:
            raise DistillerParamError(str(exc)) from None
        for name in ("n_eval_episodes", "min_samples_leaf"):
            _positive_int(name, getattr(self, name))
        _positive_int("n_iter", self.n_iter, allow_none=True)
        _positive_int("budget", self.budget, allow_none=True)
        if self.n_trajectories != ALL_TRAJECTORIES:
            if isinstance(self.n_trajectories, str):
                raise DistillerParamError(
                    f"n_trajectories={self.n_trajectories!r} is not valid; expected an integer "
                    f">= 1 or {ALL_TRAJECTORIES!r} (the whole budget in one iteration per stage)"
                )
            _positive_int("n_trajectories", self.n_trajectories)
        elif self.budget is None:
            raise DistillerParamError(
                "n_trajectories='all' needs a budget (the number of trajectories to collect)"
            )
        if self.budget is not None and self.n_iter is not None and (
            self.n_trajectories != ALL_TRAJECTORIES
        ):
            raise DistillerParamError(
                f"give n_iter or budget, not both (n_iter={self.n_iter!r}, budget="
                f"{self.budget!r}): a budget sets the iterations as budget / n_trajectories"
            )
        try:
            check_capacity(self.max_leaf_nodes)
            check_capacity_grid(self.capacity_grid)
            check_stage_weights(self.stage_weights)
        except (CapacityError, StageWeightError) as exc:
            raise DistillerParamError(str(exc)) from None
        h = self.holdout_fraction
        if isinstance(h, bool) or not isinstance(h, int | float) or not 0 <= h < 1:
            raise DistillerParamError(
                f"holdout_fraction={h!r} is not valid; expected a number in [0, 1)"
            )
        if self.max_leaf_nodes == "auto" and not h > 0:
            raise DistillerParamError(
                "max_leaf_nodes='auto' chooses by hold-out fidelity and needs holdout_fraction "
                f"> 0 (got {h!r}), e.g. 0.1"
            )
        for name in (
            "trajectory_length",
            "sample_size",
            "max_samples",
            "eval_max_steps",
            "n_workers",
            "halving_min_episodes",
            "max_depth",
        ):
            _positive_int(name, getattr(self, name), allow_none=True)
        _positive_int("seed", self.seed, minimum=0)
        if not (isinstance(self.weight_epsilon, int | float) and self.weight_epsilon > 0):
            raise DistillerParamError(f"weight_epsilon must be > 0, got {self.weight_epsilon!r}")
        if not (isinstance(self.ccp_alpha, int | float) and self.ccp_alpha >= 0):
            raise DistillerParamError(f"ccp_alpha must be >= 0, got {self.ccp_alpha!r}")
        betas = [self.beta] if isinstance(self.beta, int | float) else list(self.beta)
        if not betas or any(not isinstance(b, int | float) or not 0 <= b <= 1 for b in betas):
            raise DistillerParamError(
                f"beta must be a probability or a non-empty sequence of them, got {self.beta!r}"
            )
        if self.scenarios is not None and (
            isinstance(self.scenarios, str) or len(self.scenarios) == 0
        ):
            raise DistillerParamError(
                f"scenarios must be a non-empty list of names, got {self.scenarios!r}"
                + (" (a single name? use [name])" if isinstance(self.scenarios, str) else "")
            )
        if isinstance(self.eval_scenarios, str) and self.eval_scenarios not in ("all", "final"):
            raise DistillerParamError(
                f"eval_scenarios must be 'all', 'final' or a list of names, got "
                f"{self.eval_scenarios!r}; use [name] for a single scenario"
            )

    def _beta_at(self, t: int) -> float:
        if isinstance(self.beta, int | float):
            return float(self.beta) ** t
        betas = list(self.beta)
        return float(betas[min(t, len(betas) - 1)])

    # ------------------------------------------------------------------ fit
    def fit(
        self,
        expert: Any,
        make_env: Any = None,
        *,
        env_id: str | None = None,
        resume: bool = False,
        feature_names: Sequence[str] | None = None,
    ) -> Distiller:
        """Run the distillation; return ``self`` with ``tree_`` and the other learned attributes.

        Parameters
        ----------
        expert:
            Anything :func:`~msviper_gym.experts.as_expert` accepts (an SB3 model, the path of
            its ``.zip``, a batched callable, an Expert).
        make_env:
            A factory ``make_env(scenario, seed) -> Env``, an env id or a scenario-set file
            (``*.toml``, see :mod:`msviper_gym.scenario_sets`). Any Gymnasium env with a
            Discrete action space and a Box (or flattenable) observation works; an expert
            trained on the unflattened observation is fed them unflattened.
        env_id:
            An env id (or scenario-set file), instead of ``make_env``.
        feature_names:
            Names of the observation's features, for an env that declares no feature layout
            (one per entry of the flat observation); without either, ``x[0]``, ``x[1]``, ...
        resume:
            Continue the run saved in ``run_dir`` from its last finished iteration (it must have
            been started with the same settings); a ``run_dir`` without a run starts fresh.
        """
        start_wall = time.perf_counter()
        # ---- validate everything before any work
        self._validate_params()
        if (make_env is None) == (env_id is None):
            raise DistillerParamError(
                "give exactly one of make_env (a factory or env id) and env_id"
            )
        run = RunDir(self.run_dir) if self.run_dir is not None else None
        if run is None and resume:
            raise DistillerParamError(
                "resume=True needs run_dir, the directory of the run to resume"
            )
        # the env and the expert are checked before the run directory is created
        factory = as_env_factory(make_env if make_env is not None else env_id)
        expert = as_expert(expert)
        if run is not None:
            run.ensure_writable()
            if run.exists() and not resume:
                raise RunDirError(
                    f"{str(run.path)!r} already holds a distillation run; resume it (resume=True, "
                    "CLI --resume) or choose an empty directory"
                )
        weighting = resolve_weighting(self.weighting, expert)
        scenarios = self._resolve_scenarios(factory)
        if self.eval_scenarios is None or self.eval_scenarios == "all":
            eval_scenarios = list(dict.fromkeys(scenarios))
        elif self.eval_scenarios == "final":
            eval_scenarios = scenarios[-1:]
        else:
            eval_scenarios = list(self.eval_scenarios)
        if not eval_scenarios:
            raise DistillerParamError("eval_scenarios must not be empty")
        env = _probe_envs(
            factory, [*scenarios, *eval_scenarios], expert, int(self.seed), feature_names
        )
        expert = env.expert  # fed flat observations, unflattened for it when it needs that
        # l_t and the evaluation step cap, per scenario
        l_t = {e: int(self.trajectory_length or env.horizons[e] or 1000) for e in scenarios}
        eval_steps = {
            e: int(self.eval_max_steps or env.horizons[e] or self.trajectory_length or 1000)
            for e in eval_scenarios
        }
        plan = self._plan(scenarios)
        try:
            w_stage = stage_weights(self.stage_weights, len(scenarios))
        except StageWeightError as exc:
            raise DistillerParamError(str(exc)) from None
        n_first = self._first_round_trials(len(plan))
        config = self._pinned_config(
            scenarios,
            eval_scenarios,
            weighting,
            [l_t[e] for e in scenarios],
            [eval_steps[e] for e in eval_scenarios],
            factory,
            expert,
        )
        state = None
        if run is not None:
            state = run.resume(config) if resume else None
            if state is None:
                run.start(config)

        # ---- state: D, the candidates, the history (restored on resume)
        dataset = AggregatedDataset(state.chunks if state else ())
        trees: list[Any] = list(state.trees) if state else []
        history: list[dict[str, Any]] = list(state.history) if state else []
        eval_base = _EVAL_BASE + derive_seed(self.seed, _STREAM_EVAL) % _EVAL_SPAN
        trial_cache: dict[int, list[dict[str, Any]]] = {
            t: row["eval_trials"] for t, row in enumerate(history)
        }
        ctx = dict(
            factory=factory,
            eval_scenarios=eval_scenarios,
            eval_base=eval_base,
            eval_steps=eval_steps,
            info=env.info,
        )

        from rich.progress import Progress

        with (
            RolloutEngine(self.backend, self.n_workers) as engine,
            Progress(disable=not self.verbose, transient=False) as progress,
        ):
            task = progress.add_task("distilling", total=len(plan), completed=len(trees))
            for t, (scenario, i, stage, m) in enumerate(plan):
                if t < len(trees):
                    continue  # committed before the interruption
                t0 = time.perf_counter()
                # 1. collect M trajectories of length l_t in scenario e, labelled by the expert
                actor = self._actor(t, expert, trees[-1] if trees else None)
                rollout_seed = derive_seed(self.seed, _STREAM_ROLLOUT, t) % _TRAIN_SPAN
                episodes = engine.run(
                    actor,
                    factory,
                    scenario,
                    [rollout_seed + k for k in range(m)],
                    l_t[scenario],
                    env_seed=rollout_seed,
                )
                rollouts = Rollouts.from_episodes(
                    episodes, expert, weighting=weighting, scenario=scenario
                )
                t1 = time.perf_counter()
                # 2. aggregate: D <- D ∪ D_i
                chunk = Chunk.from_rollouts(
                    rollouts,
                    meta={
                        "iteration": t,
                        "scenario": scenario,
                        "rollout_seed": rollout_seed,
                        "actor": actor.name,
                        "stage": stage,
                        "n_trajectories": m,
                    },
                )
                dataset.append(chunk)
                # 3. draw D' (n_s samples, stage weights w_e, without the hold-out) and
                # 4. fit CART on it, at the capacity (or each capacity of the grid for "auto")
                X, y, w, draw = self._draw(
                    dataset,
                    weighting,
                    derive_seed(self.seed, _STREAM_SAMPLE, t),
                    stage_of_row=np.concatenate(
                        [np.full(len(c), plan[k][2], dtype=np.int64) for k, c in enumerate(dataset)]
                    ),
                    n_stages=len(scenarios),
                    scenarios=scenarios,
                    weights=w_stage,
                )
                X_hold, y_hold, _ = dataset.take(draw.holdout_rows)
                search = []
                for capacity in self._capacities():
                    clf = self._cart(derive_seed(self.seed, _STREAM_CART, t), capacity)
                    clf.fit(X, y, sample_weight=w)
                    fid = (
                        fidelity(clf.predict(X_hold), y_hold, draw.holdout_weight)
                        if len(y_hold)
                        else None
                    )
                    search.append((capacity, fid, clf))
                capacity, fid, clf = max(
                    search, key=lambda c: (-1.0 if c[1] is None else c[1], -search.index(c))
                )
                tree = _to_tree(
                    clf,
                    env.feature_names,
                    env.action_names,
                    env.layout,
                    {
                        "distiller": {
                            "iteration": t,
                            "scenario": scenario,
                            "scenario_iteration": i,
                            "seed": int(self.seed),
                        },
                        "env": describe_factory(factory),
                    },
                )
                t2 = time.perf_counter()
                # 5. evaluate the candidate on held-out seeds
                trials = self._trials(engine, tree, range(n_first), **ctx)
                t3 = time.perf_counter()
                ev = summarize(trials)
                record = {
                    "iteration": t,
                    "scenario": scenario,
                    "scenario_iteration": i,
                    "stage": stage,
                    "rollout_policy": actor.name,
                    "rollout_seed": rollout_seed,
                    "n_trajectories": m,
                    "new_samples": len(chunk),
                    "samples": len(dataset),
                    "train_samples": int(X.shape[0]),
                    "holdout_samples": len(y_hold),
                    "stages": draw.stages,
                    "max_leaf_nodes": capacity,
                    "capacity_rule": "auto" if self.max_leaf_nodes == "auto" else "fixed",
                    "fidelity": fid,
                    "capacity_search": [
                        {
                            "max_leaf_nodes": c,
                            "fidelity": f,
                            "nodes": int(k.tree_.node_count),
                            "depth": int(k.get_depth()),
                        }
                        for c, f, k in search
                    ],
                    "nodes": int(clf.tree_.node_count),
                    "leaves": int(clf.get_n_leaves()),
                    "depth": int(clf.get_depth()),
                    "rollout_mean_return": rollouts.summary()["mean_return"],
                    "reward_per_timestep": ev["reward_per_timestep"],
                    "mean_reward": ev["mean_reward"],
                    "success_rate": ev["success_rate"],
                    "collision_rate": ev["collision_rate"],
                    "timeout_rate": ev["timeout_rate"],
                    "eval_episodes": len(trials),
                    "eval_trials": trials,
                    "rollout_time": t1 - t0,
                    "fit_time": t2 - t1,
                    "eval_time": t3 - t2,
                    "wall_time": time.perf_counter() - t0,
                }
                if run is not None:
                    run.commit(t, chunk, tree, record)
                trees.append(tree)
                history.append(record)
                trial_cache[t] = trials
                progress.advance(task)
                if self.verbose:
                    progress.console.print(
                        f"[{t + 1}/{len(plan)}] {scenario} #{i}: {len(dataset)} samples, "
                        f"{record['nodes']} nodes, depth {record['depth']}, fidelity "
                        f"{'n/a' if fid is None else f'{fid:.3f}'}, "
                        f"reward/ts {record['reward_per_timestep']:.3f}, "
                        f"mean reward {record['mean_reward']:.2f}"
                    )
            # 6. select the best candidate
            best, selection = self._select(engine, trees, trial_cache, n_first, ctx)
            selection["candidates"] = [
                {
                    "index": t,
                    "scenario": row["scenario"],
                    "trials": len(trial_cache[t]),
                    "mean_reward": float(np.mean([tr["reward"] for tr in trial_cache[t]])),
                    "fidelity": row.get("fidelity"),
                    "max_leaf_nodes": row.get("max_leaf_nodes"),
                    "nodes": row["nodes"],
                    "depth": row["depth"],
                    "stages": row.get("stages"),
                }
                for t, row in enumerate(history)
            ]

        from msviper_gym.policy import TreePolicy

        self.candidates_ = trees
        self.best_index_ = int(best)
        self.tree_ = trees[best]
        self.policy_ = TreePolicy.from_tree(trees[best], env.spaces)
        self.history_ = history
        self.selection_ = selection
        self.dataset_ = dataset.summary()
        self.scenarios_ = scenarios
        self.eval_scenarios_ = eval_scenarios
        self.weighting_ = weighting
        self.trajectory_length_ = [l_t[e] for e in scenarios]
        self.fit_time_ = time.perf_counter() - start_wall
        if run is not None:
            run.finish(
                trees[best],
                {
                    "best_index": self.best_index_,
                    "selection": selection,
                    "best": {k: v for k, v in history[best].items() if k != "eval_trials"},
                    "dataset": self.dataset_,
                },
            )
        return self

    @property
    def decision_tree_(self) -> Any:
        """Deprecated alias of :attr:`tree_` (the selected DecisionTree); use ``tree_``, and
        ``policy_`` for the SB3 policy."""
        warnings.warn(
            "Distiller.decision_tree_ is deprecated; use tree_ (the DecisionTree) and policy_ "
            "(the TreePolicy)",
            DeprecationWarning,
            stacklevel=2,
        )
        return self.tree_

    # ------------------------------------------------------------------ the steps
    def _resolve_scenarios(self, factory: Any) -> list[str | None]:
        if self.scenarios is not None:
            scenarios = list(self.scenarios)
        else:
            names_of = getattr(factory, "scenario_names", None)
            names = names_of() if names_of is not None else None
            scenarios = list(names) if names else [None]
        return scenarios[-1:] if self.scenario_subset == "final" else scenarios

    def _first_round_trials(self, n_candidates: int) -> int:
        if self.selection == "best":
            return int(self.n_eval_episodes)
        if self.halving_min_episodes is not None:
            return min(int(self.halving_min_episodes), int(self.n_eval_episodes))
        rounds = max(0, math.ceil(math.log2(max(1, n_candidates))))
        return max(1, int(self.n_eval_episodes) // (2**rounds))

    def _pinned_config(
        self,
        scenarios: list[Any],
        eval_scenarios: list[Any],
        weighting: str,
        l_t: list[int],
        eval_steps: list[int],
        factory: Any,
        expert: Expert,
    ) -> dict[str, Any]:
        params = {k: v for k, v in self.get_params().items() if k not in _NOT_PINNED}
        for k, v in params.items():
            if isinstance(v, tuple):
                params[k] = list(v)
        params.update(
            resolved_scenarios=scenarios,
            resolved_eval_scenarios=eval_scenarios,
            resolved_weighting=weighting,
            resolved_trajectory_length=l_t,
            resolved_eval_max_steps=eval_steps,
            env=describe_factory(factory),
            expert=expert.fingerprint(),
        )
        return params

    def _actor(self, t: int, expert: Expert, student: Any) -> Any:
        if self.rollout_policy == "expert" or student is None:
            return ExpertActor(expert)
        if self.rollout_policy == "student":
            return StudentActor(student)
        beta = self._beta_at(t)
        return BetaMixture(expert, student, beta) if beta < 1.0 else ExpertActor(expert)

    def _plan(self, scenarios: list[Any]) -> list[tuple[Any, int, int, int]]:
        """The iterations: ``(scenario, iteration within the stage, stage, trajectories)``."""
        n_stages = len(scenarios)
        if self.budget is None:
            per_stage = [int(self.n_iter or 10)] * n_stages
            m = [int(self.n_trajectories)] * n_stages
            return [(e, i, p, m[p]) for p, e in enumerate(scenarios) for i in range(per_stage[p])]
        budget = int(self.budget)
        if self.n_trajectories == ALL_TRAJECTORIES:
            n = int(self.n_iter or 1)
            if budget % (n * n_stages):
                raise DistillerParamError(
                    f"budget={budget} does not split into {n_stages} stage(s) x n_iter={n} "
                    "equal iterations; choose a multiple of their product"
                )
            each = budget // (n * n_stages)
            return [(e, i, p, each) for p, e in enumerate(scenarios) for i in range(n)]
        m = int(self.n_trajectories)
        total, rest = divmod(budget, m)
        if rest or total < n_stages:
            raise DistillerParamError(
                f"budget={budget} must be a multiple of n_trajectories={m} with at least one "
                f"iteration per stage ({n_stages} stages: budget >= {m * n_stages})"
            )
        base, extra = divmod(total, n_stages)
        per_stage = [base + (1 if p >= n_stages - extra else 0) for p in range(n_stages)]
        return [(e, i, p, m) for p, e in enumerate(scenarios) for i in range(per_stage[p])]

    def refit(
        self, dataset: AggregatedDataset, max_leaf_nodes: int | None, *,
        iteration: int | None = None,
    ) -> Any:
        """The tree iteration ``iteration`` of this fitted run (default: the selected one,
        ``best_index_``) refit at another capacity: a :class:`~msviper_gym.tree.DecisionTree`.

        ``dataset`` is the run's aggregated D, its chunks in iteration order, at least up to
        ``iteration`` (later chunks are ignored), e.g. read back from ``run_dir``. D' is drawn
        from it exactly as that iteration drew it (the same stage weights w_e, sample size,
        hold-out, weighting and seed), and CART is fit on it with the run's other settings
        at ``max_leaf_nodes`` (leaves; ``None``: grown to purity). At the iteration's own
        capacity the result is that iteration's tree, node for node.

        It is a refit, not a re-run: D holds the states this run's students visited, so it
        does not show how DAgger's data would change with a smaller or larger student.
        """
        from msviper_gym.tree import DecisionTree

        if not hasattr(self, "history_"):
            raise DistillerParamError("refit needs a fitted Distiller; call fit first")
        best = int(self.best_index_ if iteration is None else iteration)
        if not 0 <= best < len(self.history_):
            raise DistillerParamError(
                f"iteration must be in 0 .. {len(self.history_) - 1}, got {iteration!r}"
            )
        if max_leaf_nodes is not None:
            _positive_int("max_leaf_nodes", max_leaf_nodes, minimum=2)
        chunks = list(dataset)[: best + 1]
        if len(chunks) != best + 1:
            raise DistillerParamError(
                f"refit of iteration {best} needs D's chunks of iterations 0 .. {best}; the "
                f"dataset has {len(chunks)}"
            )
        data = AggregatedDataset(chunks)
        scenarios = list(self.scenarios_)
        X, y, w, _ = self._draw(
            data,
            self.weighting_,
            derive_seed(self.seed, _STREAM_SAMPLE, best),
            stage_of_row=np.concatenate(
                [np.full(len(c), int(self.history_[k]["stage"]), dtype=np.int64)
                 for k, c in enumerate(chunks)]
            ),
            n_stages=len(scenarios),
            scenarios=scenarios,
            weights=stage_weights(self.stage_weights, len(scenarios)),
        )
        clf = self._cart(derive_seed(self.seed, _STREAM_CART, best), max_leaf_nodes)
        clf.fit(X, y, sample_weight=w)
        own = self.candidates_[best]
        action_names = own.action_names
        if action_names is not None and int(clf.classes_.max()) >= len(action_names):
            action_names = None
        return DecisionTree.from_sklearn(
            clf,
            feature_names=own.feature_names,
            action_names=action_names,
            layout=own.layout,
            metadata={"refit": {"max_leaf_nodes": max_leaf_nodes, "iteration": best,
                                "seed": int(self.seed)}},
        )

    def _capacities(self) -> list[Any]:
        if self.max_leaf_nodes == "auto":
            return list(check_capacity_grid(self.capacity_grid))
        return [self.max_leaf_nodes]

    def _draw(
        self,
        dataset: AggregatedDataset,
        weighting: str,
        seed: int,
        *,
        stage_of_row: NDArray[np.int64] | None = None,
        n_stages: int = 1,
        scenarios: Sequence[Any] = (None,),
        weights: NDArray[np.float64] | None = None,
    ) -> tuple[NDArray[np.float32], NDArray[np.int64], NDArray[np.float64] | None, Any]:
        """``D'``: the rows of D a tree is trained on, their sample weights, and the
        :class:`~msviper_gym.distill.sampling.Draw` (hold-out rows and per-stage counts)."""
        n = len(dataset)
        caps = [c for c in (self.sample_size, self.max_samples) if c is not None]
        rng = np.random.default_rng(seed)
        gap = dataset.gaps() if weighting != "none" else None
        gap_w = weights_from_gap(gap, n, float(self.weight_epsilon)) if gap is not None else None
        held = (
            holdout_mask(
                dataset,
                float(self.holdout_fraction),
                int(self.seed),
                [int(c.meta.get("iteration", k)) for k, c in enumerate(dataset)],
            )
            if self.holdout_fraction
            else np.zeros(n, dtype=bool)
        )
        draw = draw_training_set(
            stage_of_row=np.zeros(n, np.int64) if stage_of_row is None else stage_of_row,
            n_stages=n_stages,
            scenarios=list(scenarios),
            weights=weights,
            gap_weights=gap_w,
            held_out=held,
            n_draw=min(caps) if caps else None,
            resample=self.weight_application == "resample",
            rng=rng,
        )
        X, y, _ = dataset.take(draw.rows if draw.rows is not None else np.flatnonzero(~held))
        return X, y, draw.sample_weight, draw

    def _cart(self, seed: int, max_leaf_nodes: Any = None) -> Any:
        from sklearn.tree import DecisionTreeClassifier

        return DecisionTreeClassifier(
            criterion=self.criterion,
            max_depth=self.max_depth,
            min_samples_leaf=self.min_samples_leaf,
            max_leaf_nodes=max_leaf_nodes,
            ccp_alpha=self.ccp_alpha,
            random_state=seed,
        )

    def _trials(
        self,
        engine: RolloutEngine,
        tree: Any,
        trials: range,
        *,
        factory: Any,
        eval_scenarios: list[Any],
        eval_base: int,
        eval_steps: dict[Any, int],
        info: Any,
    ) -> list[dict[str, Any]]:
        """Run evaluation trials ``trials`` of a tree with the evaluation runner; trial ``k``
        runs in scenario ``eval_scenarios[k % S]`` with seed ``eval_base + k // S`` (S = number
        of scenarios, :func:`~msviper_gym.evaluation.round_robin`)."""
        return evaluate_trials(
            StudentActor(tree),
            factory,
            round_robin(eval_scenarios, eval_base, trials),
            max_steps=eval_steps,
            env_info=info,
            engine=engine,
            env_seed=eval_base,
        ).labelled_rows()

    def _select(
        self,
        engine: RolloutEngine,
        trees: list[Any],
        cache: dict[int, list[dict[str, Any]]],
        n_first: int,
        ctx: dict[str, Any],
    ) -> tuple[int, dict[str, Any]]:
        """Pick the candidate with the best mean episode reward (see ``selection``)."""

        def mean(t: int) -> float:
            return float(np.mean([tr["reward"] for tr in cache[t]]))

        alive = list(range(len(trees)))
        rounds = [
            {"trials": n_first, "candidates": list(alive), "mean_reward": [mean(t) for t in alive]}
        ]
        n = n_first
        if self.selection == "halving":
            while len(alive) > 1 and n < self.n_eval_episodes:
                order = sorted(alive, key=lambda t: (-mean(t), t))
                alive = sorted(order[: math.ceil(len(alive) / 2)])
                n_next = min(2 * n, int(self.n_eval_episodes))
                for t in alive:
                    cache[t] = cache[t][:n] + self._trials(
                        engine, trees[t], range(n, n_next), **ctx
                    )
                n = n_next
                rounds.append(
                    {
                        "trials": n,
                        "candidates": list(alive),
                        "mean_reward": [mean(t) for t in alive],
                    }
                )
        best = max(alive, key=lambda t: (mean(t), -t))
        return best, {
            "method": self.selection,
            "rounds": rounds,
            "best_index": best,
            "best_mean_reward": mean(best),
        }


@dataclass
class _EnvInfo:
    """What the distiller learns from probe envs before it starts."""

    spaces: tuple[Any, Any]
    horizons: dict[Any, int | None]
    action_names: list[str] | None
    feature_names: list[str] | None
    layout: list[dict[str, Any]] | None
    info: Any  # the rollouts.EnvInfo the evaluation runner reuses
    expert: Any = None  # the expert, adapted to the flat observations (adapt_expert)


def _probe_envs(
    factory: Any,
    scenarios: list[Any],
    expert: Expert,
    seed: int,
    feature_names: Sequence[str] | None = None,
) -> _EnvInfo:
    """Make one env per distinct scenario (:func:`~msviper_gym.rollouts.probe_env`): this checks
    every scenario name and the expert's spaces before any work, and reads each scenario's
    horizon; the first scenario's env gives the spaces, the feature layout and the action
    table."""
    info = probe_env(factory, list(dict.fromkeys(scenarios)), seed=seed)
    expert = adapt_expert(expert, info.observation_space)
    for obs_space, act_space in info.spaces.values():
        expert.check_spaces(obs_space, act_space)
    layout = info.layout
    if feature_names is not None:
        layout = feature_names_layout(
            feature_names, int(np.prod(info.observation_space.shape)), layout
        )
    return _EnvInfo(
        spaces=(info.observation_space, info.action_space),
        horizons=dict(info.horizons),
        action_names=info.action_names,
        feature_names=list(layout.names) if layout is not None else None,
        layout=layout.to_list() if layout is not None and hasattr(layout, "to_list") else None,
        info=info,
        expert=expert,
    )


def _to_tree(
    clf: Any,
    feature_names: list[str] | None,
    action_names: list[str] | None,
    layout: Any,
    metadata: dict[str, Any],
) -> Any:
    from msviper_gym.tree import DecisionTree

    if action_names is not None and int(clf.classes_.max()) >= len(action_names):
        action_names = None
    return DecisionTree.from_sklearn(
        clf,
        feature_names=feature_names,
        action_names=action_names,
        layout=layout,
        metadata=metadata,
    )
