"""The plugin contract: data model, protocol checks, options (msviper_gym.fixes.contract)."""

from __future__ import annotations

import json
from collections.abc import Mapping
from typing import Any

import numpy as np
import pytest

from msviper_gym.errors import UnknownOptionError
from msviper_gym.fixes import discovery
from msviper_gym.fixes.contract import (
    DetectionContext,
    Finding,
    Findings,
    MissingEnvError,
    check_options,
    contract_problems,
    plugin_options,
    with_declared_defaults,
)
from msviper_gym.fixes.testing import synthetic_tree
from msviper_gym.layout import FeatureLayout, MissingFeatureGroupError


class _Det:
    name = "d"
    description = "x"

    def detect(self, context: DetectionContext) -> Findings:
        return Findings(self.name)


def test_contract_problems_name_each_member() -> None:
    assert contract_problems(_Det(), "detector") == []

    class NoName:
        description = "x"

        def detect(self, context: DetectionContext) -> Findings:
            return Findings("?")

    class BadSig:
        name = "b"
        description = "x"

        def detect(self) -> Findings:
            return Findings("b")

    class BadReq(_Det):
        requires = "grid"

    class BadMod:
        name = "m"
        description = 3
        modify = 5

    assert any("missing member 'name'" in p for p in contract_problems(NoName(), "detector"))
    assert any("must accept (context)" in p for p in contract_problems(BadSig(), "detector"))
    assert any("'requires'" in p for p in contract_problems(BadReq(), "detector"))
    probs = contract_problems(BadMod(), "modifier")
    assert any("'description' must be a str" in p for p in probs)
    assert any("'modify' must be callable" in p for p in probs)
    assert any("missing member 'modify'" in p for p in contract_problems(_Det(), "modifier"))
    with pytest.raises(ValueError, match="kind must be one of"):
        contract_problems(_Det(), "fixer")


def test_findings_are_json_ready() -> None:
    f = Findings(
        "x",
        [Finding(np.int64(3), "why", {"a": np.float32(0.5), "cells": np.array([[1, 2]]),
                                       "inf": float("inf"), "s": {2, 1}})],
        summary={"n": np.int64(1), "t": (1, 2)},
    )
    d = f.to_dict()
    assert json.loads(json.dumps(d)) == {
        "detector": "x",
        "nodes": [3],
        "summary": {"n": 1, "t": [1, 2]},
        "findings": [{"node": 3, "reason": "why",
                      "evidence": {"a": 0.5, "cells": [[1, 2]], "inf": None, "s": [1, 2]}}],
    }
    assert f.nodes == (3,) and len(f) == 1 and next(iter(f)).reason == "why"


def test_context_requirements_are_named() -> None:
    tree = synthetic_tree()
    bare = tree.copy()
    bare.layout = None
    ctx = DetectionContext.for_tree(bare)
    with pytest.raises(MissingFeatureGroupError, match="has none"):
        ctx.require_layout("grid", by="detector 'x'")
    with pytest.raises(MissingEnvError, match="--env"):
        ctx.require_env(by="detector 'x'")
    ctx = DetectionContext.for_tree(tree)
    assert isinstance(ctx.layout, FeatureLayout)
    with pytest.raises(MissingFeatureGroupError, match="'elevation'"):
        ctx.require_layout(["grid", "elevation"], by="detector 'x'")


@pytest.mark.usefixtures("clean_env")
def test_check_options_rejects_unknown_keys() -> None:
    det, mod = discovery.get_detector("freezing"), discovery.get_modifier("freezing")
    assert check_options({"m_a": 1, "left_action": 5}, det, mod) == {"m_a": 1, "left_action": 5}
    with pytest.raises(UnknownOptionError) as err:
        check_options({"m_A": 1}, det, mod)
    assert "Did you mean 'm_a'?" in str(err.value) and "'freezing'" in str(err.value)


def test_declared_defaults_fill_in_under_the_options_given() -> None:
    class Opt(_Det):
        options: Mapping[str, Any] = {"depth": 2, "mode": "fast"}

    class Other:
        options: Mapping[str, Any] = {"depth": 9, "z": False}

    assert plugin_options(Opt(), Other()) == {"depth": 2, "mode": "fast", "z": False}
    ctx = DetectionContext.for_tree(synthetic_tree(), options={"mode": "slow"})
    filled = with_declared_defaults(ctx, Opt())
    assert dict(filled.options) == {"depth": 2, "mode": "slow"}
    assert filled.tree is ctx.tree and filled.layout is ctx.layout
    assert dict(ctx.options) == {"mode": "slow"}  # the given context is left as it was
    assert with_declared_defaults(filled, Opt()) is filled  # nothing missing: no copy
    assert with_declared_defaults(ctx, _Det()) is ctx
