"""The motion-primitive action table shared by every navigation env.

This is the paper's "Expanded Action Space 2": each action is a (linear, angular) pair given as
fractions of the robot's maximum linear and angular speed. Negative angular means turning right
(clockwise seen from above). Ids 0–5 are the standard set; ids 6–14 add reduced-speed variants,
so a tree trained on the standard set runs unchanged in the expanded env, where modifiers can
assign the slower actions.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np
from numpy.typing import NDArray

from msviper_gym.errors import MsviperError, unknown_name_message

__all__ = [
    "ACTION_SETS",
    "EXPANDED_ACTIONS",
    "STANDARD_ACTIONS",
    "STOP_ACTION",
    "ActionTable",
    "action_table",
]


@dataclass(frozen=True)
class ActionTable:
    """A table of discrete motion primitives.

    Attributes
    ----------
    name:
        ``"standard"`` (6 actions) or ``"expanded"`` (15 actions).
    fractions:
        Array of shape ``(n, 2)``: (linear, angular) as fractions of the max speeds.
    names:
        A short readable name per action, e.g. ``"fwd+right"``.
    """

    name: str
    fractions: NDArray[np.float64]
    names: tuple[str, ...]

    @property
    def n(self) -> int:
        """Number of actions."""
        return int(self.fractions.shape[0])

    def velocities(self, max_linear: float, max_angular: float) -> NDArray[np.float64]:
        """Return ``(n, 2)`` (v [m/s], ω [rad/s]) for a robot with the given max speeds."""
        return self.fractions * np.array([max_linear, max_angular])

    def is_stop(self, action: int) -> bool:
        """True for the action that neither drives nor turns."""
        return bool(np.all(self.fractions[action] == 0.0))

    def is_rotation(self, action: int) -> bool:
        """True for a turn on the spot (zero linear, non-zero angular speed)."""
        lin, ang = self.fractions[action]
        return bool(lin == 0.0 and ang != 0.0)

    def reduced(self, action: int) -> int:
        """The reduced-magnitude counterpart of an action (itself when there is none).

        Full speeds (1.0) become 0.4 in the same direction; an action that already uses only
        0.0/0.4 magnitudes maps to itself. Only meaningful for the expanded table.
        """
        lin, ang = self.fractions[action]
        target = np.array([0.4 if lin == 1.0 else lin, np.sign(ang) * 0.4 if abs(ang) == 1.0 else ang])
        match = np.flatnonzero(np.all(np.isclose(self.fractions, target), axis=1))
        return int(match[0]) if match.size else int(action)


def _name(lin: float, ang: float) -> str:
    if lin == 0.0 and ang == 0.0:
        return "stop"
    speed = {1.0: "fwd", 0.4: "slow"}.get(lin, "spin")
    turn = "" if ang == 0.0 else ("right" if ang < 0 else "left")
    strength = "" if abs(ang) in (0.0, 1.0) else "-gentle"
    return f"{speed}+{turn}{strength}" if turn else speed


_FRACTIONS = np.array(
    [
        (1.0, -1.0),
        (0.0, -1.0),
        (1.0, 0.0),
        (0.0, 0.0),
        (1.0, 1.0),
        (0.0, 1.0),
        (0.4, 0.0),
        (0.0, -0.4),
        (0.0, 0.4),
        (1.0, -0.4),
        (1.0, 0.4),
        (0.4, -1.0),
        (0.4, 1.0),
        (0.4, -0.4),
        (0.4, 0.4),
    ]
)

EXPANDED_ACTIONS = ActionTable(
    name="expanded",
    fractions=_FRACTIONS,
    names=tuple(_name(lin, ang) for lin, ang in _FRACTIONS),
)
STANDARD_ACTIONS = ActionTable(
    name="standard", fractions=_FRACTIONS[:6], names=EXPANDED_ACTIONS.names[:6]
)
ACTION_SETS = {"standard": STANDARD_ACTIONS, "expanded": EXPANDED_ACTIONS}
STOP_ACTION = 3


class UnknownActionSetError(MsviperError, ValueError):
    """An action-set name that is not ``"standard"`` or ``"expanded"``."""


def action_table(name: str) -> ActionTable:
    """Return the action table called ``name`` (``"standard"`` or ``"expanded"``)."""
    try:
        return ACTION_SETS[name]
    except KeyError:
        raise UnknownActionSetError(unknown_name_message("action set", name, sorted(ACTION_SETS))) from None
