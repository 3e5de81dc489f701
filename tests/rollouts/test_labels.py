"""rollouts.labels: the weighting gaps live in the rollouts layer, which never imports distill."""

from __future__ import annotations

import ast
from pathlib import Path

import numpy as np
import pytest

import msviper_gym.rollouts as rollouts_pkg
from msviper_gym.experts import as_expert
from msviper_gym.rollouts.labels import (
    WEIGHTINGS,
    UnknownWeightingError,
    check_weighting,
    expert_gap,
    resolve_weighting,
)


def _imports(path: Path) -> set[str]:
    names: set[str] = set()
    for node in ast.walk(ast.parse(path.read_text())):
        if isinstance(node, ast.ImportFrom) and node.module:
            names.add(node.module)
        elif isinstance(node, ast.Import):
            names.update(a.name for a in node.names)
    return names


def test_the_rollouts_package_never_imports_distill() -> None:
    for path in Path(rollouts_pkg.__file__).parent.glob("*.py"):
        bad = [m for m in _imports(path) if m.startswith("msviper_gym.distill")]
        assert not bad, f"{path.name} imports {bad} (lazy imports count too)"


def test_gaps_of_each_weighting() -> None:
    lp = np.log(np.array([[0.6, 0.3, 0.1], [0.34, 0.33, 0.33]]))
    expert = as_expert(lambda obs: np.zeros(len(obs), int), log_probs=lambda obs: lp[: len(obs)])
    obs = np.zeros((2, 1))
    top2, spread = np.log([2.0, 34 / 33]), np.log([6.0, 34 / 33])
    np.testing.assert_allclose(expert_gap(expert, obs, "logprob_top2"), top2, rtol=1e-5)
    np.testing.assert_allclose(expert_gap(expert, obs, "logprob_range"), spread, rtol=1e-5)
    assert expert_gap(expert, obs, "none") is None
    assert resolve_weighting("auto", expert) == "logprob_top2"
    assert "logprob_top2" in WEIGHTINGS and check_weighting("logprob_gap") == "logprob_range"
    with pytest.raises(UnknownWeightingError, match="Did you mean 'logprob_top2'"):
        check_weighting("logprob_top")
