"""Sample weighting for distillation: how much each state matters (VIPER's Q-DAgger loss).

VIPER weights a state by how much choosing the wrong action there costs the expert,
``max_a Q(s, a) - min_a Q(s, a)``. A PPO/A2C expert has no Q-values; the gap between its
largest and smallest log-probability plays the same role (a state where the expert is sure of
one action and rules out another matters more than one where it is indifferent). A small
``epsilon`` floor keeps every state in play: no weight is ever 0.

========== ================================================ =====================
name       weight of state ``s``                            needs
========== ================================================ =====================
``none``   1                                                any expert
``q_gap``  ``max(max_a Q - min_a Q, epsilon)``              ``expert.q_values``
``logprob_gap`` ``max(max_a log π - min_a log π, epsilon)`` ``expert.log_probs``
``auto``   ``q_gap`` if the expert has Q-values, else ``logprob_gap`` (resolved at ``fit``)
========== ================================================ =====================
"""

from __future__ import annotations

from typing import Any

import numpy as np
from numpy.typing import NDArray

from msviper_gym.errors import MsviperError, did_you_mean

__all__ = [
    "WEIGHTINGS",
    "UnknownWeightingError",
    "WeightingError",
    "check_weighting",
    "expert_gap",
    "resolve_weighting",
    "weights_from_gap",
]

#: Weighting names a :class:`~msviper_gym.distill.Distiller` accepts (``auto`` is resolved).
WEIGHTINGS = ("none", "q_gap", "logprob_gap", "auto")


class UnknownWeightingError(MsviperError, ValueError):
    """A weighting name that is not one of :data:`WEIGHTINGS`."""


class WeightingError(MsviperError, TypeError):
    """The expert cannot supply what a weighting needs."""


def check_weighting(name: str) -> str:
    """Return ``name`` if it is a valid weighting, else raise :class:`UnknownWeightingError`."""
    if name not in WEIGHTINGS:
        raise UnknownWeightingError(
            f"unknown weighting {name!r}; expected one of {list(WEIGHTINGS)}."
            + did_you_mean(str(name), WEIGHTINGS)
        )
    return name


def resolve_weighting(name: str, expert: Any) -> str:
    """Resolve ``auto`` and check that ``expert`` supports the weighting.

    ``auto`` becomes ``q_gap`` for an expert with Q-values (DQN) and ``logprob_gap`` for one with
    action probabilities (PPO, A2C).
    """
    check_weighting(name)
    if name == "auto":
        if getattr(expert, "has_q_values", False):
            return "q_gap"
        if getattr(expert, "has_log_probs", False):
            return "logprob_gap"
        raise WeightingError(
            f"weighting 'auto' needs an expert with Q-values (DQN) or action probabilities "
            f"(PPO, A2C); {getattr(expert, 'name', type(expert).__name__)} has neither. Use "
            "weighting='none'"
        )
    if name == "q_gap" and not getattr(expert, "has_q_values", False):
        hint = (
            " (it has log-probabilities: use 'logprob_gap')"
            if getattr(expert, "has_log_probs", False)
            else ""
        )
        raise WeightingError(
            f"weighting 'q_gap' needs an expert with Q-values (DQN); "
            f"{getattr(expert, 'name', type(expert).__name__)} has none{hint}"
        )
    if name == "logprob_gap" and not getattr(expert, "has_log_probs", False):
        hint = " (it has Q-values: use 'q_gap')" if getattr(expert, "has_q_values", False) else ""
        raise WeightingError(
            f"weighting 'logprob_gap' needs an expert with action probabilities (PPO, A2C); "
            f"{getattr(expert, 'name', type(expert).__name__)} has none{hint}"
        )
    return name


def expert_gap(expert: Any, obs: NDArray[Any], weighting: str) -> NDArray[np.float32] | None:
    """Return the raw per-state gap the weighting uses, or ``None`` for ``none``.

    ``weighting`` must already be resolved (not ``auto``).
    """
    if weighting == "none":
        return None
    if weighting == "q_gap":
        scores = np.asarray(expert.q_values(obs), dtype=np.float64)
    elif weighting == "logprob_gap":
        scores = np.asarray(expert.log_probs(obs), dtype=np.float64)
    else:
        check_weighting(weighting)
        raise WeightingError(f"weighting {weighting!r} must be resolved first (resolve_weighting)")
    if scores.shape[0] == 0:
        return np.zeros(0, dtype=np.float32)
    return (scores.max(axis=1) - scores.min(axis=1)).astype(np.float32)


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
