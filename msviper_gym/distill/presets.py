"""Named distillation presets: MSVIPER, SSVIPER, VIPER, behaviour cloning and ablations.

Every preset below shares what a fair comparison needs (``SHARED``): the same **budget** of 400
expert-labelled trajectories (4 stages x N=10 x M=10 for MSVIPER on the Indoor curriculum; the
single-stage methods spend all 400 on the final stage), the same **capacity**
(``max_leaf_nodes=128``: at most 255 nodes), the same **hold-out** (10% of each iteration's
trajectories, for the fidelity ``history_`` reports) and the same **selection** (every candidate
scored on the same n_cv=20 episodes of the final, target stage; best mean reward wins). These
numbers are our defaults: the paper gives neither N, M, n_s nor n_cv for Table I (30,000 and
5,000 samples appear only in its Table II).

==================== ===========================================================================
preset               settings (besides the shared ones)
==================== ===========================================================================
``msviper``          Algorithm 1 with DAgger, as the paper defines MSVIPER (an extension of
                     VIPER): every stage of E in order, N = budget / (M x |E|) iterations each;
                     the expert acts in the run's first iteration and the current tree after
                     (``rollout_policy="student"``), every visited state labelled by the expert;
                     D aggregated across stages; D' of n_s=30,000 samples drawn with per-stage
                     weights w_e growing with the stage index (``stage_weights="linear"``:
                     0.1/0.2/0.3/0.4 on the Indoor curriculum); Q-DAgger weights
                     (``weighting="auto"``) passed to CART
``ssviper``          the same on the final stage only: VIPER on the final stage, the paper's
                     single-scenario baseline
``viper``            VIPER with the choices of its reference code (Bastani et al.'s Pong
                     example: D' drawn in proportion to the Q-DAgger weights with replacement,
                     ``weight_application="resample"``, as large as D up to 200,000 samples;
                     depth cap 12), on the final stage. Where it is *not* the reference: the
                     shared budget (the reference runs 80 iterations of 10 rollouts), the
                     128-leaf cap on top of the depth cap, the selection (the same n_cv trials
                     for every candidate, where the reference halves the candidates on fresh
                     rounds of 50 rollouts), M trajectories collected *before* each tree (the
                     reference trains its last tree without the last batch), training on all
                     of D' (the reference keeps 20% aside to print an accuracy), and the
                     ``logprob_top2`` gap standing in for Q-values with a PPO expert
``viper-reference``  closer to the reference code, outside the shared budget: 80 iterations of
                     10 trajectories, depth cap 12 and no leaf cap, successive-halving
                     selection (ours doubles the trials per round and keeps the earlier ones;
                     n_cv=20 at most, where the reference uses 50 per round)
``bc``               behaviour cloning, the floor: the whole budget as expert trajectories on the
                     final stage in one iteration, one tree
``bc-aggregated``    ablation: the ``msviper`` preset as it was before DAgger and stage weights,
                     i.e. behaviour cloning with aggregation across stages (expert rollouts in
                     every stage, D' uniform over D, no weighting), with the shared budget,
                     capacity and selection. ``max_leaf_nodes=None, eval_scenarios="all",
                     holdout_fraction=0`` restores the old behaviour exactly
==================== ===========================================================================

Weighting defaults: every DAgger preset uses ``weighting="auto"``, i.e. ``q_gap`` (max - min Q,
VIPER's) for a DQN expert and ``logprob_top2`` (the gap between the two most likely actions:
the expert's confidence) for a PPO/A2C expert; the behaviour-cloning presets use none.

Any setting can be overridden: ``make_distiller("msviper", scenarios=["a", "b"], n_iter=3)``.
Overriding ``n_trajectories``, or ``n_iter`` of a preset with an integer ``n_trajectories``,
replaces the budget (the run then has ``n_iter`` iterations of M trajectories per stage);
pass ``budget=...`` to keep a budget.
"""

from __future__ import annotations

from typing import Any

from msviper_gym.distill.capacity import DEFAULT_MAX_LEAF_NODES
from msviper_gym.distill.distiller import Distiller
from msviper_gym.errors import MsviperError, did_you_mean, unknown_name_message

__all__ = ["DEFAULT_BUDGET", "PRESETS", "SHARED", "UnknownPresetError", "make_distiller"]

#: Expert-labelled trajectories of a run (our default: 4 stages x N=10 x M=10).
DEFAULT_BUDGET = 400

#: What every preset shares (budget, capacity, hold-out, selection on the final stage).
SHARED: dict[str, Any] = dict(
    budget=DEFAULT_BUDGET,
    n_iter=None,
    n_trajectories=10,
    max_leaf_nodes=DEFAULT_MAX_LEAF_NODES,
    holdout_fraction=0.1,
    n_eval_episodes=20,
    eval_scenarios="final",
    selection="best",
)

_MSVIPER: dict[str, Any] = dict(
    SHARED,
    scenario_subset="all",
    sample_size=30_000,
    max_samples=None,
    rollout_policy="student",
    weighting="auto",
    weight_application="sample_weight",
    stage_weights="linear",
)

#: Preset name -> Distiller settings.
PRESETS: dict[str, dict[str, Any]] = {
    "msviper": dict(_MSVIPER),
    "ssviper": {**_MSVIPER, "scenario_subset": "final"},
    "viper": dict(
        SHARED,
        scenario_subset="final",
        sample_size=None,
        max_samples=200_000,
        rollout_policy="student",
        weighting="auto",
        weight_application="resample",
        stage_weights="data",
        max_depth=12,
    ),
    "viper-reference": dict(
        scenario_subset="final",
        budget=None,
        n_iter=80,
        n_trajectories=10,
        sample_size=None,
        max_samples=200_000,
        n_eval_episodes=20,
        eval_scenarios="final",
        rollout_policy="student",
        weighting="auto",
        weight_application="resample",
        stage_weights="data",
        holdout_fraction=0.1,
        max_depth=12,
        max_leaf_nodes=None,
        selection="halving",
    ),
    "bc": dict(
        SHARED,
        scenario_subset="final",
        n_iter=1,
        n_trajectories="all",
        sample_size=None,
        max_samples=None,
        rollout_policy="expert",
        weighting="none",
        stage_weights="data",
    ),
    "bc-aggregated": dict(
        SHARED,
        scenario_subset="all",
        sample_size=30_000,
        max_samples=None,
        rollout_policy="expert",
        weighting="none",
        stage_weights="data",
    ),
}


class UnknownPresetError(MsviperError, ValueError):
    """A preset name that is not one of :data:`PRESETS`."""


def make_distiller(preset: str, **overrides: Any) -> Distiller:
    """A :class:`Distiller` with the settings of ``preset``, updated by ``overrides``.

    Overriding ``n_trajectories``, or ``n_iter`` where the preset's ``n_trajectories`` is an
    integer, drops the preset's ``budget`` unless ``budget`` is overridden too.
    """
    try:
        settings = dict(PRESETS[preset])
    except (KeyError, TypeError):
        raise UnknownPresetError(unknown_name_message("preset", preset, PRESETS)) from None
    sizes_run = "n_trajectories" in overrides or (
        "n_iter" in overrides and settings.get("n_trajectories") != "all"
    )
    if sizes_run and "budget" not in overrides:
        settings["budget"] = None
        if settings.get("n_trajectories") == "all" and "n_trajectories" not in overrides:
            settings["n_trajectories"] = 10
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
