"""Named distillation presets: MSVIPER, SSVIPER, VIPER and behaviour cloning.

=========== =====================================================================================
preset      settings
=========== =====================================================================================
``msviper`` Algorithm 1 as written: every scenario of E in order, N=10 iterations each, M=10
            expert trajectories per iteration, n_s=30,000, no weighting, best of all candidates
            by n_cv=20 trials
``ssviper`` the same on the final scenario of E only (the paper's single-scenario baseline)
``viper``   VIPER (Bastani et al. 2018) as in its reference code: one scenario (the final), 80
            iterations of 10 rollouts, the expert acts in the first iteration and the student
            after, Q-DAgger weighting (``q_gap`` for a DQN expert, ``logprob_gap`` for PPO/A2C:
            ``weighting="auto"``), trained on all of D up to 200,000 samples
``bc``      behaviour cloning, the floor: one round of expert data on the final scenario, no
            weighting, trained on all of it
=========== =====================================================================================

Any setting can be overridden: ``make_distiller("msviper", scenarios=["a", "b"], n_iter=3)``.
"""

from __future__ import annotations

from typing import Any

from msviper_gym.distill.distiller import Distiller
from msviper_gym.errors import MsviperError, did_you_mean

__all__ = ["PRESETS", "UnknownPresetError", "make_distiller"]

_MSVIPER: dict[str, Any] = dict(
    scenario_subset="all",
    n_iter=10,
    n_trajectories=10,
    sample_size=30_000,
    max_samples=None,
    n_eval_episodes=20,
    rollout_policy="expert",
    weighting="none",
    selection="best",
)

#: Preset name -> Distiller settings.
PRESETS: dict[str, dict[str, Any]] = {
    "msviper": dict(_MSVIPER),
    "ssviper": {**_MSVIPER, "scenario_subset": "final"},
    "viper": dict(
        scenario_subset="final",
        n_iter=80,
        n_trajectories=10,
        sample_size=None,
        max_samples=200_000,
        n_eval_episodes=20,
        rollout_policy="student",
        weighting="auto",
        weight_application="sample_weight",
        selection="best",
    ),
    "bc": dict(
        scenario_subset="final",
        n_iter=1,
        n_trajectories=10,
        sample_size=None,
        max_samples=None,
        n_eval_episodes=20,
        rollout_policy="expert",
        weighting="none",
        selection="best",
    ),
}


class UnknownPresetError(MsviperError, ValueError):
    """A preset name that is not one of :data:`PRESETS`."""


def make_distiller(preset: str, **overrides: Any) -> Distiller:
    """A :class:`Distiller` with the settings of ``preset``, updated by ``overrides``."""
    try:
        settings = dict(PRESETS[preset])
    except (KeyError, TypeError):
        raise UnknownPresetError(
            f"unknown preset {preset!r}; expected one of {list(PRESETS)}."
            + did_you_mean(str(preset), PRESETS)
        ) from None
    settings.update(overrides)
    try:
        return Distiller(**settings)
    except TypeError as exc:
        from inspect import signature

        valid = list(signature(Distiller).parameters)
        bad = [k for k in overrides if k not in valid]
        hint = did_you_mean(bad[0], valid) if bad else ""
        raise UnknownPresetError(
            f"unknown Distiller setting(s) {bad}; expected some of {valid}.{hint}"
        ) from exc
