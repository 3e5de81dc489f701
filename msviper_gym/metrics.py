"""Target metrics of the behaviour fixes, and the paper's tree-modification efficiencies.

* **freezing rate**: share of trials (episodes) that time out without success or collision;
  ``× 100`` gives the paper's "% of trials where freezing occurs";
* **oscillation**, two measures (§IV-C): the share of timesteps inside oscillating action
  sequences (the authors' 5-action rule) and the mean ``|ω_t − ω_{t−1}|``;
* **vibration** ``V_b = Σ_{k=0}^{3} γ^k (|ω_r,t−k| + |ω_p,t−k|)`` from roll and pitch rates;
* **efficiencies** (§V "efficiency metrics"): with ``M1``, ``M2`` the target metric before and
  after modification, ``N+`` the nodes added, removed or changed and ``N1`` the nodes before,
  ``e_O = (|M2 − M1| / M1) / N+`` and ``e_R = (|M2 − M1| / M1) / (N+ / N1)``.

The per-episode definitions of freezing and oscillation are those of
:mod:`msviper_gym.evaluation`, reused here, not redefined.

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
from typing import Any

import numpy as np
from numpy.typing import ArrayLike, NDArray

from msviper_gym.errors import MsviperError
from msviper_gym.evaluation import angular_fractions, episode_metrics, summarize
from msviper_gym.layout import FeatureLayout, FeatureLookupError
from msviper_gym.rollouts import Episode

__all__ = [
    "DEFAULT_GAMMA",
    "PITCH_NAMES",
    "ROLL_NAMES",
    "TARGET_METRICS",
    "MetricError",
    "VibrationFeatures",
    "efficiency",
    "episode_vibration",
    "freezing_rate",
    "mean_abs_delta_omega",
    "measure",
    "objective_efficiency",
    "oscillation_rate",
    "relative_efficiency",
    "vibration_features",
    "vibration_of_states",
    "vibration_series",
]

#: The discount of the vibration measure when none is given.
DEFAULT_GAMMA = 0.9
#: Names (before any ``[l{k}]`` suffix) of roll-rate and pitch-rate features.
ROLL_NAMES: tuple[str, ...] = ("roll_rate",)
PITCH_NAMES: tuple[str, ...] = ("pitch_rate",)
#: What :func:`measure` reports, and what a detector's ``target_metric`` may name.
TARGET_METRICS = (
    "freezing_rate",
    "oscillation_rate",
    "mean_abs_delta_omega",
    "vibration",
    "collision_rate",
    "success_rate",
    "timeout_rate",
)


class MetricError(MsviperError, ValueError):
    """A metric that cannot be computed from what was given (e.g. ``M1 = 0`` in ``e_O``)."""


# --------------------------------------------------------------------------- episodes
def _per_episode(episodes: Iterable[Episode | dict[str, Any]], actions: Any) -> list[dict[str, Any]]:
    angular = angular_fractions(actions)
    out = []
    for ep in episodes:
        out.append(ep if isinstance(ep, dict) else episode_metrics(ep, angular))
    return out


def freezing_rate(episodes: Iterable[Episode | dict[str, Any]]) -> float | None:
    """Share of episodes that froze (timed out without success or collision), in [0, 1].

    ``episodes``: recorded :class:`~msviper_gym.rollouts.Episode` objects or the per-episode
    dicts of :func:`msviper_gym.evaluation.evaluate`. ``None`` when the env reports no flags.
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


# --------------------------------------------------------------------------- one call
def measure(
    policy: Any,
    make_env: Any,
    scenario: str | None = None,
    n_episodes: int = 10,
    seed: int = 0,
    *,
    layout: FeatureLayout | None = None,
    gamma: float = DEFAULT_GAMMA,
    max_steps: int | None = None,
) -> dict[str, Any]:
    """Run ``policy`` for ``n_episodes`` episodes (reset with ``seed + k``) and report every
    metric of :data:`TARGET_METRICS` (``None`` where the env does not support it).

    The summary is :func:`msviper_gym.evaluation.summarize`'s, plus ``vibration`` (mean V_b
    over all steps) when ``layout`` has roll/pitch-rate features.
    """
    from msviper_gym.evaluation import evaluate
    from msviper_gym.rollouts import RolloutEngine, as_actor, as_env_factory, env_attr, env_horizon

    if n_episodes < 1:
        raise MetricError(f"n_episodes must be >= 1, got {n_episodes}")
    features = None
    if layout is not None:
        try:
            features = vibration_features(layout)
        except FeatureLookupError:
            features = None
    seeds = [int(seed) + k for k in range(int(n_episodes))]
    if features is None:  # the evaluation's own run is all it takes
        summary = dict(evaluate(policy, make_env, scenario, n_episodes, seed,
                                max_steps=max_steps).summary)
        summary["vibration"] = None
        summary["seeds"] = seeds
        return summary
    # V_b needs the observations, which evaluate() does not keep: the same run, recorded
    factory = as_env_factory(make_env)
    probe = factory(scenario, int(seed))
    try:
        horizon = env_horizon(probe)
        angular = angular_fractions(env_attr(probe, "action_table"))
    finally:
        probe.close()
    with RolloutEngine("inprocess") as engine:
        episodes = engine.run(
            as_actor(policy), factory, scenario, seeds, int(max_steps or horizon or 1000),
            env_seed=int(seed), record_obs=True,
        )
    summary = summarize([episode_metrics(ep, angular) for ep in episodes])
    per_step = [
        vibration_of_states(np.asarray(ep.obs).reshape(ep.length, -1), features, gamma)
        for ep in episodes
        if ep.length
    ]
    summary["vibration"] = float(np.concatenate(per_step).mean()) if per_step else None
    summary["seeds"] = seeds
    return summary
