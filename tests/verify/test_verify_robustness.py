"""Robustness certificates are exact: smaller perturbations keep the action, the nearest state
changes it (brute force on small trees)."""

from __future__ import annotations

import itertools
from pathlib import Path

import numpy as np
import pytest
from hypothesis import given, settings
from hypothesis import strategies as st
from verify_cases import random_tree, small_layout

from msviper_gym.verify import VerifyError
from msviper_gym.verify.domain import Domain
from msviper_gym.verify.robustness import certify, certify_states, plot_robustness


def _random_states(seed: int, n: int) -> np.ndarray:
    layout = small_layout()
    dom = Domain.of(layout)
    rng = np.random.default_rng(seed)
    X = np.zeros((n, len(layout)), dtype=np.float32)
    X[:, dom.cells] = rng.random((n, dom.cells.size)) < 0.4
    X[:, layout.index("goal_distance")] = rng.uniform(0, 5, n)
    X[:, layout.index("goal_angle")] = rng.uniform(-3, 3, n)
    X[:, layout.index("prev_action")] = rng.integers(0, 6, n)
    return X


@pytest.mark.slow
@settings(max_examples=30)
@given(st.integers(0, 10**6))
def test_certificates_are_exact(seed: int) -> None:
    tree = random_tree(seed, n_splits=12)
    layout = small_layout()
    dom = Domain.of(layout)
    x = _random_states(seed, 1)[0]
    c = certify(tree, x)
    a = int(tree.predict(x[None])[0])
    assert c.action == a
    real = dom.real
    rng = np.random.default_rng(seed)
    if np.isfinite(c.radius):
        y = c.radius_state
        assert int(tree.predict(y[None])[0]) != a
        assert np.max(np.abs(y[real].astype(np.float64) - x[real])) == pytest.approx(c.radius)
        # random perturbations strictly inside the radius keep the action
        for _ in range(200):
            z = x.copy()
            d = rng.uniform(-1, 1, real.size) * c.radius * 0.999
            z[real] = np.clip(x[real] + d, dom.low[real], dom.high[real])
            assert int(tree.predict(z[None])[0]) == a
    if c.flips is not None:
        y = c.flip_state
        assert int(tree.predict(y[None])[0]) != a
        assert int(np.sum(y != x)) == c.flips
        # every set of fewer flips keeps the action
        cells = dom.cells
        for k in range(c.flips):
            for subset in itertools.combinations(cells.tolist(), k):
                z = x.copy()
                z[list(subset)] = 1 - z[list(subset)]
                assert int(tree.predict(z[None])[0]) == a
    else:
        for bits in itertools.product([0.0, 1.0], repeat=dom.cells.size):
            z = x.copy()
            z[dom.cells] = bits
            assert int(tree.predict(z[None])[0]) == a


def test_certify_states_matches_certify_and_plots(tmp_path: Path) -> None:
    tree = random_tree(11, n_splits=15)
    X = _random_states(4, 40)
    s = certify_states(tree, X, chunk=7)
    for i in range(0, 40, 9):
        c = certify(tree, X[i])
        assert s.radius[i] == c.radius
        assert s.flips[i] == (-1 if c.flips is None else c.flips)
    summary = s.to_dict()
    assert summary["n_states"] == 40
    out = plot_robustness({"tree": s}, tmp_path / "r.png", title="t")
    assert out.exists() and out.stat().st_size > 1000


def test_invalid_states_are_refused() -> None:
    tree = random_tree(1)
    x = _random_states(0, 1)[0]
    x[0] = 0.5  # a cell must be 0 or 1
    with pytest.raises(VerifyError, match="not a valid observation"):
        certify(tree, x)
    with pytest.raises(VerifyError, match="expected states of shape"):
        certify_states(tree, np.zeros((2, 3)))
