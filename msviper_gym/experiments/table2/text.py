"""Table II's phrases: a summary on one line, an option set, a rate (through
:func:`msviper_gym.report.fmt`, so a missing value reads ``n/a`` as in every report)."""

from __future__ import annotations

from collections.abc import Mapping
from typing import Any

from msviper_gym.report import fmt

__all__ = ["options_text", "pct", "short_summary"]


def pct(value: Any) -> str:
    """A rate in [0, 1] as a percentage with one decimal (``"42.0%"``; ``None``: ``"n/a"``)."""
    return fmt(value, "percent")


def short_summary(s: Mapping[str, Any]) -> str:
    """Success, collision, freezing and oscillation rates of an evaluation summary, one line."""
    return (f"success {pct(s['success_rate'])}, collision {pct(s['collision_rate'])}, "
            f"freezing {pct(s['freezing_rate'])}, oscillation {pct(s['oscillation_rate'])}")


def options_text(options: Mapping[str, Any]) -> str:
    """``key=value, ...`` of a plugin option set (``"defaults"`` when empty)."""
    return ", ".join(f"{k}={v}" for k, v in options.items()) or "defaults"
