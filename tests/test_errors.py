"""The exception hierarchy and the one "unknown name" message (``msviper_gym.errors``)."""

from __future__ import annotations

import importlib
import inspect
import pkgutil

import pytest

import msviper_gym
from msviper_gym import errors
from msviper_gym.errors import (
    MsviperError,
    RegistryError,
    SpaceMismatchError,
    UnknownOptionError,
    UnknownScenarioError,
    did_you_mean,
    short_repr,
    unknown_name_message,
)

# A module that fails to import is reported by its own tests, not here; ``__main__`` modules run
# a command when imported and are skipped.


def _package_modules() -> list[str]:
    names = []
    for info in pkgutil.walk_packages(msviper_gym.__path__, "msviper_gym."):
        if not info.name.endswith("__main__"):
            names.append(info.name)
    return names


def test_message_names_value_expected_and_nearest() -> None:
    msg = unknown_name_message("backend", "numbra", ["numpy", "numba"])
    assert msg == "unknown backend 'numbra'; expected one of ['numpy', 'numba']. Did you mean 'numba'?"


def test_message_where_context_and_some_of() -> None:
    msg = unknown_name_message(
        "key", "radiu", ["radius", "dt"], where="f.toml: [robot]", context="in the robot table",
        expected="some of",
    )
    assert msg.startswith("f.toml: [robot]: unknown key 'radiu' in the robot table; expected some of ")
    assert msg.endswith("Did you mean 'radius'?")


def test_message_without_a_close_name_has_no_hint() -> None:
    assert "Did you mean" not in unknown_name_message("mode", "zzzz", ["features", "raw"])
    assert "Did you mean" not in unknown_name_message("mode", "ra", ["raw"], hint=False)


def test_a_long_value_is_elided_with_its_length() -> None:
    value = "x" * 5000
    msg = unknown_name_message("scenario", value, ["empty", "crowd"])
    assert len(msg) < 400
    assert f"({len(repr(value))} chars)" in msg
    assert short_repr("abc") == "'abc'"
    assert short_repr(list(range(1000)), limit=20).endswith(f"... ({len(repr(list(range(1000))))} chars)")


def test_a_long_list_of_valid_names_is_elided() -> None:
    valid = [f"name{i}" for i in range(100)]
    msg = unknown_name_message("thing", "nam", valid)
    assert "(100 in all)" in msg and "'name99'" not in msg


def test_did_you_mean_accepts_non_strings() -> None:
    assert did_you_mean("Nne", [None, "human"]) == " Did you mean 'None'?"
    assert did_you_mean("y" * 1000, ["y"]) == ""


@pytest.mark.parametrize(
    ("cls", "builtin"),
    [
        (RegistryError, ValueError),
        (SpaceMismatchError, ValueError),
        (UnknownOptionError, KeyError),
        (UnknownScenarioError, KeyError),
    ],
)
def test_shared_classes_keep_their_builtin_and_read_well(cls: type, builtin: type) -> None:
    assert issubclass(cls, MsviperError) and issubclass(cls, builtin)
    assert str(cls("unknown x 'y'")) == "unknown x 'y'"  # no KeyError quotes


@pytest.mark.parametrize(
    ("module", "name"),
    [
        ("msviper_gym.registration", "RegistryError"),
        ("msviper_gym.envs.indoor.scenarios", "UnknownScenarioError"),
        ("msviper_gym.envs.indoor", "UnknownScenarioError"),
        ("msviper_gym.rollouts.envs", "UnknownScenarioError"),
        ("msviper_gym.rollouts", "UnknownScenarioError"),
        ("msviper_gym.envs.indoor.env", "UnknownOptionError"),
        ("msviper_gym.plugins", "UnknownOptionError"),
        ("msviper_gym.experts", "SpaceMismatchError"),
        ("msviper_gym.policy", "SpaceMismatchError"),
    ],
)
def test_old_import_paths_give_the_one_class(module: str, name: str) -> None:
    assert getattr(importlib.import_module(module), name) is getattr(errors, name)


def test_every_exception_class_is_defined_once_and_under_msviper_error() -> None:
    defined: dict[str, str] = {}
    problems = []
    for modname in _package_modules():
        try:
            module = importlib.import_module(modname)
        except Exception:  # an optional dependency is missing; that module's tests say so
            continue
        for name, obj in vars(module).items():
            if not (inspect.isclass(obj) and issubclass(obj, Exception)):
                continue
            if obj.__module__ != modname or name.startswith("_"):
                continue  # imported (a re-export) or a private helper base
            where = defined.setdefault(name, modname)
            if where != modname:
                problems.append(f"{name} is defined in both {where} and {modname}")
            # A warning is not an error; an AssertionError subclass reports a bug in msviper-gym,
            # never bad input, so it stays outside the hierarchy (the CLI shows its traceback).
            if not issubclass(obj, Warning | MsviperError | AssertionError):
                problems.append(f"{modname}.{name} is not an MsviperError")
    assert not problems, "\n".join(problems)
