"""The fix report's JSON and Markdown (msviper_gym.fixes.report)."""

from __future__ import annotations

import json
import re

import pytest

from msviper_gym.fixes import report as report_module
from msviper_gym.fixes.pipeline import fix_tree
from msviper_gym.fixes.report import REPORTED_METRICS, seed_text
from msviper_gym.fixes.testing import synthetic_context


@pytest.fixture(scope="module")
def fixed() -> report_module.FixReport:
    ctx = synthetic_context()
    return fix_tree(ctx.tree, "freezing", make_env=ctx.make_env, n_episodes=2,
                    options={"m_a": 1})


def test_the_documented_keys_are_the_keys(fixed: report_module.FixReport) -> None:
    d = fixed.to_dict()
    documented: set[str] = set()
    for line in (report_module.__doc__ or "").splitlines():
        first = re.match(r"(``[^`]+``(?:, ``[^`]+``)*)\s{2,}", line)
        for key in re.findall(r"``([^`]+)``", first.group(1)) if first else ():
            head, _, rest = key.partition("_")
            if "/" in key:  # nodes_changed/added/removed
                documented.update(f"{head}_{k}" for k in rest.split("/"))
            else:
                documented.add(key)
    documented.add("efficiency_note")  # named in the e_O/e_R row
    assert documented == set(d)
    assert json.loads(json.dumps(d)) == d


def test_json_and_markdown_agree(fixed: report_module.FixReport) -> None:
    d = fixed.to_dict()
    assert d["options_given"] == {"m_a": 1}
    assert d["options"]["m_a"] == 1 and d["options"]["rule"] == "paper"
    assert set(d["before"]) == {"n_episodes", *REPORTED_METRICS}
    assert d["M1"] == d["before"]["freezing_rate"]
    md = fixed.to_markdown()
    assert md.startswith("# Tree modification: freezing → freezing\n")
    assert f"| {d['N1']} | {d['N2']} | {d['N+']} |" in md
    assert "| freezing_rate (target) |" in md
    assert f"## Nodes found ({len(d['nodes_found'])})" in md
    assert "evaluation seeds (held out): 2..3" in md


def test_without_an_env_nothing_is_measured() -> None:
    ctx = synthetic_context(with_env=False)
    rep = fix_tree(ctx.tree, "freezing")
    d = rep.to_dict()
    assert d["before"] is None and d["e_O"] is None and d["evaluation_seeds"] == []
    assert d["efficiency_note"] == "no env, nothing measured"
    assert "No env was given, so nothing was measured." in rep.to_markdown()


def test_seed_text() -> None:
    assert seed_text([]) == "–"
    assert seed_text([4]) == "4"
    assert seed_text([3, 4, 5]) == "3..5"
    assert seed_text([1, 5]) == "1, 5"
