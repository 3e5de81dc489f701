"""Per-env copies of class attributes that an env sets on a shared class.

Some envs configure their traffic by assigning to attributes of a *class* in ``reset``:
highway-env's ``intersection-v0`` sets ``IDMVehicle.DISTANCE_WANTED``, ``COMFORT_ACC_MAX``
and ``COMFORT_ACC_MIN`` on the class of its other vehicles. Every env of the process that
uses the class afterwards drives with those values, so a ``merge-v0`` episode of a given seed
differs depending on whether an ``intersection-v0`` episode ran before it in the same process,
and the same seeds give different datasets on the serial and the process backends.
:class:`ClassStateIsolation` gives each env its own values: before every ``reset`` the
attributes are put back to the values the class had when this module first saw it, and before
every ``step`` to the values this env's last ``reset`` left. No Gymnasium or highway-env wrapper
does this, hence our own.

:func:`known_class_state` names the attributes known to leak for an env's package; the
scenario-set factory wraps such envs.
"""

from __future__ import annotations

import importlib
from collections.abc import Mapping, Sequence
from typing import Any

import gymnasium as gym

__all__ = ["KNOWN_CLASS_STATE", "ClassStateIsolation", "known_class_state"]

#: Per top-level package of an env: the classes (``"module:Class"``) and the attributes its envs
#: assign in ``reset`` (highway-env 1.x, ``intersection_env.IntersectionEnv._make_vehicles``).
KNOWN_CLASS_STATE: dict[str, dict[str, tuple[str, ...]]] = {
    "highway_env": {
        "highway_env.vehicle.behavior:IDMVehicle": (
            "DISTANCE_WANTED", "COMFORT_ACC_MAX", "COMFORT_ACC_MIN",
        ),
    },
}

_MISSING = object()

#: The values each (class, attribute) had the first time this module read it, per process.
_PRISTINE: dict[tuple[type, str], Any] = {}


def _resolve(path: str) -> type:
    module, _, name = path.partition(":")
    return getattr(importlib.import_module(module), name)


def known_class_state(env: gym.Env) -> dict[str, tuple[str, ...]] | None:
    """The leaking class attributes of ``env``'s package (:data:`KNOWN_CLASS_STATE`), or ``None``."""
    package = type(env.unwrapped).__module__.partition(".")[0]
    return KNOWN_CLASS_STATE.get(package)


class ClassStateIsolation(gym.Wrapper):
    """Keeps the class attributes ``attributes`` (``{"module:Class": names}``) per env.

    The attributes' values when the class is first seen by this module count as the class's own
    (so make the first such env before running any episode in the process). Attributes the
    class does not define itself (inherited) are removed again rather than set.
    """

    def __init__(self, env: gym.Env, attributes: Mapping[str, Sequence[str]]) -> None:
        super().__init__(env)
        self._keys: list[tuple[type, str]] = []
        for path, names in attributes.items():
            cls = _resolve(path)
            for name in names:
                key = (cls, name)
                _PRISTINE.setdefault(key, cls.__dict__.get(name, _MISSING))
                self._keys.append(key)
        self._state: dict[tuple[type, str], Any] = {key: _PRISTINE[key] for key in self._keys}

    @staticmethod
    def _apply(values: Mapping[tuple[type, str], Any]) -> None:
        for (cls, name), value in values.items():
            if value is _MISSING:
                if name in cls.__dict__:
                    delattr(cls, name)
            else:
                setattr(cls, name, value)

    def reset(self, **kwargs: Any) -> Any:
        self._apply({key: _PRISTINE[key] for key in self._keys})
        result = self.env.reset(**kwargs)
        self._state = {key: key[0].__dict__.get(key[1], _MISSING) for key in self._keys}
        return result

    def step(self, action: Any) -> Any:
        self._apply(self._state)
        return self.env.step(action)
