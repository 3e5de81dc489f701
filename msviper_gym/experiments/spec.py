"""The one run specification every experiment extends, its checks, and its command line.

:class:`RunSpec` holds what every experiment has (one name per idea): the env, the expert, the
curriculum E, the distillation seeds, the budgets of Algorithm 1 (N, M, n_s, n_cv), the test
episodes and the report folder. An experiment's config is a frozen dataclass that extends it
(:class:`EpisodeCaps` adds l_t and the episode step cap), declaring each field with
:func:`setting`: its default, its help text, the check it must pass and, for the command line,
its flag and the function that parses it.

From those declarations come

* :meth:`RunSpec.validate`: every field checked in one place, each failure one line naming the
  field, what it got and what is valid (the experiment's own cross-field checks follow, in
  :meth:`RunSpec.check`);
* :func:`add_arguments` / :func:`from_arguments` / :func:`command_line`: the argparse options of
  ``msviper experiment NAME`` (and ``msviper demo``), the config from parsed arguments, and the
  command line that reproduces a config (written into every report).

>>> from msviper_gym.experiments.table1 import Table1Config
>>> Table1Config(n_test_episodes=0).validate()
Traceback (most recent call last):
...
msviper_gym.experiments.table1.config.Table1Error: n_test_episodes must be a positive integer, got 0
"""

from __future__ import annotations

import argparse
import dataclasses
import shlex
from collections.abc import Callable, Sequence
from dataclasses import dataclass
from typing import Any, ClassVar

from msviper_gym.errors import MsviperError, unknown_name_message

__all__ = [
    "EpisodeCaps",
    "RunSpec",
    "RunSpecError",
    "add_arguments",
    "check_value",
    "command_line",
    "fraction",
    "from_arguments",
    "int_list",
    "name_list",
    "non_negative_int",
    "positive_int",
    "setting",
    "spec_fields",
]


class RunSpecError(MsviperError, ValueError):
    """A run setting out of range (each experiment raises its own subclass)."""


# ---------------------------------------------------------------------------- parsers
def _int_at_least(text: str, low: int, what: str) -> int:
    try:
        value = int(text)
    except ValueError:
        raise argparse.ArgumentTypeError(f"expected {what}, got {text!r}") from None
    if value < low:
        raise argparse.ArgumentTypeError(f"expected {what}, got {text!r}")
    return value


def positive_int(text: str) -> int:
    """An integer >= 1."""
    return _int_at_least(text, 1, "a positive integer")


def non_negative_int(text: str) -> int:
    """An integer >= 0 (a seed)."""
    return _int_at_least(text, 0, "an integer >= 0")


def fraction(text: str) -> float:
    """A number (the setting's ``check="fraction"`` then holds it to [0, 1])."""
    try:
        return float(text)
    except ValueError:
        raise argparse.ArgumentTypeError(f"expected a number in [0, 1], got {text!r}") from None


def int_list(text: str) -> tuple[int, ...]:
    """Integers >= 0 separated by commas (``0,1,2``)."""
    parts = [p.strip() for p in text.split(",") if p.strip()]
    if not parts:
        raise argparse.ArgumentTypeError(f"expected integers separated by commas, got {text!r}")
    return tuple(non_negative_int(p) for p in parts)


def name_list(text: str) -> tuple[str, ...]:
    """Names separated by commas (``empty,crowd``)."""
    names = tuple(p.strip() for p in text.split(",") if p.strip())
    if not names:
        raise argparse.ArgumentTypeError(f"expected names separated by commas, got {text!r}")
    return names


# ---------------------------------------------------------------------------- checks
def _is_int(v: Any) -> bool:
    return isinstance(v, int) and not isinstance(v, bool)


def check_value(name: str, kind: str, value: Any, choices: Sequence[Any]) -> str | None:
    """The one-line complaint about ``value`` of field ``name``, or ``None`` when it passes."""
    if kind == "positive_int":
        if not _is_int(value) or value < 1:
            return f"{name} must be a positive integer, got {value!r}"
    elif kind == "positive_int_or_none":
        if value is not None and (not _is_int(value) or value < 1):
            return f"{name} must be a positive integer or None, got {value!r}"
    elif kind == "positive_ints":
        if (not isinstance(value, tuple | list) or not value
                or not all(_is_int(v) and v >= 1 for v in value)):
            return f"{name} must be a non-empty list of positive integers, got {value!r}"
    elif kind == "seeds":
        if (not isinstance(value, tuple | list) or not value
                or not all(_is_int(v) and v >= 0 for v in value)):
            return f"{name} must be a non-empty list of integers >= 0 (--seeds 0,1,2), got {value!r}"
        if len(set(value)) != len(value):
            return f"{name} must be distinct, got {list(value)} (a seed repeats)"
    elif kind == "names":
        if (isinstance(value, str) or not isinstance(value, tuple | list) or not value
                or not all(isinstance(v, str) and v for v in value)):
            return f"{name} must be a non-empty list of names, got {value!r}"
    elif kind == "names_or_none":
        if value is not None:
            return check_value(name, "names", value, choices)
    elif kind == "some_of":
        bad = check_value(name, "names", value, choices)
        if bad:
            return bad
        for v in value:
            if v not in choices:
                singular = name[:-1] if name.endswith("s") else name
                return unknown_name_message(singular, v, choices, expected="some of")
    elif kind == "one_of":
        if value not in choices:
            return unknown_name_message(name, value, choices)
    elif kind == "fraction":
        if isinstance(value, bool) or not isinstance(value, int | float) or not 0 <= value <= 1:
            return f"{name} must be a number in [0, 1], got {value!r}"
    elif kind == "bool":
        if not isinstance(value, bool):
            return f"{name} must be True or False, got {value!r}"
    elif kind == "text":
        if not isinstance(value, str) or not value:
            return f"{name} must be a non-empty string, got {value!r}"
    elif kind == "text_or_none":
        if value is not None and (not isinstance(value, str) or not value):
            return f"{name} must be a non-empty string or None, got {value!r}"
    else:  # pragma: no cover - a declaration error, caught by the tests
        raise ValueError(f"unknown check {kind!r} for field {name}")
    return None


# ---------------------------------------------------------------------------- fields
def setting(
    default: Any,
    help: str,
    *,
    check: str,
    parse: Callable[[str], Any] | None = None,
    flag: str | None = None,
    aliases: Sequence[str] = (),
    metavar: str | None = None,
    choices: Sequence[Any] = (),
    cli: bool = True,
) -> Any:
    """A config field: ``default``, the ``help`` text (also the argparse help), the ``check``
    it must pass (one of the kinds of :func:`_check`, with ``choices`` for ``one_of`` and
    ``some_of``), and how the command line gives it: ``flag`` (default ``--field-name``), older
    spellings in ``aliases``, ``parse`` (the argparse ``type``; ``None`` with a ``bool``
    default: a switch) and ``metavar``. ``cli=False`` keeps the field off the command line."""
    return dataclasses.field(
        default=default,
        metadata={
            "help": help,
            "check": check,
            "parse": parse,
            "flag": flag,
            "aliases": tuple(aliases),
            "metavar": metavar,
            "choices": tuple(choices),
            "cli": cli,
        },
    )


def spec_fields(config: Any) -> list[dataclasses.Field[Any]]:
    """The declared fields of a config class or instance, in declaration order."""
    return [f for f in dataclasses.fields(config) if "check" in f.metadata]


def _flag(f: dataclasses.Field[Any]) -> str:
    return f.metadata["flag"] or "--" + f.name.replace("_", "-")


@dataclass(frozen=True)
class RunSpec:
    """What every experiment is run with (the base of every experiment's config).

    Parameters
    ----------
    env_id:
        The env to distil and test in.
    expert:
        Path of the expert's SB3 ``.zip``; ``None``: the shipped Indoor expert.
    curriculum:
        The stages E in order; ``None``: the env's own curriculum. The last is the final stage.
    seeds:
        The distillation seeds; each gets its own held-out seeds (:mod:`msviper_gym.seeds`).
    n_iter, n_trajectories, sample_size, n_eval_episodes:
        N, M, n_s and n_cv of Algorithm 1 (our defaults 10, 10, 30,000, 20: the paper gives
        none of them for Table I; 30,000 samples appear only in its Table II). Table I and the
        demo leave them to the distillation presets, which share a budget instead.
    n_test_episodes:
        Held-out test episodes per policy (and stage, seed: see the experiment).
    out:
        The report folder (new or empty); ``None``: ``reports/<experiment>-<timestamp>``.
    """

    #: The exception :meth:`validate` raises (each experiment names its own).
    error: ClassVar[type[RunSpecError]] = RunSpecError

    env_id: str = setting("MSViper/Indoor-v0", "the env to distil and test in", check="text",
                          flag="--env", metavar="ID")
    expert: str | None = setting(
        None, "the expert's SB3 model .zip (default: the shipped Indoor expert)",
        check="text_or_none", metavar="ZIP")
    curriculum: tuple[str, ...] | None = setting(
        None, "the curriculum E, in order (default: the env's own order)",
        check="names_or_none", parse=name_list, aliases=("--scenarios",), metavar="A,B,..")
    seeds: tuple[int, ...] = setting((0, 1, 2), "distillation seeds (default 0,1,2)",
                                     check="seeds", parse=int_list, metavar="S,S,..")
    n_iter: int = setting(10, "iterations per stage N (default 10)", check="positive_int",
                          parse=positive_int, metavar="N")
    n_trajectories: int = setting(
        10, "expert trajectories per iteration M (default 10)", check="positive_int",
        parse=positive_int, flag="--trajectories", aliases=("--n-trajectories",), metavar="M")
    sample_size: int = setting(30_000, "samples per tree n_s (default 30000)",
                               check="positive_int", parse=positive_int, metavar="NS")
    n_eval_episodes: int = setting(
        20, "selection trials per candidate tree n_cv (default 20)", check="positive_int",
        parse=positive_int, flag="--eval-episodes", aliases=("--n-eval-episodes",),
        metavar="K")
    n_test_episodes: int = setting(50, "held-out test episodes per policy (default 50)",
                                   check="positive_int", parse=positive_int,
                                   flag="--test-episodes", metavar="T")
    out: str | None = setting(
        None, "report directory, new or empty (default: reports/<experiment>-<timestamp>)",
        check="text_or_none", metavar="DIR")

    @classmethod
    def from_settings(cls, **settings: Any) -> RunSpec:
        """The config with ``settings`` (field names) and the defaults for the rest; an
        experiment with presets (the demo's ``quick``) picks its defaults here."""
        return cls(**settings)

    def validate(self) -> None:
        """Raise :attr:`error` (one line) for the first setting out of range: every field's
        declared check, then the experiment's own (:meth:`check`)."""
        for f in spec_fields(self):
            problem = check_value(f.name, f.metadata["check"], getattr(self, f.name),
                             f.metadata["choices"])
            if problem:
                raise self.error(problem)
        self.check()

    def check(self) -> None:
        """The experiment's checks across fields (after every field passed its own)."""


@dataclass(frozen=True)
class EpisodeCaps(RunSpec):
    """A :class:`RunSpec` whose episodes may be shortened.

    Parameters
    ----------
    trajectory_length:
        l_t, the step cap of a training trajectory; ``None``: the env's time limit.
    max_steps:
        Step cap of selection and test episodes; ``None``: the env's time limit.
    """

    trajectory_length: int | None = setting(
        None, "trajectory length l_t (default: the env's time limit)",
        check="positive_int_or_none", parse=positive_int, flag="--length", metavar="L")
    max_steps: int | None = setting(
        None, "step cap of selection and test episodes (default: the env's time limit)",
        check="positive_int_or_none", parse=positive_int, metavar="S")


# ---------------------------------------------------------------------------- command line
def add_arguments(parser: argparse.ArgumentParser, config: type[RunSpec]) -> None:
    """Add an option per command-line field of ``config`` to ``parser``. Options the user
    does not give are absent from the parsed namespace (:func:`from_arguments` keeps the
    config's defaults for them)."""
    for f in spec_fields(config):
        if not f.metadata["cli"]:
            continue
        flags = [_flag(f), *f.metadata["aliases"]]
        help_text = f.metadata["help"]
        if f.metadata["parse"] is None and isinstance(f.default, bool):
            parser.add_argument(*flags, dest=f.name, action="store_true",
                                default=argparse.SUPPRESS, help=help_text)
            continue
        if f.metadata["check"] == "one_of":
            help_text += f" ({', '.join(map(str, f.metadata['choices']))})"
        parser.add_argument(*flags, dest=f.name, type=f.metadata["parse"] or str,
                            default=argparse.SUPPRESS, metavar=f.metadata["metavar"],
                            help=help_text)


def given_arguments(config: type[RunSpec], args: argparse.Namespace) -> dict[str, Any]:
    """The config fields the parsed ``args`` give (by field name)."""
    return {f.name: getattr(args, f.name) for f in spec_fields(config) if hasattr(args, f.name)}


def from_arguments(config: type[RunSpec], args: argparse.Namespace) -> RunSpec:
    """``config`` with the fields the parsed ``args`` give; the others keep their defaults."""
    return config.from_settings(**given_arguments(config, args))


def command_line(words: Sequence[str], config: RunSpec) -> str:
    """The command line that reproduces ``config``: ``words`` and then every command-line
    field with a value, defaults included (``None`` and ``False`` fields are left out)."""
    parts = list(words)
    for f in spec_fields(config):
        if not f.metadata["cli"]:
            continue
        value = getattr(config, f.name)
        if value is None or value is False:
            continue
        if value is True:
            parts.append(_flag(f))
            continue
        if isinstance(value, tuple | list):
            value = ",".join(str(v) for v in value)
        parts += [_flag(f), str(value)]
    return shlex.join(parts)
