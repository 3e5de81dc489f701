"""Distiller.refit: a fitted run's tree refit at another capacity on the D the run collected."""

from __future__ import annotations

import json

import numpy as np
import pytest

from msviper_gym.distill import AggregatedDataset, Chunk, DistillerParamError, make_distiller
from msviper_gym.experts import as_expert

GOAL_DIST, GOAL_ANGLE = 210, 211  # in the 213-feature observation
N_ACTIONS = 15


def busy(obs: np.ndarray) -> np.ndarray:
    """A batched expert whose action depends on the goal and a few grid cells, so the trees
    need many leaves (a plain steering rule gives 3-node trees at every capacity)."""
    angle = np.floor((obs[:, GOAL_ANGLE] + np.pi) * 3).astype(int)
    near = (obs[:, GOAL_DIST] < 2.0).astype(int)
    cells = (obs[:, 40] > 0).astype(int) + 2 * (obs[:, 90] > 0).astype(int)
    return (angle + 5 * near + 3 * cells) % N_ACTIONS


def busy_logits(obs: np.ndarray) -> np.ndarray:
    logits = np.zeros((obs.shape[0], N_ACTIONS))
    logits[np.arange(obs.shape[0]), busy(obs)] = 2.0 + np.abs(obs[:, GOAL_ANGLE])
    return logits


def load_chunks(run_dir) -> AggregatedDataset:
    """The run's D, read back from its run directory (every committed iteration)."""
    manifest = json.loads((run_dir / "manifest.json").read_text())
    return AggregatedDataset([Chunk.load(run_dir / e["chunk"]) for e in manifest["iterations"]])


def same_tree(a, b) -> bool:
    return a.node_count == b.node_count and all(
        np.array_equal(getattr(a, k), getattr(b, k)) for k in ("feature", "left", "right", "action")
    ) and np.array_equal(a.threshold, b.threshold)


@pytest.fixture(scope="module", params=["msviper", "viper"])
def fitted(request, tmp_path_factory):
    run_dir = tmp_path_factory.mktemp(request.param) / "run"
    d = make_distiller(
        request.param, scenarios=["empty", "crowd"], budget=8, n_trajectories=2,
        sample_size=400, n_eval_episodes=2, trajectory_length=40, eval_max_steps=40,
        max_leaf_nodes=16, run_dir=str(run_dir), seed=5,
    )
    d.fit(as_expert(busy, log_probs=busy_logits), env_id="MSViper/Indoor-v0")
    return d, load_chunks(run_dir)


@pytest.mark.slow
def test_the_refit_at_the_runs_capacity_is_every_iterations_own_tree(fitted) -> None:
    d, dataset = fitted
    assert max(t.node_count for t in d.candidates_) > 15  # trees the capacity bounds
    for t, tree in enumerate(d.candidates_):
        assert same_tree(d.refit(dataset, 16, iteration=t), tree), t
    # the default iteration is the selected one
    best = d.refit(dataset, 16)
    assert same_tree(best, d.tree_)
    assert best.metadata["refit"] == {"max_leaf_nodes": 16, "iteration": d.best_index_,
                                      "seed": 5}
    assert best.feature_names == d.tree_.feature_names


@pytest.mark.slow
def test_other_capacities_bound_the_leaves_on_the_same_draw(fitted) -> None:
    d, dataset = fitted
    leaves = [d.refit(dataset, c).n_leaves for c in (2, 4, 8, 16, 64)]
    assert all(n <= c for n, c in zip(leaves, (2, 4, 8, 16, 64), strict=True))
    assert leaves == sorted(leaves)  # the same D': more capacity, never fewer leaves
    assert d.refit(dataset, None).n_leaves >= leaves[-1]  # grown to purity
    assert same_tree(d.refit(dataset, 8), d.refit(dataset, 8))  # seeded


@pytest.mark.slow
def test_bad_refits_are_refused(fitted) -> None:
    d, dataset = fitted
    with pytest.raises(DistillerParamError, match=r"iteration must be in 0 \.\. 3, got 4"):
        d.refit(dataset, 16, iteration=4)
    with pytest.raises(DistillerParamError, match="max_leaf_nodes must be an integer >= 2"):
        d.refit(dataset, 1)
    with pytest.raises(DistillerParamError,
                       match=r"needs D's chunks of iterations 0 \.\. 3; the dataset has 2"):
        d.refit(AggregatedDataset(list(dataset)[:2]), 16, iteration=3)
    with pytest.raises(DistillerParamError, match="refit needs a fitted Distiller"):
        make_distiller("msviper").refit(dataset, 16)
