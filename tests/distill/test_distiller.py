"""The Distiller estimator: Algorithm 1, its settings, presets, selection and determinism."""

from __future__ import annotations

import gymnasium as gym
import numpy as np
import pytest
from sklearn.base import clone

from msviper_gym.distill import (
    AggregatedDataset,
    Chunk,
    Distiller,
    DistillerParamError,
    RunDirError,
    UnknownPresetError,
    UnknownWeightingError,
    make_distiller,
)
from msviper_gym.errors import MsviperError
from msviper_gym.experts import as_expert
from msviper_gym.rollouts import GymEnvFactory, UnknownScenarioError

SMALL = dict(
    n_iter=2,
    n_trajectories=2,
    trajectory_length=40,
    sample_size=60,
    n_eval_episodes=2,
    max_depth=3,
)
TIMES = ("rollout_time", "fit_time", "eval_time", "wall_time")


def balance(obs: np.ndarray) -> np.ndarray:
    """Hand-written CartPole expert."""
    return (obs[:, 2] + 0.5 * obs[:, 3] > 0).astype(int)


def balance_logits(obs: np.ndarray) -> np.ndarray:
    z = 5 * (obs[:, 2] + 0.5 * obs[:, 3])
    return np.stack([-z, z], axis=1)


def factory() -> GymEnvFactory:
    return GymEnvFactory(
        "CartPole-v1",
        scenarios={"short": {"max_episode_steps": 30}, "long": {"max_episode_steps": 60}},
        vectorization="none",
    )


def strip(history: list[dict]) -> list[dict]:
    return [{k: v for k, v in row.items() if k not in TIMES} for row in history]


# ---------------------------------------------------------------------------- the estimator
def test_constructor_only_stores_and_validation_happens_in_fit() -> None:
    d = Distiller(n_iter=-5, weighting="bogus", scenarios=["a"])
    assert d.get_params()["n_iter"] == -5 and d.get_params()["weighting"] == "bogus"
    assert clone(d).get_params() == d.get_params()
    with pytest.raises(Exception) as info:
        d.fit(balance, factory())
    assert isinstance(info.value, MsviperError)


@pytest.mark.parametrize(
    "settings, match",
    [
        ({"rollout_policy": "students"}, "Did you mean 'student'"),
        ({"selection": "halve"}, "Did you mean 'halving'"),
        ({"n_iter": 0}, "n_iter must be an integer >= 1"),
        ({"sample_size": 2.5}, "sample_size must be an integer >= 1 or None"),
        ({"scenarios": "short"}, r"use \[name\]"),
        ({"backend": "rays"}, "Did you mean 'ray'"),
        ({"beta": 1.5}, "beta must be a probability"),
        ({"weight_epsilon": 0}, "weight_epsilon must be > 0"),
        ({"criterion": "ginny"}, "Did you mean 'gini'"),
        ({"seed": -1}, "seed must be an integer >= 0"),
    ],
)
def test_invalid_settings_are_named(settings: dict, match: str) -> None:
    with pytest.raises(DistillerParamError, match=match):
        Distiller(**{**SMALL, **settings}).fit(balance, factory())


def test_unknown_weighting_and_scenario_fail_before_work() -> None:
    with pytest.raises(UnknownWeightingError, match="Did you mean 'q_gap'"):
        Distiller(weighting="qgap").fit(balance, factory())
    with pytest.raises(UnknownScenarioError, match="Did you mean 'short'"):
        Distiller(**SMALL, scenarios=["short", "shrot"]).fit(balance, factory())
    with pytest.raises(DistillerParamError, match="exactly one of make_env"):
        Distiller(**SMALL).fit(balance)


# ---------------------------------------------------------------------------- Algorithm 1
def test_algorithm_1_aggregates_over_scenarios_and_picks_the_best() -> None:
    d = Distiller(**SMALL, scenarios=["short", "long", "short"], seed=3).fit(balance, factory())
    h = d.history_
    assert [r["scenario"] for r in h] == ["short", "short", "long", "long", "short", "short"]
    assert [r["scenario_iteration"] for r in h] == [0, 1, 0, 1, 0, 1]
    assert [r["iteration"] for r in h] == list(range(6))
    assert np.cumsum([r["new_samples"] for r in h]).tolist() == [r["samples"] for r in h]
    assert all(r["train_samples"] == min(60, r["samples"]) for r in h)
    assert all(r["eval_episodes"] == 2 and len(r["eval_trials"]) == 2 for r in h)
    assert all(r["rollout_policy"] == "expert" for r in h)
    for key in ("nodes", "depth", "fit_time", "reward_per_timestep", "mean_reward", "wall_time"):
        assert all(key in r for r in h)
    assert all(r["depth"] <= 3 for r in h)
    means = [r["mean_reward"] for r in h]
    assert d.best_index_ == int(np.argmax(means))
    assert d.eval_scenarios_ == ["short", "long"]  # distinct scenarios of E
    assert [t["scenario"] for t in h[0]["eval_trials"]] == ["short", "long"]  # round robin
    assert len(d.candidates_) == 6 and d.tree_ is d.candidates_[d.best_index_]
    obs = np.random.default_rng(0).normal(scale=0.1, size=(50, 4)).astype(np.float32)
    np.testing.assert_array_equal(d.policy_.predict(obs)[0], d.tree_.predict(obs))
    with pytest.warns(DeprecationWarning, match="use tree_"):
        assert d.decision_tree_ is d.tree_
    assert d.dataset_["n_samples"] == h[-1]["samples"]
    assert set(d.dataset_["samples_per_scenario"]) == {"short", "long"}
    assert d.scenarios_ == ["short", "long", "short"] and d.weighting_ == "none"


def test_eval_scenarios_keywords() -> None:
    one = dict(SMALL, n_iter=1)
    final = Distiller(**one, scenarios=["long", "short"], eval_scenarios="final").fit(
        balance, factory()
    )
    assert final.eval_scenarios_ == ["short"]
    assert {t["scenario"] for t in final.history_[0]["eval_trials"]} == {"short"}
    given = Distiller(**one, scenarios=["short"], eval_scenarios=["long"]).fit(balance, factory())
    assert given.eval_scenarios_ == ["long"]
    with pytest.raises(DistillerParamError, match=r"use \[name\]"):
        Distiller(**one, eval_scenarios="long").fit(balance, factory())


def test_evaluation_seeds_are_held_out_and_shared_by_candidates() -> None:
    d = Distiller(**SMALL, scenarios=["long"]).fit(balance, factory())
    train = {r["rollout_seed"] + k for r in d.history_ for k in range(2)}
    trials = [[t["seed"] for t in r["eval_trials"]] for r in d.history_]
    assert trials[0] == trials[1]  # common random numbers
    assert not train & set(trials[0])


def test_same_seed_gives_the_same_run_and_another_seed_another() -> None:
    a = Distiller(**SMALL, scenarios=["short", "long"], seed=1).fit(balance, factory())
    b = Distiller(**SMALL, scenarios=["short", "long"], seed=1).fit(balance, factory())
    assert strip(a.history_) == strip(b.history_)
    assert [t.to_dict() for t in a.candidates_] == [t.to_dict() for t in b.candidates_]
    c = Distiller(**SMALL, scenarios=["short", "long"], seed=2).fit(balance, factory())
    assert [r["rollout_seed"] for r in c.history_] != [r["rollout_seed"] for r in a.history_]


def test_default_scenarios_come_from_the_factory_or_the_env_default() -> None:
    d = Distiller(**{**SMALL, "n_iter": 1}).fit(balance, factory())
    assert d.scenarios_ == ["short", "long"]
    e = Distiller(**{**SMALL, "n_iter": 1}).fit(balance, "CartPole-v1")
    assert e.scenarios_ == [None] and e.trajectory_length_ == [40]


# ---------------------------------------------------------------------------- rollouts, weights
def test_viper_uses_student_rollouts_dagger_labels_and_auto_weighting(tmp_path) -> None:
    expert = as_expert(balance, log_probs=balance_logits)
    d = make_distiller(
        "viper",
        scenarios=["short", "long"],
        n_iter=3,
        n_trajectories=2,
        n_eval_episodes=1,
        max_depth=1,
        run_dir=str(tmp_path / "run"),
    ).fit(expert, factory())
    assert d.scenarios_ == ["long"]  # one scenario: the final
    assert d.weighting_ == "logprob_top2"
    assert [r["rollout_policy"] for r in d.history_] == ["expert", "student", "student"]
    chunk = Chunk.load(tmp_path / "run" / "data" / "iter_00002.npz")
    obs = chunk.obs()
    np.testing.assert_array_equal(chunk.labels, balance(obs))  # labelled by the expert
    np.testing.assert_array_equal(chunk.columns["actions"], d.candidates_[1].predict(obs))
    # top-2 gap of two actions: |log π(a1) - log π(a2)| = |2z|
    np.testing.assert_allclose(chunk.gap, np.abs(10 * (obs[:, 2] + 0.5 * obs[:, 3])), rtol=1e-4)
    q_expert = as_expert(balance, q_values=balance_logits)
    assert (
        make_distiller("viper", n_iter=1, n_trajectories=1, n_eval_episodes=1)
        .fit(q_expert, factory())
        .weighting_
        == "q_gap"
    )


def test_beta_schedule() -> None:
    d = Distiller(**{**SMALL, "n_iter": 3}, scenarios=["short"], rollout_policy="beta", beta=0.5)
    d.fit(balance, factory())
    assert [r["rollout_policy"] for r in d.history_] == ["expert", "beta=0.5", "beta=0.25"]
    d2 = Distiller(
        **{**SMALL, "n_iter": 3}, scenarios=["short"], rollout_policy="beta", beta=[1.0, 0.3]
    )
    d2.fit(balance, factory())
    assert [r["rollout_policy"] for r in d2.history_] == ["expert", "beta=0.3", "beta=0.3"]


def test_training_set_draw_and_weights() -> None:
    rng = np.random.default_rng(0)
    data = AggregatedDataset(
        [
            Chunk.from_arrays(
                rng.normal(size=(100, 3)), rng.integers(0, 2, 100), gap=np.linspace(0, 1, 100)
            )
        ]
    )
    X_all = data.take()[0]
    d = Distiller(sample_size=30, weight_epsilon=0.05)
    X, _y, w, draw = d._draw(data, "q_gap", seed=1)
    assert X.shape == (30, 3) and w.shape == (30,)
    assert draw.stages[0]["drawn"] == 30 and len(draw.holdout_rows) == 0
    rows = [int(np.flatnonzero((X_all == x).all(1))[0]) for x in X]
    assert len(set(rows)) == 30  # without replacement
    np.testing.assert_allclose(w, np.maximum(np.linspace(0, 1, 100)[rows], 0.05), rtol=1e-6)
    X2 = d._draw(data, "q_gap", seed=1)[0]
    np.testing.assert_array_equal(X, X2)  # seeded
    assert Distiller(sample_size=None)._draw(data, "none", seed=0)[0].shape == (100, 3)
    assert Distiller(sample_size=None, max_samples=20)._draw(data, "none", seed=0)[0].shape == (
        20,
        3,
    )
    Xr, _, wr, _ = Distiller(sample_size=500, weight_application="resample")._draw(
        data, "q_gap", seed=0
    )
    # with replacement, weights in the draw; no more rows than D has (VIPER's min(max, |D|))
    assert Xr.shape == (100, 3) and wr is None
    picked = [int(np.flatnonzero((X_all == x).all(1))[0]) for x in Xr]
    assert np.mean(picked) > 60  # heavier rows are drawn more often


def _two_stage_data(n0: int = 300, n1: int = 100) -> AggregatedDataset:
    rng = np.random.default_rng(1)
    chunks = []
    for t, n in enumerate((n0, n1)):
        chunks.append(
            Chunk.from_arrays(
                rng.normal(size=(n, 2)) + 10 * t,
                rng.integers(0, 2, n),
                columns={"episode": np.arange(n) % 10},
                episodes={"seed": np.arange(10)},
                meta={"iteration": t},
            )
        )
    return AggregatedDataset(chunks)


def test_stage_weights_set_each_stage_share_of_d_prime() -> None:
    data = _two_stage_data()
    stage = np.repeat([0, 1], [300, 100])
    d = Distiller(sample_size=4000, stage_weights="linear")
    from msviper_gym.distill.sampling import stage_weights

    w = stage_weights("linear", 2)
    np.testing.assert_allclose(w, [1 / 3, 2 / 3])
    np.testing.assert_allclose(stage_weights("linear", 4), [0.1, 0.2, 0.3, 0.4])
    np.testing.assert_allclose(stage_weights([1, 3], 2), [0.25, 0.75])
    assert stage_weights("data", 3) is None
    X, _, _, draw = d._draw(
        data, "none", seed=0, stage_of_row=stage, n_stages=2, scenarios=["a", "b"], weights=w
    )
    # D' is as large as D (400 rows), drawn with replacement: about 1/3 from a, 2/3 from b
    assert X.shape[0] == 400
    share_b = float(np.mean(X[:, 0] > 5))
    assert 0.6 < share_b < 0.73
    assert [(s["scenario"], round(s["weight"], 3), s["samples"]) for s in draw.stages] == [
        ("a", 0.333, 300),
        ("b", 0.667, 100),
    ]
    # "data" keeps D's own proportions (3:1)
    X, _, _, draw = Distiller(sample_size=None)._draw(
        data, "none", seed=0, stage_of_row=stage, n_stages=2, scenarios=["a", "b"]
    )
    assert float(np.mean(X[:, 0] > 5)) == 0.25 and draw.stages[1]["weight"] == 0.25


def test_holdout_is_whole_trajectories_never_trained_on() -> None:
    data = _two_stage_data()
    d = Distiller(sample_size=None, holdout_fraction=0.2, seed=3)
    where = dict(stage_of_row=np.repeat([0, 1], [300, 100]), n_stages=2, scenarios=["a", "b"])
    X, _, _, draw = d._draw(data, "none", seed=0, **where)
    episode = np.concatenate([c.columns["episode"] for c in data])
    chunk = np.repeat([0, 1], [300, 100])
    pairs = zip(chunk[draw.holdout_rows], episode[draw.holdout_rows], strict=True)
    held = {(int(c), int(e)) for c, e in pairs}
    assert len(held) == 4  # 2 of the 10 trajectories of each chunk
    for c in (0, 1):  # whole trajectories: every row of a held-out episode is held out
        rows = np.flatnonzero(chunk == c)
        out = np.isin(episode[rows], [e for cc, e in held if cc == c])
        assert out.sum() == np.isin(rows, draw.holdout_rows).sum()
    assert X.shape[0] == 400 - len(draw.holdout_rows)
    again = d._draw(data, "none", seed=5, **where)[3]
    np.testing.assert_array_equal(again.holdout_rows, draw.holdout_rows)  # by (seed, iteration)


def test_budget_is_spread_over_stages_final_stages_first() -> None:
    d = Distiller(budget=10, n_trajectories=2)
    plan = d._plan(["a", "b", "c"])  # 5 iterations: a 1, b 2, c 2
    assert [(e, m) for e, _, _, m in plan] == [("a", 2), ("b", 2), ("b", 2), ("c", 2), ("c", 2)]
    assert [p for _, _, p, _ in plan] == [0, 1, 1, 2, 2]
    assert Distiller(budget=12, n_trajectories="all")._plan(["a", "b"]) == [
        ("a", 0, 0, 6),
        ("b", 0, 1, 6),
    ]
    assert len(Distiller(n_iter=3)._plan(["a", "b"])) == 6  # no budget: N per stage
    with pytest.raises(DistillerParamError, match="multiple of n_trajectories=4"):
        Distiller(budget=10, n_trajectories=4)._plan(["a"])
    with pytest.raises(DistillerParamError, match="at least one iteration per stage"):
        Distiller(budget=2, n_trajectories=2)._plan(["a", "b"])


def test_budget_run_labels_the_budget_and_records_it() -> None:
    d = Distiller(**{**SMALL, "n_iter": None}, budget=6, scenarios=["short", "long"])
    d.fit(balance, factory())
    assert [r["scenario"] for r in d.history_] == ["short", "long", "long"]
    assert sum(r["n_trajectories"] for r in d.history_) == 6
    assert d.dataset_["n_episodes"] == 6


def test_capacity_auto_picks_the_best_hold_out_fidelity() -> None:
    expert = as_expert(balance, log_probs=balance_logits)
    d = Distiller(
        **{**SMALL, "max_depth": None, "n_iter": 2, "n_trajectories": 4},
        scenarios=["long"],
        weighting="auto",
        holdout_fraction=0.25,
        max_leaf_nodes="auto",
        capacity_grid=[2, 4, 16],
    ).fit(expert, factory())
    for row in d.history_:
        search = row["capacity_search"]
        assert [c["max_leaf_nodes"] for c in search] == [2, 4, 16]
        best = max(search, key=lambda c: c["fidelity"])  # first of the best: the smallest
        assert row["max_leaf_nodes"] == best["max_leaf_nodes"]
        assert row["fidelity"] == best["fidelity"] and row["nodes"] == best["nodes"]
        assert row["nodes"] <= 2 * row["max_leaf_nodes"] - 1
        assert row["holdout_samples"] > 0 and row["capacity_rule"] == "auto"
    cand = d.selection_["candidates"]
    assert [c["fidelity"] for c in cand] == [r["fidelity"] for r in d.history_]
    assert cand[0]["stages"][0]["scenario"] == "long"


def test_fixed_capacity_caps_leaves_and_reports_fidelity() -> None:
    d = Distiller(
        **{**SMALL, "max_depth": None}, scenarios=["long"], max_leaf_nodes=3, holdout_fraction=0.5
    ).fit(balance, factory())
    assert all(r["leaves"] <= 3 and r["max_leaf_nodes"] == 3 for r in d.history_)
    assert all(0 <= r["fidelity"] <= 1 for r in d.history_)
    plain = Distiller(**SMALL, scenarios=["long"]).fit(balance, factory())
    assert all(r["fidelity"] is None and r["holdout_samples"] == 0 for r in plain.history_)


@pytest.mark.parametrize(
    "settings, match",
    [
        ({"max_leaf_nodes": "big"}, r"max_leaf_nodes='big' is not valid; expected an integer >= 2"),
        ({"max_leaf_nodes": 1}, "max_leaf_nodes=1 is not valid"),
        ({"max_leaf_nodes": "auto"}, "needs holdout_fraction > 0"),
        ({"capacity_grid": []}, r"capacity_grid=\[\] is not valid"),
        ({"stage_weights": "linaer"}, r"stage_weights='linaer' is not valid.*'linear'\?"),
        ({"stage_weights": [1, -1]}, r"stage_weights=\[1, -1\] is not valid"),
        ({"stage_weights": [1, 2, 3]}, "has 3 weights but E has 2 stages"),
        ({"holdout_fraction": 1.0}, r"holdout_fraction=1.0 is not valid; expected a number"),
        ({"n_trajectories": "most"}, "n_trajectories='most' is not valid"),
        ({"n_trajectories": "all"}, "needs a budget"),
        ({"budget": 4}, "give n_iter or budget, not both"),
    ],
)
def test_bad_capacity_weights_and_budget_get_one_line_errors(settings: dict, match: str) -> None:
    with pytest.raises(DistillerParamError, match=match) as info:
        Distiller(**{**SMALL, **settings}, scenarios=["short", "long"]).fit(balance, factory())
    assert "\n" not in str(info.value)


def test_halving_selection_spends_trials_on_the_better_half() -> None:
    d = Distiller(
        **{**SMALL, "n_iter": 4, "n_eval_episodes": 4}, scenarios=["long"], selection="halving"
    )
    d.fit(balance, factory())
    rounds = d.selection_["rounds"]
    assert [r["trials"] for r in rounds] == [1, 2, 4]
    assert [len(r["candidates"]) for r in rounds] == [4, 2, 1]
    assert all(r["eval_episodes"] == 1 for r in d.history_)
    assert d.best_index_ == rounds[-1]["candidates"][0]
    assert set(rounds[1]["candidates"]) <= set(rounds[0]["candidates"])


# ---------------------------------------------------------------------------- presets
def test_presets() -> None:
    with pytest.raises(
        UnknownPresetError, match=r"'msviper', 'ssviper', 'viper'.*'bc'.*Did you mean 'msviper'"
    ):
        make_distiller("msvipr")
    with pytest.raises(UnknownPresetError, match="Did you mean 'n_iter'"):
        make_distiller("msviper", n_iters=3)
    shared = ("budget", "max_leaf_nodes", "holdout_fraction", "n_eval_episodes", "eval_scenarios")
    for name in ("msviper", "ssviper", "viper", "bc", "bc-aggregated"):
        d = make_distiller(name)
        assert tuple(getattr(d, k) for k in shared) == (400, 128, 0.1, 20, "final"), name
        assert d.selection == "best"
    m = make_distiller("msviper")
    assert (m.n_iter, m.n_trajectories, m.sample_size) == (None, 10, 30_000)
    assert (m.rollout_policy, m.weighting, m.stage_weights, m.scenario_subset) == (
        "student",
        "auto",
        "linear",
        "all",
    )
    ss = make_distiller("ssviper")
    assert ss.scenario_subset == "final" and ss.rollout_policy == "student"
    v = make_distiller("viper")
    assert (v.weight_application, v.max_depth, v.max_samples, v.sample_size) == (
        "resample",
        12,
        200_000,
        None,
    )
    ref = make_distiller("viper-reference")
    ref_settings = (ref.n_iter, ref.budget, ref.max_leaf_nodes, ref.selection)
    assert ref_settings == (80, None, None, "halving")
    bca = make_distiller("bc-aggregated")
    assert (bca.rollout_policy, bca.weighting, bca.stage_weights) == ("expert", "none", "data")
    # overriding the run's size drops the budget
    small = make_distiller("msviper", n_iter=3)
    assert (small.n_iter, small.budget) == (3, None)
    assert make_distiller("msviper", budget=40).budget == 40
    ss = make_distiller("ssviper", **{**SMALL, "n_iter": 1}, scenarios=["short", "long"]).fit(
        as_expert(balance, log_probs=balance_logits), factory()
    )
    assert ss.scenarios_ == ["long"] and len(ss.history_) == 1
    bc = make_distiller("bc", n_trajectories=2, n_eval_episodes=1).fit(balance, factory())
    assert len(bc.history_) == 1 and bc.history_[0]["n_trajectories"] == 2
    bc = make_distiller("bc", budget=4, n_eval_episodes=1, holdout_fraction=0).fit(
        balance, factory()
    )
    assert len(bc.history_) == 1 and bc.history_[0]["n_trajectories"] == 4
    assert bc.history_[0]["train_samples"] == bc.history_[0]["samples"]


def test_bc_aggregated_restores_the_former_msviper_exactly() -> None:
    old = Distiller(**SMALL, scenarios=["short", "long"], seed=2).fit(balance, factory())
    new = make_distiller(
        "bc-aggregated",
        **SMALL,
        scenarios=["short", "long"],
        seed=2,
        max_leaf_nodes=None,
        eval_scenarios="all",
        holdout_fraction=0,
    ).fit(balance, factory())
    assert [t.to_dict() for t in new.candidates_] == [t.to_dict() for t in old.candidates_]
    assert strip(new.history_) == strip(old.history_)


def test_msviper_preset_runs_dagger_over_stages_with_stage_weights() -> None:
    expert = as_expert(balance, log_probs=balance_logits)
    d = make_distiller(
        "msviper",
        scenarios=["short", "long"],
        budget=8,
        n_trajectories=2,
        trajectory_length=40,
        n_eval_episodes=2,
        max_leaf_nodes=4,
    ).fit(expert, factory())
    h = d.history_
    assert [r["scenario"] for r in h] == ["short", "short", "long", "long"]
    assert [r["rollout_policy"] for r in h] == ["expert", "student", "student", "student"]
    assert d.weighting_ == "logprob_top2" and d.eval_scenarios_ == ["long"]
    assert [s["weight"] for s in h[-1]["stages"]] == pytest.approx([1 / 3, 2 / 3])
    assert [s["weight"] for s in h[0]["stages"]] == [1.0]  # only the stages with samples
    assert all(r["leaves"] <= 4 and r["fidelity"] is not None for r in h)
    assert {t["scenario"] for r in h for t in r["eval_trials"]} == {"long"}


# ---------------------------------------------------------------------------- env metadata
class Tagged(gym.Wrapper):
    """CartPole with a feature layout and a named action table, as msviper-gym envs have."""

    def __init__(self, env: gym.Env) -> None:
        super().__init__(env)
        from msviper_gym.layout import FeatureLayout

        self.feature_layout = FeatureLayout.from_names(["x", "v", "theta", "omega"], group="state")
        self.action_table = type(
            "Table", (), {"names": ("left", "right"), "fractions": np.array([[0, -1.0], [0, 1.0]])}
        )()


def make_tagged(scenario, seed):
    return Tagged(gym.make("CartPole-v1", max_episode_steps=40))


def test_layout_and_action_names_reach_the_tree() -> None:
    d = Distiller(**{**SMALL, "n_iter": 1}).fit(balance, make_tagged)
    tree = d.tree_
    assert list(tree.feature_names) == ["x", "v", "theta", "omega"]
    assert list(tree.action_names) == ["left", "right"]
    assert [r["group"] for r in tree.layout] == ["state"] * 4
    assert tree.metadata["distiller"]["iteration"] == 0
    # the action table's turns feed the oscillation metric of the evaluation trials
    assert d.history_[0]["eval_trials"][0]["oscillation"] is not None


# ---------------------------------------------------------------------------- run dir, resume
class CrashingFactory:
    """CartPole scenarios; raises after ``crash_after`` env creations (None: never)."""

    def __init__(self, crash_after: int | None = None) -> None:
        self.crash_after, self.calls = crash_after, 0

    def __call__(self, scenario, seed):
        self.calls += 1
        if self.crash_after is not None and self.calls > self.crash_after:
            raise RuntimeError("simulated crash")
        return gym.make("CartPole-v1", max_episode_steps={"short": 30, "long": 60}[scenario])

    def describe(self) -> str:
        return "CartPole short/long"


def test_resumed_run_equals_uninterrupted_run(tmp_path) -> None:
    settings = dict(**SMALL, scenarios=["short", "long"], seed=4)
    full = Distiller(**settings, run_dir=str(tmp_path / "full")).fit(balance, CrashingFactory())
    # probes: 2 envs; then per iteration one rollout env + 2 evaluation envs; crash in iteration 2
    with pytest.raises(RuntimeError, match="simulated crash"):
        Distiller(**settings, run_dir=str(tmp_path / "cut")).fit(
            balance, CrashingFactory(2 + 3 * 2 + 1)
        )
    assert len((tmp_path / "cut" / "history.jsonl").read_text().splitlines()) == 2
    # the resumed run may use another backend: results do not depend on it
    resumed = Distiller(**settings, run_dir=str(tmp_path / "cut"), backend="process", n_workers=2)
    resumed.fit(balance, CrashingFactory(), resume=True)
    assert strip(resumed.history_) == strip(full.history_)
    assert [t.to_dict() for t in resumed.candidates_] == [t.to_dict() for t in full.candidates_]
    assert resumed.best_index_ == full.best_index_
    assert resumed.dataset_ == full.dataset_


def test_run_dir_guards(tmp_path) -> None:
    with pytest.raises(DistillerParamError, match="needs run_dir"):
        Distiller(**SMALL).fit(balance, factory(), resume=True)
    run = str(tmp_path / "run")
    Distiller(**{**SMALL, "n_iter": 1}, scenarios=["short"], run_dir=run).fit(balance, factory())
    with pytest.raises(RunDirError, match="already holds a distillation run"):
        Distiller(**{**SMALL, "n_iter": 1}, scenarios=["short"], run_dir=run).fit(
            balance, factory()
        )
    blocker = tmp_path / "file"
    blocker.write_text("x")
    calls = CrashingFactory()
    with pytest.raises(RunDirError, match="not writable"):
        Distiller(**SMALL, run_dir=str(blocker / "sub")).fit(balance, calls)
    assert calls.calls == 0  # refused before any env was made


def test_process_backend_gives_the_same_distillation() -> None:
    settings = dict(**SMALL, scenarios=["short", "long"], seed=5)
    a = Distiller(**settings).fit(balance, factory())
    b = Distiller(**settings, backend="process", n_workers=2).fit(balance, factory())
    assert strip(a.history_) == strip(b.history_)
    assert a.tree_.to_dict() == b.tree_.to_dict()


@pytest.mark.slow
def test_ray_backend_distillation() -> None:
    ray = pytest.importorskip("ray")
    ray.init(num_cpus=1, include_dashboard=False, log_to_driver=False)
    try:
        settings = dict(**{**SMALL, "n_iter": 1}, scenarios=["short", "long"], seed=6)
        a = Distiller(**settings).fit(balance, factory())
        b = Distiller(**settings, backend="ray", n_workers=1).fit(balance, factory())
        assert strip(a.history_) == strip(b.history_)
        assert a.tree_.to_dict() == b.tree_.to_dict()
    finally:
        ray.shutdown()
