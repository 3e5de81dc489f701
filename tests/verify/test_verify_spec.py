"""The property language: what parses, and one clear SpecError (file, line, property, key,
did-you-mean) for everything that does not."""

from __future__ import annotations

from pathlib import Path

import pytest
from verify_cases import random_tree, small_layout, spec_text

from msviper_gym.actions import EXPANDED_ACTIONS
from msviper_gym.errors import MsviperError
from msviper_gym.verify import SpecError, load_spec, parse_spec
from msviper_gym.verify.compile import compile_spec
from msviper_gym.verify.spec import parse_linear

ROOT = Path(__file__).resolve().parents[2]

GOOD = """version = 1

[[property]]
name = "a"
never = ["forward", "stop"]
[property.where]
cells = { lags = [0], rings = [0, 1], sectors = [1], occupied = "any" }
goal_distance = "> 1, <= 4"
goal_angle = { ge = -0.5 }

[[property]]
name = "b"
same_as_previous = true
[property.where]
unchanged = { lags = [0, 1] }
linear = ["goal_angle + 0.5*goal_distance <= 1", "2 goal_distance - goal_angle > -3"]
"""


def _compile(text: str):
    tree = random_tree(0)
    return compile_spec(parse_spec(text, source="x.toml"), tree.layout, EXPANDED_ACTIONS,
                        tree.action_names)


def test_a_good_spec_parses_and_compiles() -> None:
    spec = parse_spec(GOOD)
    assert spec.names == ("a", "b")
    a, b = spec.properties
    assert a.claim.kind == "never" and a.claim.actions == ("forward", "stop")
    assert [(x.feature, x.op, x.value) for x in a.bounds] == [
        ("goal_distance", ">", 1.0), ("goal_distance", "<=", 4.0), ("goal_angle", ">=", -0.5)]
    assert b.linear[0].terms == (("goal_angle", 1.0), ("goal_distance", 0.5))
    assert b.linear[1].terms == (("goal_distance", 2.0), ("goal_angle", -1.0))
    assert b.linear[1].rhs == -3.0 and b.linear[1].op == ">"
    compiled = _compile(GOOD)
    ca, cb = compiled.properties
    assert ca.n_disjuncts == 2  # two cells, "any": one box each
    assert ca.forbidden[[2, 3, 6]].all() and not ca.forbidden[[1, 5]].any()
    assert cb.needs_lp and cb.classes.shape == (4, 2) and cb.prev_feature == 10


def test_the_shipped_spec_parses() -> None:
    spec = load_spec(ROOT / "specs" / "indoor-safety.toml")
    assert len(spec) >= 5 and spec.layout == {"n_features": 213, "grid": [3, 7, 10]}


def test_linear_expressions() -> None:
    lc = parse_linear("-x + 3*y - 2 <= y + 1")
    assert lc.terms == (("x", -1.0), ("y", 2.0)) and lc.rhs == 3.0
    assert parse_linear("grid[l0,r0,s1] >= 0.5").terms == (("grid[l0,r0,s1]", 1.0),)
    for bad in ("x + y", "x <= 1 <= 2", "3 <= 4", "x y <= 1", "x + <= 1"):
        with pytest.raises(SpecError):
            parse_linear(bad)


@pytest.mark.parametrize(
    ("text", "needle", "line", "key"),
    [
        ("version = 1\n[[property]]\nname = 'p'\nnever = [1]\nwhere = 3 3\n", "not valid TOML",
         5, None),
        ("[[property]]\nname = 'p'\nnever = [1]\n", "missing 'version'", 1, None),
        ("version = 2\n[[property]]\nname = 'p'\nnever = [1]\n", "unsupported spec version",
         1, "version"),
        ("version = 1\n", "no properties", None, None),
        ("version = 1\n[[property]]\nname = 'p'\nnevr = [1]\n", "Did you mean 'never'", 4,
         "nevr"),
        ("version = 1\n[[property]]\nname = 'p'\nnever = [1]\nalways = [2]\n", "exactly one claim",
         5, "always"),
        ("version = 1\n[[property]]\nname = 'p'\nnever = [1]\n[[property]]\nname = 'p'\n"
         "never = [2]\n", "duplicate property name", 6, "name"),
        ("version = 1\n[[property]]\nname = 'p'\nnever = [1]\n[property.where]\n"
         "cells = { rings = [0], occupied = 'some' }\n", "Did you mean", 6, "where.cells"),
        ("version = 1\n[[property]]\nname = 'p'\nnever = [1]\n[property.where]\n"
         "goal_distance = 'about 1'\n", "cannot read the bound", 6, "where.goal_distance"),
        ("version = 1\n[[property]]\nname = 'p'\nnever = [1]\n[property.where]\n"
         "unchanged = { lags = [0] }\n", "at least two lags", 6, "where.unchanged"),
    ],
)
def test_language_errors_name_the_line_and_key(text: str, needle: str, line, key) -> None:
    with pytest.raises(SpecError) as info:
        parse_spec(text, source="x.toml")
    err = info.value
    assert needle in str(err) and "\n" not in str(err)
    assert err.line == line and err.key == key
    assert str(err).startswith("x.toml")
    assert isinstance(err, MsviperError)


@pytest.mark.parametrize(
    ("where", "needle"),
    [
        ("goal_distanse = '> 1'", "Did you mean 'goal_distance'"),
        ("cells = { group = 'gird', occupied = 'all' }", "Did you mean 'grid'"),
        ("cells = { lags = [3], occupied = 'all' }", "lags [3] are outside"),
        ("cells = { sectors = [0, 9], occupied = 'all' }", "has sectors 0..1"),
        ("goal_distance = '> 6'", "the region is empty"),
        ("goal_distance = '> 2, < 1'", "the region is empty"),
        ("cells = [{ rings = [0], lags = [0], occupied = 'all' }, "
         "{ rings = [0], lags = [1], occupied = 'none' }]\nunchanged = { lags = [0, 1] }",
         "the region is empty"),
        ("linear = ['goal_distance + goal_angle >= 9']", "linear constraints admit no"),
        ("linear = ['goal_distanc <= 1']", "Did you mean 'goal_distance'"),
    ],
)
def test_layout_errors_name_the_property_and_suggest(where: str, needle: str) -> None:
    text = spec_text(f"[[property]]\nname = 'p'\nnever = [1]\n[property.where]\n{where}\n")
    with pytest.raises(SpecError) as info:
        _compile(text)
    assert needle in str(info.value) and "property 'p'" in str(info.value)
    assert info.value.line is not None


def test_unknown_actions_suggest_a_name() -> None:
    with pytest.raises(SpecError, match="Did you mean 'forward'"):
        _compile(spec_text("[[property]]\nname = 'p'\nnever = ['forwrd']\n"))
    with pytest.raises(SpecError, match="not an action of the tree"):
        _compile(spec_text("[[property]]\nname = 'p'\nnever = [99]\n"))


def test_a_spec_for_another_layout_is_refused() -> None:
    text = "version = 1\n[layout]\nn_features = 213\ngrid = [3, 7, 10]\n" + (
        "[[property]]\nname = 'p'\nnever = [1]\n")
    with pytest.raises(SpecError, match=r"another layout \(213 features, the tree has 11\)"):
        _compile(text)
    text = "version = 1\n[layout]\ngrid = [3, 7, 10]\n[[property]]\nname = 'p'\nnever = [1]\n"
    with pytest.raises(SpecError, match=r"grid of \[3, 7, 10\].*the tree's is \[2, 2, 2\]"):
        _compile(text)
    spec = parse_spec("version = 1\n[[property]]\nname = 'p'\nnever = [1]\n")
    with pytest.raises(SpecError, match="has no feature layout"):
        compile_spec(spec, None, EXPANDED_ACTIONS, EXPANDED_ACTIONS.names)


def test_missing_files_are_spec_errors(tmp_path: Path) -> None:
    with pytest.raises(SpecError, match="no such spec file"):
        load_spec(tmp_path / "nope.toml")
    with pytest.raises(SpecError, match="is a folder"):
        load_spec(tmp_path)
    assert len(small_layout()) == 11
