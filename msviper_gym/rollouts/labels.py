"""The expert's labels and confidence gaps of visited states (what DAgger and Q-DAgger need).

Every visited state is labelled with the expert's action; a weighting also records how much a
wrong action there would cost, as a raw per-state *gap* (the distiller turns gaps into sample
weights). VIPER's Q-DAgger loss weights a state by ``max_a Q(s, a) - min_a Q(s, a)``; a PPO or
A2C expert has no Q-values, and its action log-probabilities stand in for them.

==================== ================================================= ======================
name                 gap of state ``s``                                needs
==================== ================================================= ======================
``none``             no gap (uniform weights)                          any expert
``q_gap``            ``max_a Q(s, a) - min_a Q(s, a)`` (VIPER)         ``expert.q_values``
``logprob_top2``     ``log π(a1|s) - log π(a2|s)``, the two most       ``expert.log_probs``
                     likely actions: the expert's confidence in its
                     choice (near 0 where it is torn between two)
``logprob_range``    ``max_a log π(a|s) - min_a log π(a|s)``: large    ``expert.log_probs``
                     whenever one action is very unlikely, whatever
                     the expert thinks of the rest
``auto``             ``q_gap`` for an expert with Q-values (DQN), else ``logprob_top2`` (PPO,
                     A2C); resolved once, before any rollout
==================== ================================================= ======================

``logprob_gap`` is the former name of ``logprob_range`` and is still accepted (it resolves to
``logprob_range``).
"""

from __future__ import annotations

from typing import Any

import numpy as np
from numpy.typing import NDArray

from msviper_gym.errors import MsviperError, unknown_name_message

__all__ = [
    "WEIGHTINGS",
    "WEIGHTING_ALIASES",
    "UnknownWeightingError",
    "WeightingError",
    "check_weighting",
    "expert_gap",
    "resolve_weighting",
]

#: Weighting names a distiller accepts (``auto`` is resolved against the expert).
WEIGHTINGS = ("none", "q_gap", "logprob_top2", "logprob_range", "auto")
#: Former names, still accepted: name -> current name.
WEIGHTING_ALIASES = {"logprob_gap": "logprob_range"}
_LOGPROB = ("logprob_top2", "logprob_range")


class UnknownWeightingError(MsviperError, ValueError):
    """A weighting name that is not one of :data:`WEIGHTINGS`."""


class WeightingError(MsviperError, TypeError):
    """The expert cannot supply what a weighting needs."""


def check_weighting(name: Any) -> str:
    """Return ``name`` (an alias made current) if it is a valid weighting, else raise
    :class:`UnknownWeightingError` naming the valid ones."""
    if isinstance(name, str) and name in WEIGHTING_ALIASES:
        return WEIGHTING_ALIASES[name]
    if not isinstance(name, str) or name not in WEIGHTINGS:
        raise UnknownWeightingError(unknown_name_message("weighting", name, WEIGHTINGS))
    return name


def _name(expert: Any) -> str:
    return str(getattr(expert, "name", type(expert).__name__))


def resolve_weighting(name: Any, expert: Any) -> str:
    """Resolve ``auto`` (and former names) and check that ``expert`` supports the weighting.

    ``auto`` becomes ``q_gap`` for an expert with Q-values (DQN) and ``logprob_top2`` for one
    with action probabilities (PPO, A2C).
    """
    name = check_weighting(name)
    has_q = bool(getattr(expert, "has_q_values", False))
    has_lp = bool(getattr(expert, "has_log_probs", False))
    if name == "auto":
        if has_q:
            return "q_gap"
        if has_lp:
            return "logprob_top2"
        raise WeightingError(
            f"weighting 'auto' needs an expert with Q-values (DQN) or action probabilities "
            f"(PPO, A2C); {_name(expert)} has neither. Use weighting='none'"
        )
    if name == "q_gap" and not has_q:
        hint = " (it has log-probabilities: use 'logprob_top2')" if has_lp else ""
        raise WeightingError(
            f"weighting 'q_gap' needs an expert with Q-values (DQN); {_name(expert)} has none{hint}"
        )
    if name in _LOGPROB and not has_lp:
        hint = " (it has Q-values: use 'q_gap')" if has_q else ""
        raise WeightingError(
            f"weighting {name!r} needs an expert with action probabilities (PPO, A2C); "
            f"{_name(expert)} has none{hint}"
        )
    return name


def expert_gap(expert: Any, obs: NDArray[Any], weighting: str) -> NDArray[np.float32] | None:
    """Return the raw per-state gap the weighting uses, or ``None`` for ``none``.

    ``weighting`` must already be resolved (not ``auto``).
    """
    if weighting in WEIGHTING_ALIASES:
        weighting = WEIGHTING_ALIASES[weighting]
    if weighting == "none":
        return None
    if weighting == "q_gap":
        scores = np.asarray(expert.q_values(obs), dtype=np.float64)
    elif weighting in _LOGPROB:
        scores = np.asarray(expert.log_probs(obs), dtype=np.float64)
    else:
        check_weighting(weighting)
        raise WeightingError(f"weighting {weighting!r} must be resolved first (resolve_weighting)")
    if scores.shape[0] == 0:
        return np.zeros(0, dtype=np.float32)
    if weighting == "logprob_top2":
        if scores.shape[1] < 2:
            return np.zeros(scores.shape[0], dtype=np.float32)
        top2 = np.partition(scores, scores.shape[1] - 2, axis=1)[:, -2:]
        return (top2[:, 1] - top2[:, 0]).astype(np.float32)
    return (scores.max(axis=1) - scores.min(axis=1)).astype(np.float32)
