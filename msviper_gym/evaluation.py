"""Episode metrics of a navigation policy: reward, success, collision, freezing, oscillation.

:func:`evaluate` runs ``n_episodes`` episodes (episode ``k`` reset with ``seed + k``, the same
seeds for every policy, so two policies meet the same situations) and returns per-episode and
summary metrics (as the authors' public env defines them):

* **reward per timestep**: total reward / total steps over all episodes (Table I's measure);
* **success / collision / timeout**: the env's ``info`` flags (``is_success``, ``collision``,
  ``timeout``) at the end of the episode; timeout falls back to truncation when the env has no
  ``timeout`` flag;
* **freezing**: an episode that timed out without success or collision;
* **oscillation**: a 5-action window oscillates when its first two turns agree, its last two
  agree, and the two pairs are non-zero and of opposite sign; the rate is the share of timesteps
  inside an oscillating window. Turns are the angular fractions of the env's ``action_table``;
  without one the metric is ``None``;
* **mean |Δω|**: mean absolute change of angular velocity between steps, from the env's
  ``info["executed_velocity"]`` when it reports it, else from the action table's fractions;
* **episode time**: steps × ``dt`` (seconds) when the env has ``dt``, else steps.

We run our own loop (the rollout engine) rather than SB3's ``evaluate_policy``: it needs to
reseed every episode (``evaluate_policy`` seeds once and lets the VecEnv autoreset), to read
per-step ``info`` and actions of every episode (its callback sees them, but not reliably which
sub-env finished when), and to run on the process and Ray backends.
"""

from __future__ import annotations

from dataclasses import dataclass, field
from typing import Any

import numpy as np
from numpy.typing import NDArray

from msviper_gym.rollouts import (
    Episode,
    RolloutEngine,
    as_actor,
    as_env_factory,
    env_attr,
    env_horizon,
)

__all__ = [
    "EvaluationResult",
    "angular_fractions",
    "episode_metrics",
    "evaluate",
    "oscillation_mask",
    "summarize",
]

OSCILLATION_WINDOW = 5
_DEFAULT_MAX_STEPS = 1000


def oscillation_mask(angular: NDArray[Any]) -> NDArray[np.bool_]:
    """Mark the timesteps inside oscillating 5-action windows.

    Window ``t..t+4`` oscillates when ``sign(w[t]) == sign(w[t+1]) != 0``,
    ``sign(w[t+3]) == sign(w[t+4]) != 0`` and ``sign(w[t]) == -sign(w[t+3])``; every step of
    such a window is marked.
    """
    w = np.sign(np.asarray(angular, dtype=np.float64))
    n = w.shape[0]
    mask = np.zeros(n, dtype=bool)
    if n < OSCILLATION_WINDOW:
        return mask
    a, b, d, e = w[:-4], w[1:-3], w[3:-1], w[4:]
    hits = (a != 0) & (a == b) & (d != 0) & (d == e) & (a == -d)
    for start in np.flatnonzero(hits):
        mask[start : start + OSCILLATION_WINDOW] = True
    return mask


def angular_fractions(action_table: Any) -> NDArray[np.float64] | None:
    """Angular speed fraction per action id from an env's ``action_table`` (``None`` if absent).

    Accepts an :class:`~msviper_gym.actions.ActionTable` or an ``(n, 2)`` (linear, angular)
    array.
    """
    if action_table is None:
        return None
    fractions = getattr(action_table, "fractions", action_table)
    arr = np.asarray(fractions, dtype=np.float64)
    if arr.ndim != 2 or arr.shape[1] < 2:
        return None
    return arr[:, 1]


def episode_metrics(episode: Episode, angular: NDArray[np.float64] | None = None) -> dict[str, Any]:
    """Metrics of one episode (see the module docstring); ``angular`` is per action id."""
    n = episode.length
    success = bool(episode.success) if episode.success is not None else None
    collision = bool(episode.collision) if episode.collision is not None else None
    timeout = episode.timed_out
    out: dict[str, Any] = {
        "seed": episode.seed,
        "length": n,
        "reward": episode.total_reward,
        "reward_per_timestep": episode.total_reward / n if n else 0.0,
        "success": success,
        "collision": collision,
        "timeout": timeout,
        "freezing": bool(timeout and not success and not collision)
        if success is not None
        else None,
        "episode_time": n * episode.dt if episode.dt is not None else float(n),
        "time_unit": "s" if episode.dt is not None else "steps",
        "oscillation": None,
        "oscillating_steps": None,
        "mean_abs_delta_omega": None,
    }
    turns = None
    if angular is not None and n and episode.actions.max() < angular.shape[0]:
        turns = angular[episode.actions]
        mask = oscillation_mask(turns)
        out["oscillating_steps"] = int(mask.sum())
        out["oscillation"] = float(mask.mean())
    omega = episode.omega if episode.omega is not None else turns
    if omega is not None and len(omega) >= 2:
        out["mean_abs_delta_omega"] = float(np.abs(np.diff(omega)).mean())
    return out


def _rate(values: list[Any]) -> float | None:
    known = [bool(v) for v in values if v is not None]
    return float(np.mean(known)) if known else None


def summarize(per_episode: list[dict[str, Any]]) -> dict[str, Any]:
    """Summary metrics over episodes (rates are ``None`` when no episode reported the flag)."""
    if not per_episode:
        return {"n_episodes": 0}
    lengths = np.array([e["length"] for e in per_episode], dtype=np.float64)
    rewards = np.array([e["reward"] for e in per_episode], dtype=np.float64)
    osc_steps = [e["oscillating_steps"] for e in per_episode]
    domega = [
        e["mean_abs_delta_omega"] for e in per_episode if e["mean_abs_delta_omega"] is not None
    ]
    return {
        "n_episodes": len(per_episode),
        "total_steps": int(lengths.sum()),
        "reward_per_timestep": float(rewards.sum() / lengths.sum()) if lengths.sum() else 0.0,
        "mean_reward": float(rewards.mean()),
        "std_reward": float(rewards.std()),
        "mean_length": float(lengths.mean()),
        "success_rate": _rate([e["success"] for e in per_episode]),
        "collision_rate": _rate([e["collision"] for e in per_episode]),
        "timeout_rate": _rate([e["timeout"] for e in per_episode]),
        "freezing_rate": _rate([e["freezing"] for e in per_episode]),
        "mean_episode_time": float(np.mean([e["episode_time"] for e in per_episode])),
        "time_unit": per_episode[0]["time_unit"],
        "oscillation_rate": (
            float(sum(osc_steps) / lengths.sum())
            if None not in osc_steps and lengths.sum()
            else None
        ),
        "oscillating_episode_rate": (
            float(np.mean([s > 0 for s in osc_steps])) if None not in osc_steps else None
        ),
        "mean_abs_delta_omega": float(np.mean(domega)) if domega else None,
    }


@dataclass
class EvaluationResult:
    """Per-episode metrics (``episodes``) and their summary (``summary``)."""

    episodes: list[dict[str, Any]]
    summary: dict[str, Any]
    info: dict[str, Any] = field(default_factory=dict)

    def to_dict(self) -> dict[str, Any]:
        """JSON-ready form."""
        return {"info": self.info, "summary": self.summary, "episodes": self.episodes}

    @property
    def returns(self) -> list[float]:
        """Episode rewards in episode order."""
        return [e["reward"] for e in self.episodes]


def evaluate(
    policy: Any,
    make_env: Any,
    scenario: str | None = None,
    n_episodes: int = 10,
    seed: int = 0,
    *,
    max_steps: int | None = None,
    backend: str = "inprocess",
    n_workers: int | None = None,
    engine: RolloutEngine | None = None,
) -> EvaluationResult:
    """Run ``policy`` for ``n_episodes`` episodes in ``scenario`` and measure them.

    Parameters
    ----------
    policy:
        A TreePolicy or DecisionTree, an expert (SB3 model, callable), or an Actor.
    make_env:
        An env id or a factory ``make_env(scenario, seed) -> Env``.
    seed:
        Episode ``k`` is reset with ``seed + k``.
    max_steps:
        Step cap per episode; default: the env's ``max_episode_steps``, else 1000.
    backend, n_workers, engine:
        As for :func:`msviper_gym.rollouts.collect`.
    """
    if n_episodes < 1:
        raise ValueError(f"n_episodes must be >= 1, got {n_episodes}")
    factory = as_env_factory(make_env)
    actor = as_actor(policy)
    probe = factory(scenario, int(seed))
    try:
        horizon = env_horizon(probe)
        angular = angular_fractions(env_attr(probe, "action_table"))
    finally:
        probe.close()
    steps = int(max_steps or horizon or _DEFAULT_MAX_STEPS)
    own = engine is None
    engine = engine or RolloutEngine(backend, n_workers)
    try:
        seeds = [int(seed) + k for k in range(n_episodes)]
        episodes = engine.run(
            actor, factory, scenario, seeds, steps, env_seed=int(seed), record_obs=False
        )
    finally:
        if own:
            engine.close()
    per_episode = [episode_metrics(ep, angular) for ep in episodes]
    info = {"scenario": scenario, "seed": int(seed), "max_steps": steps, "actor": actor.name}
    return EvaluationResult(per_episode, summarize(per_episode), info)
