"""Sample weighting for distillation: how much each state matters (VIPER's Q-DAgger loss).

The per-state gaps are computed where the states are labelled, in
:mod:`msviper_gym.rollouts.labels` (``none``, ``q_gap``, ``logprob_top2``, ``logprob_range``,
``auto``); this module re-exports those names and turns gaps into sample weights. A small
``epsilon`` floor keeps every state in play: no weight is ever 0.

Which preset uses which weighting is fixed in :mod:`msviper_gym.distill.presets`: every preset
but the behaviour-cloning ones uses ``auto``, i.e. ``q_gap`` (max - min Q, as VIPER) for a DQN
expert and ``logprob_top2`` (the gap between the expert's two most likely actions) for PPO/A2C.
"""

from __future__ import annotations

from typing import Any

import numpy as np
from numpy.typing import NDArray

from msviper_gym.rollouts.labels import (
    WEIGHTING_ALIASES,
    WEIGHTINGS,
    UnknownWeightingError,
    WeightingError,
    check_weighting,
    expert_gap,
    resolve_weighting,
)

__all__ = [
    "WEIGHTINGS",
    "WEIGHTING_ALIASES",
    "UnknownWeightingError",
    "WeightingError",
    "check_weighting",
    "expert_gap",
    "resolve_weighting",
    "weights_from_gap",
]


def weights_from_gap(
    gap: NDArray[Any] | None, n: int, epsilon: float
) -> NDArray[np.float64] | None:
    """Turn gaps into sample weights ``max(gap, epsilon)``; ``None`` (uniform) without gaps."""
    if gap is None:
        return None
    if not epsilon > 0:
        raise ValueError(
            f"weight_epsilon must be > 0 so that no state gets weight 0, got {epsilon}"
        )
    gap = np.asarray(gap, dtype=np.float64)
    if gap.shape != (n,):
        raise ValueError(f"expected {n} gaps, got shape {gap.shape}")
    return np.maximum(np.nan_to_num(gap, nan=0.0, posinf=np.finfo(np.float32).max), epsilon)
