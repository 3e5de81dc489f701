"""The one run specification: its checks, its fields and the command line generated from it."""

from __future__ import annotations

import argparse
import dataclasses

import pytest

from msviper_gym.experiments import EXPERIMENTS, get_experiment
from msviper_gym.experiments.spec import (
    RunSpec,
    RunSpecError,
    add_arguments,
    command_line,
    from_arguments,
    spec_fields,
)

CONFIGS = [e.config_class() for e in EXPERIMENTS.values()]


@pytest.mark.parametrize("config", CONFIGS, ids=[c.__name__ for c in CONFIGS])
def test_every_experiment_extends_the_run_spec_and_its_defaults_pass(config) -> None:
    assert issubclass(config, RunSpec) and issubclass(config.error, RunSpecError)
    names = {f.name for f in spec_fields(config)}
    base = {f.name for f in spec_fields(RunSpec)}
    assert base <= names  # one name per idea: every experiment has the shared fields
    assert {f.name for f in dataclasses.fields(config)} == names  # every field is declared
    config().validate()


@pytest.mark.parametrize(
    ("settings", "message"),
    [
        # (Table I and the demo also take None for these: the presets' own values)
        ({"n_iter": 0}, "n_iter must be a positive integer"),
        ({"n_trajectories": True}, "n_trajectories must be a positive integer"),
        ({"seeds": ()}, "seeds must be a non-empty list"),
        ({"seeds": (0, -1)}, "seeds must be a non-empty list of integers >= 0"),
        ({"seeds": (2, 2)}, "seeds must be distinct"),
        ({"curriculum": "crowd"}, "curriculum must be a non-empty list of names"),
        ({"curriculum": ()}, "curriculum must be a non-empty list of names"),
        ({"env_id": ""}, "env_id must be a non-empty string"),
        ({"expert": 3}, "expert must be a non-empty string or None"),
    ],
)
def test_each_bad_setting_is_one_line_naming_the_field(settings, message) -> None:
    for config in CONFIGS:
        with pytest.raises(config.error) as info:
            config(**settings).validate()
        text = str(info.value)
        assert message in text and "\n" not in text


def test_a_choice_names_the_valid_values_and_the_nearest() -> None:
    from msviper_gym.experiments.demo import DemoConfig, DemoError

    with pytest.raises(DemoError, match=r"expected one of \['all', 'final'\]\. Did you mean"):
        DemoConfig(test_stages="fnal").validate()


@pytest.mark.parametrize("name", sorted(EXPERIMENTS))
def test_the_command_line_reproduces_a_config(name: str) -> None:
    experiment = EXPERIMENTS[name]
    config_class = experiment.config_class()
    config = dataclasses.replace(config_class(), n_iter=3, out="reports/x", expert="e.zip")
    parser = argparse.ArgumentParser()
    add_arguments(parser, config_class)
    words = command_line(["msviper", name], config).split()
    assert words[:2] == ["msviper", name]
    assert from_arguments(config_class, parser.parse_args(words[2:])) == config
    assert from_arguments(config_class, parser.parse_args([])) == config_class()


def test_an_unknown_experiment_suggests_the_nearest() -> None:
    with pytest.raises(RunSpecError, match="Did you mean 'table1'"):
        get_experiment("tabel1")
