"""The evaluation runner: run a policy on chosen seeds and keep one row per episode.

Every measurement of a policy in msviper-gym goes through :func:`evaluate_trials` (or its
one-scenario form :func:`evaluate`): the distiller's selection of the best tree, a fix's
before/after, the demo and the experiments, and the trajectories drawn in reports. One call

* runs one or several scenarios: a *trial* is one episode, ``(index, scenario, seed)``
  (:class:`Trial`); :func:`trials_of` makes them for one scenario and explicit seeds,
  :func:`round_robin` deals trial ``k`` to scenario ``k mod S`` with seed ``base + k // S``;
* runs them on a shared :class:`~msviper_gym.rollouts.RolloutEngine` (in-process, process or
  Ray backend; the results do not depend on which), one engine call per scenario and run of
  consecutive seeds;
* reads what it needs about the env from an :class:`~msviper_gym.rollouts.EnvInfo` (action
  table, horizon) given by the caller, or probes the env once;
* keeps, besides every episode's row (:func:`~msviper_gym.metrics.episode_metrics`), the
  recorded episodes themselves (actions, rewards, flags, executed ω; with ``record``, also the
  observations, the executed velocities and, where the env exposes its world, the positions),
  so nothing re-runs the same seeds to look at an episode;
* summarises the rows with :func:`~msviper_gym.metrics.summarize`, a pure function;
* keeps the per-episode ``info`` entries the env declares in ``metadata["episode_info_keys"]``
  (e.g. FindFollow-v0's ``following_share``; or those given as ``episode_info=``): each row
  gets the entry's value at the episode's last step, the summary its mean ``mean_<key>``.

Episode ``k`` of ``evaluate(..., n_episodes, seed)`` is reset with ``seed + k``, the same seeds
for every policy, so two policies meet the same situations. The metric definitions are in
:mod:`msviper_gym.metrics` (re-exported here).

We run our own loop (the rollout engine) rather than SB3's ``evaluate_policy``: it needs to
reseed every episode (``evaluate_policy`` seeds once and lets the VecEnv autoreset), to read
per-step ``info`` and actions of every episode (its callback sees them, but not reliably which
sub-env finished when), and to run on the process and Ray backends.
"""

from __future__ import annotations

from collections.abc import Iterable, Mapping, Sequence
from dataclasses import dataclass, field
from typing import Any

import numpy as np

from msviper_gym.errors import MsviperError, unknown_name_message
from msviper_gym.metrics import (
    DEFAULT_GAMMA,
    OSCILLATION_WINDOW,
    MetricError,
    angular_fractions,
    episode_metrics,
    linear_fractions,
    oscillation_mask,
    reversal_mask,
    summarize,
    vibration_features,
    vibration_of_states,
)
from msviper_gym.rollouts import (
    EnvInfo,
    Episode,
    RolloutEngine,
    StepRecording,
    as_actor,
    as_env_factory,
    probe_env,
    world_snapshot,
)

__all__ = [
    "OSCILLATION_WINDOW",
    "RECORDINGS",
    "EvaluationError",
    "EvaluationResult",
    "Trial",
    "angular_fractions",
    "declared_episode_info",
    "episode_metrics",
    "evaluate",
    "evaluate_trials",
    "measure",
    "measure_episodes",
    "oscillation_mask",
    "reversal_mask",
    "round_robin",
    "summarize",
    "trials_of",
]

#: What ``record=`` may ask for beyond actions, rewards, flags and executed ω.
RECORDINGS = ("obs", "velocity", "positions")


class EvaluationError(MsviperError, ValueError):
    """An evaluation that cannot run as asked (no trials, an unknown recording...)."""


# --------------------------------------------------------------------------- trials
@dataclass(frozen=True)
class Trial:
    """One episode to run: its position ``index`` in the evaluation, its scenario, its seed."""

    index: int
    scenario: str | None
    seed: int


def trials_of(scenario: str | None, seeds: Iterable[int]) -> list[Trial]:
    """Trial ``k`` runs ``scenario`` reset with ``seeds[k]``."""
    return [Trial(k, scenario, int(s)) for k, s in enumerate(seeds)]


def round_robin(
    scenarios: Sequence[str | None], base_seed: int, trials: Iterable[int]
) -> list[Trial]:
    """Trial ``k`` (for each ``k`` in ``trials``) runs ``scenarios[k % S]`` reset with
    ``base_seed + k // S`` (``S`` scenarios): the distiller's evaluation trials, so a prefix
    of the trials covers every scenario evenly."""
    scenarios = list(scenarios)
    if not scenarios:
        raise EvaluationError("round_robin needs at least one scenario")
    n = len(scenarios)
    return [Trial(int(k), scenarios[int(k) % n], int(base_seed) + int(k) // n) for k in trials]


# --------------------------------------------------------------------------- the result
@dataclass
class EvaluationResult:
    """What an evaluation measured.

    Attributes
    ----------
    episodes:
        One row per trial, in trial order (:func:`~msviper_gym.metrics.episode_metrics`:
        ``seed``, ``length``, ``reward``, ``success``, ``freezing``, ``oscillation``...).
    summary:
        :func:`~msviper_gym.metrics.summarize` of the rows (plus what the caller added).
    info:
        How it ran (scenario(s), seeds, step cap, actor).
    trials:
        The :class:`Trial` of each row.
    recordings:
        The recorded :class:`~msviper_gym.rollouts.Episode` of each row (``index`` = the
        trial's index); ``extra`` holds what ``record`` asked for.
    """

    episodes: list[dict[str, Any]]
    summary: dict[str, Any]
    info: dict[str, Any] = field(default_factory=dict)
    trials: list[Trial] = field(default_factory=list)
    recordings: list[Episode] = field(default_factory=list, repr=False)

    def to_dict(self) -> dict[str, Any]:
        """JSON-ready form (the rows, not the recordings)."""
        return {"info": self.info, "summary": self.summary, "episodes": self.episodes}

    @property
    def returns(self) -> list[float]:
        """Episode rewards in episode order."""
        return [e["reward"] for e in self.episodes]

    def labelled_rows(self) -> list[dict[str, Any]]:
        """The rows with their trial's ``trial`` (index) and ``scenario`` added (new dicts)."""
        return [
            {**row, "trial": t.index, "scenario": t.scenario}
            for row, t in zip(self.episodes, self.trials, strict=True)
        ]

    def rows(self, scenario: Any = ..., **where: Any) -> list[dict[str, Any]]:
        """The rows of ``scenario`` (all when omitted) whose values equal ``where``'s, e.g.
        ``rows(freezing=True)``."""
        return [row for row, _ in self._select(scenario, where)]

    def recording(self, seed: int, scenario: Any = ...) -> Episode:
        """The recorded episode reset with ``seed`` (in ``scenario`` when several ran it)."""
        for _row, ep in self._select(scenario, {"seed": int(seed)}):
            return ep
        raise EvaluationError(
            f"no episode with seed {seed}"
            + ("" if scenario is ... else f" in scenario {scenario!r}")
            + f"; the evaluation ran seeds {sorted({t.seed for t in self.trials})[:10]}"
        )

    def first(self, flag: str, default: Any = None, scenario: Any = ...) -> Any:
        """The seed of the first episode whose row has a true ``flag`` (e.g. ``"freezing"``),
        else ``default``."""
        for row, _ in self._select(scenario, {}):
            if row.get(flag):
                return row["seed"]
        return default

    def by_scenario(self) -> dict[Any, dict[str, Any]]:
        """:func:`~msviper_gym.metrics.summarize` of each scenario's rows."""
        groups: dict[Any, list[dict[str, Any]]] = {}
        for row, t in zip(self.episodes, self.trials, strict=True):
            groups.setdefault(t.scenario, []).append(row)
        keys = self.info.get("episode_info", ())
        return {sc: summarize(rows, keys) for sc, rows in groups.items()}

    def _select(self, scenario: Any, where: Mapping[str, Any]) -> list[tuple[dict, Episode]]:
        out = []
        for i, row in enumerate(self.episodes):
            if scenario is not ... and self.trials[i].scenario != scenario:
                continue
            if all(row.get(k) == v for k, v in where.items()):
                out.append((row, self.recordings[i] if self.recordings else None))
        return out


# --------------------------------------------------------------------------- the runner
def _check_record(record: Iterable[str], snapshot: Any) -> frozenset[str]:
    asked = frozenset(record)
    for name in sorted(asked):
        if name not in RECORDINGS:
            raise EvaluationError(unknown_name_message("recording", name, RECORDINGS))
    if "positions" in asked and snapshot is not None:
        raise EvaluationError(
            "record='positions' takes the env's world snapshot; give it or snapshot=, not both"
        )
    return asked


def _consecutive(trials: list[Trial], positions: list[int]) -> list[list[tuple[int, Trial]]]:
    """Split a scenario's trials (at ``positions`` of the call) into runs of consecutive seeds
    (one engine call each)."""
    runs: list[list[tuple[int, Trial]]] = []
    for i in positions:
        t = trials[i]
        if runs and t.seed == runs[-1][-1][1].seed + 1:
            runs[-1].append((i, t))
        else:
            runs.append([(i, t)])
    return runs


def _positions(ep: Episode) -> None:
    """Turn an episode's world snapshots into ``positions``/``ped_positions``/``goal``/``room``
(and ``target``/``frame_extent``/``heights`` where the env's snapshot gives them)."""
    snaps = ep.extra.pop("snapshots", None)
    if not snaps or snaps[0] is None:
        return
    ep.extra["positions"] = np.stack([s["robot"] for s in snaps])
    peds = [s["peds"] for s in snaps]
    if peds[0] is not None:
        same = len({p.shape for p in peds}) == 1
        ep.extra["ped_positions"] = np.stack(peds) if same else peds
    ep.extra["goal"] = snaps[0]["goal"]
    ep.extra["room"] = snaps[0]["room"]
    for key in _EPISODE_SNAPSHOT_KEYS:  # what an env's own world_snapshot() may add
        if snaps[0].get(key) is not None:
            ep.extra[key] = snaps[0][key]


#: Optional keys of a world snapshot kept from the reset's (see
#: :func:`~msviper_gym.rollouts.world_snapshot`).
_EPISODE_SNAPSHOT_KEYS = ("target", "frame_extent", "heights")


def declared_episode_info(
    make_env: Any, scenario: str | None = None, seed: int = 0
) -> tuple[str, ...]:
    """The per-episode ``info`` keys an env declares in ``metadata["episode_info_keys"]``
    (entries that measure the whole episode so far, e.g. a share of its steps); ``()`` when it
    declares none. A shortcut for ``probe_env(make_env, scenario).episode_info_keys``: callers
    that already hold an :class:`EnvInfo` read it there instead of building another env."""
    return probe_env(make_env, scenario, seed=int(seed)).episode_info_keys


def evaluate_trials(
    policy: Any,
    make_env: Any,
    trials: Sequence[Trial],
    *,
    max_steps: int | Mapping[Any, int] | None = None,
    env_info: EnvInfo | None = None,
    engine: RolloutEngine | None = None,
    backend: str = "inprocess",
    n_workers: int | None = None,
    env_seed: int | None = None,
    record: Iterable[str] = (),
    info_keys: Sequence[str] = (),
    episode_info: Sequence[str] | None = None,
    snapshot: Any = None,
) -> EvaluationResult:
    """Run ``policy`` once per trial and measure every episode: THE evaluation runner.

    Parameters
    ----------
    policy:
        A TreePolicy or DecisionTree, an expert (SB3 model, callable), or an Actor.
    make_env:
        An env id or a factory ``make_env(scenario, seed) -> Env``.
    trials:
        What to run (:func:`trials_of`, :func:`round_robin`); rows come back in this order.
    max_steps:
        Step cap per episode: one number, or one per scenario; default: each scenario's
        horizon (``max_episode_steps``), else 1000.
    env_info:
        What :func:`~msviper_gym.rollouts.probe_env` read about the env (it must have probed
        every scenario of ``trials`` unless ``max_steps`` gives each a cap); default: probe
        the trials' scenarios now (one env each).
    engine, backend, n_workers:
        A running :class:`~msviper_gym.rollouts.RolloutEngine` to share, else one made
        (and closed) for this call with ``backend`` and ``n_workers``.
    env_seed:
        What the factory receives (default: the first trial's seed).
    record:
        Any of :data:`RECORDINGS`: ``"obs"`` (the observations, ``Episode.obs``),
        ``"velocity"`` (``info["executed_velocity"]`` per step, ``extra["velocity"]``),
        ``"positions"`` (where the env exposes ``unwrapped.world``:
        ``extra["positions"]`` the ``(n + 1, 3)`` robot poses, ``extra["ped_positions"]``,
        ``extra["goal"]``, ``extra["room"]``; those episodes run one env at a time).
    info_keys:
        ``info`` entries to keep per step (``extra["info"][key]``).
    episode_info:
        Per-episode ``info`` entries to put in every row (their value at the episode's last
        step; ``None`` where the env did not report it) and in the summary as
        ``mean_<key>``; default: the keys the env declares
        (``env_info.episode_info_keys``). They are also kept per step like ``info_keys``.
    snapshot:
        A picklable ``snapshot(env)`` called after reset and every step
        (``extra["snapshots"]``; episodes then run one env at a time).
    """
    trials = list(trials)
    if not trials:
        raise EvaluationError("no trials to run (give at least one)")
    asked = _check_record(record, snapshot)
    factory = as_env_factory(make_env)
    actor = as_actor(policy)
    scenarios = list(dict.fromkeys(t.scenario for t in trials))
    first_seed = int(env_seed if env_seed is not None else trials[0].seed)
    per_scenario = isinstance(max_steps, Mapping)
    if env_info is None:
        env_info = probe_env(factory, scenarios, seed=first_seed)
    if per_scenario:
        missing = [sc for sc in scenarios if sc not in max_steps]  # type: ignore[operator]
        if missing:
            raise EvaluationError(
                f"max_steps gives no step cap for scenario {missing[0]!r}; it has "
                f"{list(max_steps)}"  # type: ignore[arg-type]
            )
        steps = {sc: int(max_steps[sc]) for sc in scenarios}  # type: ignore[index]
    else:
        steps = {sc: env_info.max_steps(sc, max_steps) for sc in scenarios}  # type: ignore[arg-type]
    angular = angular_fractions(env_info.action_table)
    linear = linear_fractions(env_info.action_table)
    if episode_info is None:
        episode_info = env_info.episode_info_keys
    episode_info = tuple(episode_info)
    extra = StepRecording(
        velocity="velocity" in asked,
        info_keys=tuple(dict.fromkeys((*info_keys, *episode_info))),
        snapshot=world_snapshot if "positions" in asked else snapshot,
    )
    recorded: dict[int, Episode] = {}
    own = engine is None
    engine = engine or RolloutEngine(backend, n_workers)
    try:
        for sc in scenarios:
            mine = [i for i, t in enumerate(trials) if t.scenario == sc]
            for run in _consecutive(trials, mine):
                episodes = engine.run(
                    actor,
                    factory,
                    sc,
                    [t.seed for _, t in run],
                    steps[sc],
                    env_seed=first_seed,
                    record_obs="obs" in asked,
                    extra=extra if extra.any else None,
                )
                for (i, t), ep in zip(run, episodes, strict=True):
                    ep.index = t.index
                    recorded[i] = ep
    finally:
        if own:
            engine.close()
    recordings = [recorded[i] for i in range(len(trials))]
    if "positions" in asked:
        for ep in recordings:
            _positions(ep)
    rows = [episode_metrics(ep, angular, linear, episode_info) for ep in recordings]
    info = {
        "scenarios": scenarios,
        "n_trials": len(trials),
        "max_steps": steps,
        "env_seed": first_seed,
        "actor": actor.name,
    }
    if episode_info:
        info["episode_info"] = list(episode_info)
    return EvaluationResult(rows, summarize(rows, episode_info), info, trials, recordings)


def evaluate(
    policy: Any,
    make_env: Any,
    scenario: str | None = None,
    n_episodes: int | None = None,
    seed: int = 0,
    *,
    max_steps: int | None = None,
    backend: str = "inprocess",
    n_workers: int | None = None,
    engine: RolloutEngine | None = None,
    seeds: Sequence[int] | None = None,
    env_info: EnvInfo | None = None,
    record: Iterable[str] = (),
    info_keys: Sequence[str] = (),
    episode_info: Sequence[str] | None = None,
) -> EvaluationResult:
    """Run ``policy`` for ``n_episodes`` episodes in ``scenario`` and measure them.

    Parameters
    ----------
    policy:
        A TreePolicy or DecisionTree, an expert (SB3 model, callable), or an Actor.
    make_env:
        An env id or a factory ``make_env(scenario, seed) -> Env``.
    n_episodes, seed:
        Episode ``k`` is reset with ``seed + k`` (``n_episodes`` default 10).
    seeds:
        Explicit seeds instead (one episode each, in this order; ``n_episodes``, if given,
        must be their number).
    max_steps:
        Step cap per episode; default: the env's ``max_episode_steps``, else 1000.
    backend, n_workers, engine:
        As for :func:`msviper_gym.rollouts.collect`.
    env_info, record, info_keys, episode_info:
        As for :func:`evaluate_trials`.
    """
    if seeds is not None:
        seeds = [int(s) for s in seeds]
        if n_episodes is not None and n_episodes != len(seeds):
            raise EvaluationError(
                f"n_episodes={n_episodes} disagrees with the {len(seeds)} seeds given"
            )
        if not seeds:
            raise EvaluationError("seeds is empty; give at least one seed")
        n_episodes = len(seeds)
    else:
        n_episodes = 10 if n_episodes is None else n_episodes
        if n_episodes < 1:
            raise EvaluationError(f"n_episodes must be >= 1, got {n_episodes}")
        seeds = [int(seed) + k for k in range(n_episodes)]
    result = evaluate_trials(
        policy,
        make_env,
        trials_of(scenario, seeds),
        max_steps=max_steps,
        env_info=env_info,
        engine=engine,
        backend=backend,
        n_workers=n_workers,
        record=record,
        info_keys=info_keys,
        episode_info=episode_info,
    )
    result.info = {
        "scenario": scenario,
        "seed": seeds[0],
        "max_steps": result.info["max_steps"][scenario],
        "actor": result.info["actor"],
        **({"episode_info": result.info["episode_info"]} if "episode_info" in result.info else {}),
    }
    return result


# --------------------------------------------------------------------------- target metrics
def measure_episodes(
    policy: Any,
    make_env: Any,
    scenario: str | None = None,
    n_episodes: int = 10,
    seed: int = 0,
    *,
    layout: Any = None,
    gamma: float = DEFAULT_GAMMA,
    max_steps: int | None = None,
    seeds: Sequence[int] | None = None,
    env_info: EnvInfo | None = None,
    engine: RolloutEngine | None = None,
) -> EvaluationResult:
    """:func:`evaluate`, with every metric of :data:`~msviper_gym.metrics.TARGET_METRICS` in
    the summary: ``vibration`` (mean V_b over all steps, ``None`` unless ``layout`` has
    roll/pitch-rate features; observations are then recorded) and ``seeds`` are added; each
    row gets its episode's mean ``vibration`` when it is measured."""
    from msviper_gym.layout import FeatureLookupError

    if seeds is None and n_episodes < 1:
        raise MetricError(f"n_episodes must be >= 1, got {n_episodes}")
    features = None
    if layout is not None:
        try:
            features = vibration_features(layout)
        except FeatureLookupError:
            features = None
    result = evaluate(
        policy,
        make_env,
        scenario,
        None if seeds is not None else n_episodes,
        seed,
        max_steps=max_steps,
        seeds=seeds,
        env_info=env_info,
        engine=engine,
        record=("obs",) if features is not None else (),
    )
    summary = dict(result.summary)
    summary["vibration"] = None
    if features is not None:
        per_step = []
        for row, ep in zip(result.episodes, result.recordings, strict=True):
            if not ep.length:
                continue
            v = vibration_of_states(np.asarray(ep.obs).reshape(ep.length, -1), features, gamma)
            row["vibration"] = float(v.mean())
            per_step.append(v)
        summary["vibration"] = float(np.concatenate(per_step).mean()) if per_step else None
    summary["seeds"] = [t.seed for t in result.trials]
    result.summary = summary
    return result


def measure(
    policy: Any,
    make_env: Any,
    scenario: str | None = None,
    n_episodes: int = 10,
    seed: int = 0,
    *,
    layout: Any = None,
    gamma: float = DEFAULT_GAMMA,
    max_steps: int | None = None,
    seeds: Sequence[int] | None = None,
    env_info: EnvInfo | None = None,
    engine: RolloutEngine | None = None,
) -> dict[str, Any]:
    """Run ``policy`` for ``n_episodes`` episodes (reset with ``seed + k``) and report every
    metric of :data:`~msviper_gym.metrics.TARGET_METRICS` (``None`` where the env does not
    support it): the summary of :func:`measure_episodes` (which also keeps the rows)."""
    return measure_episodes(
        policy,
        make_env,
        scenario,
        n_episodes,
        seed,
        layout=layout,
        gamma=gamma,
        max_steps=max_steps,
        seeds=seeds,
        env_info=env_info,
        engine=engine,
    ).summary
