"""Text formatting shared by Table II's progress lines, findings and README.

Part of :mod:`msviper_gym.experiments.table2` (which re-exports every name here).
"""

from __future__ import annotations

from collections.abc import Mapping, Sequence
from typing import Any


def _short(s: Mapping[str, Any]) -> str:
    return (f"success {_pct(s['success_rate'])}, collision {_pct(s['collision_rate'])}, "
            f"freezing {_pct(s['freezing_rate'])}, oscillation {_pct(s['oscillation_rate'])}")


def _pct(v: Any, digits: int = 1) -> str:
    return "–" if v is None else f"{100 * float(v):.{digits}f}%"


def _opt_text(options: Mapping[str, Any]) -> str:
    return ", ".join(f"{k}={v}" for k, v in options.items()) or "defaults"


def _fmt(v: Any, kind: str = "float", digits: int = 3) -> str:
    if v is None:
        return "–"
    if kind == "pct":
        return f"{100 * float(v):.1f}%"
    if kind == "int":
        return f"{float(v):.0f}"
    return f"{float(v):.{digits}g}" if abs(float(v)) >= 1000 else f"{float(v):.{digits}f}"


def _ms(agg: Mapping[str, Any], kind: str = "float", digits: int = 3) -> str:
    if agg.get("mean") is None:
        return "–"
    if agg["n"] < 2:
        return _fmt(agg["mean"], kind, digits)
    if kind == "pct":
        return f"{100 * agg['mean']:.1f} ± {100 * agg['std']:.1f}%"
    if kind == "int":
        return f"{agg['mean']:.0f} ± {agg['std']:.0f}"
    return f"{agg['mean']:.{digits}f} ± {agg['std']:.{digits}f}"


def _table(headers: Sequence[str], rows: Sequence[Sequence[Any]]) -> str:
    lines = ["| " + " | ".join(headers) + " |",
             "|" + "|".join("---" for _ in headers) + "|"]
    lines += ["| " + " | ".join(str(c) for c in r) + " |" for r in rows]
    return "\n".join(lines)
