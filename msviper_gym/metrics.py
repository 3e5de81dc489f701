"""Pure metric functions: per-episode metrics and their summary, oscillation and freezing,
vibration, and the paper's tree-modification efficiencies.

Nothing here runs an episode: every function takes recorded episodes (or their per-episode
rows) and returns numbers. :mod:`msviper_gym.evaluation` runs the episodes.

Per episode (:func:`episode_metrics`, from the authors' public env) and over episodes
(:func:`summarize`):

* **reward per timestep**: total reward / total steps over all episodes (Table I's measure);
* **success / collision / timeout**: the env's ``info`` flags (``is_success``, ``collision``,
  ``timeout``) at the end of the episode; timeout falls back to truncation when the env has no
  ``timeout`` flag;
* **freezing**: an episode that timed out without success or collision;
* **oscillation**: a 5-action window oscillates when its first two turns agree, its last two
  agree, and the two pairs are non-zero and of opposite sign (:func:`oscillation_mask`); the
  rate is the share of timesteps inside an oscillating window. Turns are the angular fractions
  of the env's ``action_table`` (:func:`angular_fractions`); without one the metric is
  ``None``;
* **mean |Δω|**: mean absolute change of angular velocity between steps, from the env's
  ``info["executed_velocity"]`` when it reports it, else from the action table's fractions;
* **reversal oscillation** (ours; :func:`reversal_mask`): turning *back and forth*. A step
  reverses the turn when its turn and the previous turn (steps turning slower than
  :data:`TURN_DEAD_BAND` x ω_max are not turns) have opposite signs and
  ``|ω_t − ω_prev| ≥`` :data:`REVERSAL_MIN_DELTA` x ω_max; the steps from the turn before a
  reversal to the :data:`REVERSAL_COUNT`-th reversal oscillate when that span fits in
  :data:`REVERSAL_WINDOW` steps. Turns are the action table's angular fractions (ω / ω_max);
* **stall** (ours; :func:`stall_mask`): no translation for :data:`STALL_SECONDS` seconds,
  i.e. a run of at least ``STALL_SECONDS / dt`` consecutive steps whose linear speed is below
  :data:`STALL_DEAD_BAND` x v_max (the action table's linear fractions); an episode stalls
  when it has such a run, whatever its outcome;
* **episode time**: steps × ``dt`` (seconds) when the env has ``dt``, else steps;
* **per-episode info** (:func:`episode_info_values`): an ``info`` entry that measures the
  whole episode so far (an env declares such keys in ``metadata["episode_info_keys"]``, e.g.
  FindFollow-v0's ``following_share``) goes in the row as its value at the episode's last step
  and in the summary as ``mean_<key>``, the mean over the episodes that reported it.

Why the reversal rule. The 5-action sign rule (:func:`oscillation_mask`, the authors' public
env) counts any two-and-two change of turn sign, so gentle corrections (ω = ±0.4 ω_max =
±0.6 rad/s, 0.06 rad of heading per 0.1 s step) count as oscillation, while strict left-right
alternation (L, R, L, R: the sharpest back-and-forth) never matches it; and since Algorithm 5's
reduced actions keep their turn direction, no slowing can lower it. The reversal rule reads
magnitudes: on the Indoor robot (dt = 0.1 s, ω_max = 1.5 rad/s, turns of 0, ±0.4 and ±1.0
ω_max) a reversal needs ``|Δω| ≥ 1.0 ω_max = 1.5 rad/s``, which every reversal involving a
full-speed turn has (1.4 or 2.0 ω_max) and a gentle-to-gentle one (0.8 ω_max) has not; two
reversals (there and back again: one reversal is a single correction) within 10 steps (1 s,
at most ±0.75 rad of heading swing at full speed) make an oscillation. The stall rule's 3 s
is 30 steps: far longer than a pause to let a pedestrian pass (a person at ~1 m/s clears the
robot's 0.4 m width in well under a second) and under a tenth of an episode's horizon.

The target metrics of the behaviour fixes:

* **freezing rate**: share of trials (episodes) that time out without success or collision;
  ``× 100`` gives the paper's "% of trials where freezing occurs";
* **oscillation**, two measures (§IV-C): the share of timesteps inside oscillating action
  sequences (the authors' 5-action rule) and the mean ``|ω_t − ω_{t−1}|``; beside them the
  share of timesteps inside reversal oscillation (``reversal_oscillation_rate``), which, unlike
  the sign rule, falls when a turn is slowed;
* **vibration** ``V_b = Σ_{k=0}^{3} γ^k (|ω_r,t−k| + |ω_p,t−k|)`` from roll and pitch rates;
* **efficiencies** (§V "efficiency metrics"): with ``M1``, ``M2`` the target metric before and
  after modification, ``N+`` the nodes added, removed or changed and ``N1`` the nodes before,
  ``e_O = (|M2 − M1| / M1) / N+`` and ``e_R = (|M2 − M1| / M1) / (N+ / N1)``.

Roll and pitch rates in a feature layout
----------------------------------------
The vibration fixes and :func:`vibration_of_states` find ``ω_r`` and ``ω_p`` through the layout:
features of group ``"imu"`` named ``roll_rate`` and ``pitch_rate`` (rad/s), one per time lag,
with the lag in the record's ``lag`` field and, from lag 1 on, a ``[l{k}]`` suffix — exactly
what ``FeatureLayout.from_names(["roll_rate", "pitch_rate"], "imu").stacked(4)`` builds
(``roll_rate``, ``pitch_rate``, ``roll_rate[l1]`` … ``pitch_rate[l3]``). A name's quantity is
the part before ``[``; a record without ``lag`` takes the lag from the suffix, else 0. Other
names can be passed (``roll=``/``pitch=``), e.g. for a third-party env.
"""

from __future__ import annotations

import re
from collections.abc import Iterable, Sequence
from dataclasses import dataclass
from typing import TYPE_CHECKING, Any

import numpy as np
from numpy.typing import ArrayLike, NDArray

from msviper_gym.errors import MsviperError
from msviper_gym.layout import FeatureLayout, FeatureLookupError

if TYPE_CHECKING:
    from msviper_gym.rollouts import Episode

__all__ = [
    "DEFAULT_GAMMA",
    "OSCILLATION_WINDOW",
    "PITCH_NAMES",
    "REVERSAL_COUNT",
    "REVERSAL_MIN_DELTA",
    "REVERSAL_WINDOW",
    "ROLL_NAMES",
    "STALL_DEAD_BAND",
    "STALL_SECONDS",
    "TARGET_METRICS",
    "TURN_DEAD_BAND",
    "MetricError",
    "VibrationFeatures",
    "angular_fractions",
    "efficiency",
    "episode_info_values",
    "episode_metrics",
    "episode_vibration",
    "freezing_rate",
    "linear_fractions",
    "mean_abs_delta_omega",
    "objective_efficiency",
    "oscillation_mask",
    "oscillation_rate",
    "relative_efficiency",
    "reversal_mask",
    "reversal_oscillation_rate",
    "reversal_steps",
    "stall_mask",
    "stall_rate",
    "summarize",
    "vibration_features",
    "vibration_of_states",
    "vibration_series",
]

#: Length of the action window of the oscillation rule.
OSCILLATION_WINDOW = 5
#: Reversal oscillation: a reversal changes ω by at least this fraction of ω_max.
REVERSAL_MIN_DELTA = 1.0
#: Reversal oscillation: this many reversals ...
REVERSAL_COUNT = 2
#: ... spanning at most this many steps (with the turn before the first).
REVERSAL_WINDOW = 10
#: Turns slower than this fraction of ω_max are no turn (neither side of a reversal).
TURN_DEAD_BAND = 0.05
#: Stall: no translation for this many seconds.
STALL_SECONDS = 3.0
#: Stall: linear speeds below this fraction of v_max are no translation.
STALL_DEAD_BAND = 0.05
#: The discount of the vibration measure when none is given.
DEFAULT_GAMMA = 0.9
#: Names (before any ``[l{k}]`` suffix) of roll-rate and pitch-rate features.
ROLL_NAMES: tuple[str, ...] = ("roll_rate",)
PITCH_NAMES: tuple[str, ...] = ("pitch_rate",)
#: What :func:`msviper_gym.evaluation.measure` reports, and what a detector's ``target_metric`` may name.
TARGET_METRICS = (
    "freezing_rate",
    "oscillation_rate",
    "mean_abs_delta_omega",
    "reversal_oscillation_rate",
    "stall_rate",
    "vibration",
    "collision_rate",
    "success_rate",
    "timeout_rate",
)


class MetricError(MsviperError, ValueError):
    """A metric that cannot be computed from what was given (e.g. ``M1 = 0`` in ``e_O``)."""


# --------------------------------------------------------------------------- per episode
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


def reversal_steps(
    omega: ArrayLike,
    max_angular: float = 1.0,
    *,
    min_delta: float = REVERSAL_MIN_DELTA,
    dead_band: float = TURN_DEAD_BAND,
) -> tuple[NDArray[np.int64], NDArray[np.int64]]:
    """The turn reversals of an angular-velocity sequence: ``(steps, previous)``.

    Step ``t`` is a reversal when it turns (``|ω_t| > dead_band x max_angular``), the previous
    turning step ``p`` (steps that do not turn are skipped) turns the other way, and
    ``|ω_t − ω_p| ≥ min_delta x max_angular``; ``previous[i]`` is that ``p``. ``omega`` in
    any unit, ``max_angular`` in the same (1.0 for fractions of ω_max).
    """
    w = np.asarray(omega, dtype=np.float64).reshape(-1)
    _check_positive(max_angular=max_angular, min_delta=min_delta)
    if dead_band < 0:
        raise MetricError(f"dead_band must be >= 0, got {dead_band}")
    turning = np.flatnonzero(np.abs(w) > dead_band * max_angular)
    if turning.shape[0] < 2:
        empty = np.zeros(0, dtype=np.int64)
        return empty, empty
    cur, prev = turning[1:], turning[:-1]
    rev = (np.sign(w[cur]) == -np.sign(w[prev])) & (
        np.abs(w[cur] - w[prev]) >= min_delta * max_angular - 1e-12
    )
    return cur[rev].astype(np.int64), prev[rev].astype(np.int64)


def reversal_mask(
    omega: ArrayLike,
    max_angular: float = 1.0,
    *,
    min_delta: float = REVERSAL_MIN_DELTA,
    reversals: int = REVERSAL_COUNT,
    window: int = REVERSAL_WINDOW,
    dead_band: float = TURN_DEAD_BAND,
) -> NDArray[np.bool_]:
    """Mark the steps of an episode that turn back and forth (reversal oscillation).

    With the reversals of :func:`reversal_steps`, every run of ``reversals`` consecutive
    reversals whose span (from the turn before the first to the last) is at most ``window``
    steps marks that span. The defaults are the documented rule (module docstring): two
    reversals of at least ω_max within 10 steps. Strict alternation of full turns is marked,
    same-sign turns of any size never, ±0.4 ω_max alternation not with ``min_delta = 1``.
    """
    w = np.asarray(omega, dtype=np.float64).reshape(-1)
    if isinstance(reversals, bool) or not isinstance(reversals, int | np.integer) or reversals < 1:
        raise MetricError(f"reversals must be an integer >= 1, got {reversals!r}")
    if isinstance(window, bool) or not isinstance(window, int | np.integer) or window < 2:
        raise MetricError(f"window must be an integer >= 2 (steps), got {window!r}")
    steps, previous = reversal_steps(w, max_angular, min_delta=min_delta, dead_band=dead_band)
    mask = np.zeros(w.shape[0], dtype=bool)
    k = int(reversals)
    for i in range(steps.shape[0] - k + 1):
        start, end = int(previous[i]), int(steps[i + k - 1])
        if end - start + 1 <= window:
            mask[start : end + 1] = True
    return mask


def stall_mask(
    linear: ArrayLike,
    dt: float,
    max_linear: float = 1.0,
    *,
    seconds: float = STALL_SECONDS,
    dead_band: float = STALL_DEAD_BAND,
) -> NDArray[np.bool_]:
    """Mark the steps inside runs of no translation lasting at least ``seconds``.

    A step does not translate when ``|v_t| < dead_band x max_linear`` (``linear`` in any unit,
    ``max_linear`` in the same: 1.0 for fractions of v_max); a run of at least
    ``ceil(seconds / dt)`` such consecutive steps is marked.
    """
    v = np.abs(np.asarray(linear, dtype=np.float64).reshape(-1))
    _check_positive(dt=dt, max_linear=max_linear, seconds=seconds)
    need = max(1, int(np.ceil(seconds / dt - 1e-9)))
    still = v < dead_band * max_linear
    mask = np.zeros(v.shape[0], dtype=bool)
    edges = np.diff(np.concatenate(([0], still.astype(np.int8), [0])))
    for start, stop in zip(np.flatnonzero(edges == 1), np.flatnonzero(edges == -1), strict=True):
        if stop - start >= need:
            mask[start:stop] = True
    return mask


def _check_positive(**values: float) -> None:
    for name, value in values.items():
        if isinstance(value, bool) or not isinstance(value, int | float | np.number) or not (
            np.isfinite(value) and value > 0
        ):
            raise MetricError(f"{name} must be a positive number, got {value!r}")


def _longest_run(mask: NDArray[np.bool_]) -> int:
    if not mask.any():
        return 0
    edges = np.diff(np.concatenate(([0], mask.astype(np.int8), [0])))
    return int((np.flatnonzero(edges == -1) - np.flatnonzero(edges == 1)).max())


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


def linear_fractions(action_table: Any) -> NDArray[np.float64] | None:
    """Linear speed fraction per action id, like :func:`angular_fractions`."""
    if action_table is None:
        return None
    arr = np.asarray(getattr(action_table, "fractions", action_table), dtype=np.float64)
    if arr.ndim != 2 or arr.shape[1] < 2:
        return None
    return arr[:, 0]


def episode_info_values(episode: Episode, keys: Sequence[str]) -> dict[str, float | None]:
    """The per-episode ``info`` entries ``keys`` of a recorded episode: each key's value at
    the last step that reported it (``episode.extra["info"][key]``, recorded by the runner's
    ``info_keys``) as a float; ``None`` where no step reported it or it was not recorded."""
    recorded = episode.extra.get("info", {})
    out: dict[str, float | None] = {}
    for key in keys:
        values = [v for v in recorded.get(key, ()) if v is not None]
        out[key] = float(np.asarray(values[-1]).reshape(-1)[-1]) if values else None
    return out


def episode_metrics(
    episode: Episode,
    angular: NDArray[np.float64] | None = None,
    linear: NDArray[np.float64] | None = None,
    episode_info: Sequence[str] = (),
) -> dict[str, Any]:
    """Metrics of one recorded episode (see the module docstring); ``angular`` and ``linear``
    are per action id (:func:`angular_fractions`, :func:`linear_fractions`; the stall needs
    ``linear`` and the episode's ``dt``); ``episode_info`` names per-episode ``info`` entries
    to add to the row (:func:`episode_info_values`)."""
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
        "reversal_oscillation": None,
        "reversal_steps": None,
        "stalled": None,
        "longest_stall": None,
    }
    turns = None
    if angular is not None and n and episode.actions.max() < angular.shape[0]:
        turns = angular[episode.actions]
        mask = oscillation_mask(turns)
        out["oscillating_steps"] = int(mask.sum())
        out["oscillation"] = float(mask.mean())
        back_forth = reversal_mask(turns)
        out["reversal_steps"] = int(back_forth.sum())
        out["reversal_oscillation"] = float(back_forth.mean())
    if (linear is not None and episode.dt is not None and n
            and episode.actions.max() < linear.shape[0]):
        still = stall_mask(linear[episode.actions], episode.dt)
        out["stalled"] = bool(still.any())
        out["longest_stall"] = _longest_run(np.abs(linear[episode.actions]) < STALL_DEAD_BAND) \
            * episode.dt
    omega = episode.omega if episode.omega is not None else turns
    if omega is not None and len(omega) >= 2:
        out["mean_abs_delta_omega"] = float(np.abs(np.diff(omega)).mean())
    out.update(episode_info_values(episode, episode_info))
    return out


def _rate(values: list[Any]) -> float | None:
    known = [bool(v) for v in values if v is not None]
    return float(np.mean(known)) if known else None


def summarize(
    per_episode: list[dict[str, Any]], episode_info: Sequence[str] = ()
) -> dict[str, Any]:
    """Summary metrics over per-episode rows (rates are ``None`` when no episode reported the
    flag); for each per-episode ``info`` key of ``episode_info`` (a row entry, see
    :func:`episode_info_values`), ``mean_<key>``: its mean over the rows that have a value,
    ``None`` when none has."""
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
        **_reversal_and_stall(per_episode, float(lengths.sum())),
        **_episode_info_means(per_episode, episode_info),
    }


def _episode_info_means(
    per_episode: list[dict[str, Any]], keys: Sequence[str]
) -> dict[str, float | None]:
    """``mean_<key>`` of each per-episode info key over the rows that have a value."""
    out: dict[str, float | None] = {}
    for key in keys:
        values = [e[key] for e in per_episode if e.get(key) is not None]
        out[f"mean_{key}"] = float(np.mean(values)) if values else None
    return out


def _reversal_and_stall(per_episode: list[dict[str, Any]], total: float) -> dict[str, Any]:
    """The summary of the reversal and stall rows (``None`` where a row lacks them)."""
    rev = [e.get("reversal_steps") for e in per_episode]
    stalled = [e.get("stalled") for e in per_episode]
    known = None not in rev
    return {
        "reversal_oscillation_rate": float(sum(rev) / total) if known and total else None,
        "reversal_oscillating_episode_rate": (
            float(np.mean([r > 0 for r in rev])) if known else None
        ),
        "stall_rate": float(np.mean(stalled)) if None not in stalled else None,
    }


# --------------------------------------------------------------------------- target metrics
def _per_episode(episodes: Iterable[Episode | dict[str, Any]], actions: Any) -> list[dict[str, Any]]:
    angular, linear = angular_fractions(actions), linear_fractions(actions)
    out = []
    for ep in episodes:
        out.append(ep if isinstance(ep, dict) else episode_metrics(ep, angular, linear))
    return out


def freezing_rate(episodes: Iterable[Episode | dict[str, Any]]) -> float | None:
    """Share of episodes that froze (timed out without success or collision), in [0, 1].

    ``episodes``: recorded :class:`~msviper_gym.rollouts.Episode` objects or their per-episode
    rows (:func:`episode_metrics`, as :func:`msviper_gym.evaluation.evaluate` keeps them). ``None`` when the env reports no flags.
    """
    return summarize(_per_episode(episodes, None)).get("freezing_rate")


def oscillation_rate(episodes: Iterable[Episode | dict[str, Any]], actions: Any) -> float | None:
    """Share of all timesteps inside oscillating 5-action sequences (``C_osc``, first form).

    ``actions``: the action table (or ``(n, 2)`` fractions) giving each action its turn.
    """
    return summarize(_per_episode(episodes, actions)).get("oscillation_rate")


def mean_abs_delta_omega(
    episodes: Iterable[Episode | dict[str, Any]], actions: Any = None
) -> float | None:
    """Mean ``|ω_t − ω_{t−1}|`` per episode, averaged over episodes (``C_osc``, second form).

    ω is the executed angular velocity where the env reports it, else the action's fraction.
    """
    return summarize(_per_episode(episodes, actions)).get("mean_abs_delta_omega")


def reversal_oscillation_rate(
    episodes: Iterable[Episode | dict[str, Any]], actions: Any
) -> float | None:
    """Share of all timesteps inside reversal oscillation (:func:`reversal_mask`): ``C_osc``'s
    first form with the back-and-forth rule instead of the sign rule."""
    return summarize(_per_episode(episodes, actions)).get("reversal_oscillation_rate")


def stall_rate(episodes: Iterable[Episode | dict[str, Any]], actions: Any) -> float | None:
    """Share of episodes with no translation for :data:`STALL_SECONDS` (:func:`stall_mask`);
    ``None`` without the env's ``dt`` or linear speeds."""
    return summarize(_per_episode(episodes, actions)).get("stall_rate")


# --------------------------------------------------------------------------- vibration
_NAME = re.compile(r"^(?P<base>[^\[]+)(?:\[l(?P<lag>\d+)\])?$")


@dataclass(frozen=True)
class VibrationFeatures:
    """The roll- and pitch-rate features of a layout: ``indices[j]`` is a feature of quantity
    ``quantities[j]`` (``"roll"``/``"pitch"``) at time lag ``lags[j]``."""

    indices: NDArray[np.int64]
    lags: NDArray[np.int64]
    quantities: tuple[str, ...]

    def weights(self, gamma: float = DEFAULT_GAMMA) -> NDArray[np.float64]:
        """``γ^lag`` per feature: the weights of ``V_b``."""
        return np.power(float(gamma), self.lags.astype(np.float64))


def vibration_features(
    layout: FeatureLayout,
    *,
    group: str = "imu",
    roll: Sequence[str] = ROLL_NAMES,
    pitch: Sequence[str] = PITCH_NAMES,
    by: str | None = None,
) -> VibrationFeatures:
    """Find the roll/pitch-rate features of ``layout`` (see the module docstring).

    Raises
    ------
    MissingFeatureGroupError
        The layout has no ``group`` (named in the message).
    FeatureLookupError
        The group holds no feature with a roll- or pitch-rate name.
    """
    layout.require(group, by=by)
    idx, lags, qty = [], [], []
    for i in layout.indices(group=group).tolist():
        f = layout[i]
        m = _NAME.match(f.name)
        base = m.group("base") if m else f.name
        kind = "roll" if base in roll else "pitch" if base in pitch else None
        if kind is None:
            continue
        lag = f.lag if f.lag is not None else int(m.group("lag")) if m and m.group("lag") else 0
        idx.append(i)
        lags.append(lag)
        qty.append(kind)
    if not idx:
        names = [layout[i].name for i in layout.indices(group=group)[:8]]
        raise FeatureLookupError(
            f"{by + ' needs' if by else 'need'} roll/pitch-rate features in group {group!r} "
            f"(named {list(roll)} / {list(pitch)}, lag suffix '[l1]' ...); the group has "
            f"{names}{' ...' if len(names) == 8 else ''}"
        )
    return VibrationFeatures(np.asarray(idx, np.int64), np.asarray(lags, np.int64), tuple(qty))


def vibration_of_states(
    states: ArrayLike, features: VibrationFeatures, gamma: float = DEFAULT_GAMMA
) -> NDArray[np.float64]:
    """``V_b`` of each observation from its lagged roll/pitch rates: ``Σ_j γ^lag_j |x_j|``."""
    x = np.atleast_2d(np.asarray(states, dtype=np.float64))
    return np.abs(x[:, features.indices]) @ features.weights(gamma)


def vibration_series(
    roll_rate: ArrayLike, pitch_rate: ArrayLike, gamma: float = DEFAULT_GAMMA, window: int = 4
) -> NDArray[np.float64]:
    """``V_b`` at every step of a time series of roll and pitch rates.

    ``V_b(t) = Σ_{t'=t−window+1}^{t} γ^{t−t'} (|ω_r(t')| + |ω_p(t')|)``; the first steps sum the
    terms that exist.
    """
    r = np.abs(np.asarray(roll_rate, dtype=np.float64))
    p = np.abs(np.asarray(pitch_rate, dtype=np.float64))
    if r.shape != p.shape or r.ndim != 1:
        raise MetricError(f"roll and pitch rates must be 1-D of equal length, got {r.shape}, {p.shape}")
    if window < 1:
        raise MetricError(f"window must be >= 1, got {window}")
    w = r + p
    out = np.zeros_like(w)
    for k in range(min(window, w.shape[0])):
        out[k:] += float(gamma) ** k * w[: w.shape[0] - k]
    return out


def episode_vibration(
    episode: Episode, features: VibrationFeatures, gamma: float = DEFAULT_GAMMA
) -> float | None:
    """Mean ``V_b`` over an episode's observations (``None`` without recorded observations)."""
    if episode.obs is None or episode.length == 0:
        return None
    obs = np.asarray(episode.obs).reshape(episode.length, -1)
    return float(vibration_of_states(obs, features, gamma).mean())


# --------------------------------------------------------------------------- efficiency
def _relative_change(m1: float, m2: float) -> float:
    if m1 is None or m2 is None:
        raise MetricError(f"the target metric is unknown (M1={m1}, M2={m2})")
    if m1 == 0:
        raise MetricError("M1 = 0: the relative change |M2 - M1| / M1 is undefined")
    return abs(float(m2) - float(m1)) / abs(float(m1))


def objective_efficiency(m1: float, m2: float, n_plus: int) -> float:
    """``e_O = (|M2 − M1| / M1) / N+``: improvement per node modified."""
    if n_plus <= 0:
        raise MetricError(f"N+ must be >= 1 (no node was modified), got {n_plus}")
    return _relative_change(m1, m2) / n_plus


def relative_efficiency(m1: float, m2: float, n_plus: int, n1: int) -> float:
    """``e_R = (|M2 − M1| / M1) / (N+ / N1)``: improvement per share of nodes modified."""
    if n1 <= 0:
        raise MetricError(f"N1 must be >= 1, got {n1}")
    return objective_efficiency(m1, m2, n_plus) * n1


def efficiency(m1: float, m2: float, n_plus: int, n1: int) -> tuple[float, float]:
    """``(e_O, e_R)``; see :func:`objective_efficiency` and :func:`relative_efficiency`."""
    return objective_efficiency(m1, m2, n_plus), relative_efficiency(m1, m2, n_plus, n1)


# --------------------------------------------------------------------------- moved names
def __getattr__(name: str) -> Any:
    """``measure`` runs episodes, so it lives in :mod:`msviper_gym.evaluation`; importing it
    from here keeps working."""
    if name == "measure":
        from msviper_gym.evaluation import measure

        return measure
    raise AttributeError(f"module {__name__!r} has no attribute {name!r}")
