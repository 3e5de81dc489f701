"""``msviper_gym.demo`` end to end on the quick budget with a hand-written expert."""

from __future__ import annotations

import json
from pathlib import Path

import numpy as np
import pytest
from PIL import Image

from msviper_gym.errors import MsviperError
from msviper_gym.experiments.demo import (
    FIX_OPTIONS,
    PIPELINE,
    QUICK_BUDGET,
    TEST_SEED_BASE,
    DemoConfig,
    DemoError,
    DemoRun,
    PolicyEntry,
    Step,
    run_demo,
)
from msviper_gym.experts import as_expert
from msviper_gym.report import ReportError
from msviper_gym.seeds import SeedRangeError, used_seeds
from msviper_gym.seeds import test_seeds as held_out_seeds
from msviper_gym.tree import DecisionTree

GOAL_ANGLE = 211  # feature index of the goal angle in the 213-feature observation
TABLE_HEADER = [
    "policy",
    "reward/ts (test)",
    "nodes",
    "depth",
    "episode time (s)",
    "success",
    "collision",
    "timeout",
]


def steer(obs: np.ndarray) -> np.ndarray:
    """A batched goal-seeking expert: turn toward the goal, else drive forward."""
    angle = obs[:, GOAL_ANGLE]
    return np.where(angle > 0.3, 4, np.where(angle < -0.3, 0, 2))


def steer_logits(obs: np.ndarray) -> np.ndarray:
    """Logits that make ``steer``'s action the likely one (for the distiller's weighting)."""
    logits = np.zeros((obs.shape[0], 15))
    logits[np.arange(obs.shape[0]), steer(obs)] = 3.0 + np.abs(obs[:, GOAL_ANGLE])
    return logits


def steering_expert():
    return as_expert(steer, log_probs=steer_logits)


def tables(text: str) -> list[tuple[list[str], list[list[str]]]]:
    """Every Markdown table of ``text`` as (header, rows)."""
    out, block = [], []
    for line in [*text.splitlines(), ""]:
        if line.startswith("|"):
            block.append([c.strip() for c in line.strip().strip("|").split(" | ")])
        elif block:
            out.append((block[0], block[2:]))
            block = []
    return out


def number(cell: str) -> float | None:
    if cell == "n/a":
        return None
    return float(cell.rstrip("%"))


def assert_png(path: Path) -> None:
    assert path.is_file() and path.stat().st_size > 5_000, path
    with Image.open(path) as img:
        img.verify()
    with Image.open(path) as img:
        assert img.format == "PNG" and min(img.size) >= 300
        colours = img.convert("RGB").getcolors(maxcolors=1 << 20)
        assert colours is None or len(colours) > 10


@pytest.fixture(scope="module")
def run(tmp_path_factory: pytest.TempPathFactory) -> DemoRun:
    out = tmp_path_factory.mktemp("demo") / "report"
    # fix_always: the fix path runs whatever the detection episodes show (the "nothing to
    # fix" path has its own test below)
    config = DemoConfig.quick_budget(out=str(out), seeds=(3,), fix_always=True)
    return run_demo(config, expert=steering_expert(), command="msviper demo --quick", verbose=False)


# ---------------------------------------------------------------------------- the report
def test_every_artefact_is_written(run: DemoRun) -> None:
    out = run.out
    expected = [
        "README.md",
        "metrics.json",
        "episodes.json",
        "plots/learning_curves.png",
        "plots/learning_curves.csv",
        "plots/msviper_tree_top.png",
        "trajectories/all.png",
        "trajectories/trajectories.json",
    ]
    fixed = "msviper_fixed" in run.policies  # the fix step edited at least one node
    trees = ("ssviper", "msviper", "msviper_fixed") if fixed else ("ssviper", "msviper")
    for name in ("expert", *trees):
        expected.append(f"trajectories/{name}.png")
    for name in trees:
        expected += [f"trees/{name}.txt", f"trees/{name}.dot", f"trees/{name}.json"]
    if run.fix is not None:
        expected += ["fix/freezing.json", "fix/freezing.md", "fix/msviper_fixed.dot",
                     "fix/before.png"]
    if fixed:
        expected += ["fix/after.png", "fix/before_after.png"]
    if run.verification.get("report") is not None:
        expected += ["verify/witness.png", "verify/verification.json"]
        expected += [f"verify/msviper_repaired.{ext}" for ext in ("txt", "dot", "json")]
    for rel in expected:
        assert (out / rel).is_file(), rel
    assert sorted(run.files.values()) == sorted(expected)
    readme = (out / "README.md").read_text()
    for rel in expected[1:]:
        assert f"({rel})" in readme, rel  # the report links every file


def test_the_results_table_parses_and_matches_the_run(run: DemoRun) -> None:
    readme = (run.out / "README.md").read_text()
    header, rows = tables(readme)[0]
    assert header == TABLE_HEADER
    names = list(run.policies)
    assert names[:3] == ["expert", "ssviper", "msviper"]
    assert [r[0] for r in rows] == [run.policies[n].label for n in names]
    for row, name in zip(rows, names, strict=True):
        summary = run.summary(name)
        assert number(row[1]) == pytest.approx(summary["reward_per_timestep"], abs=5e-4)
        assert number(row[4]) == pytest.approx(summary["mean_episode_time"], abs=5e-3)
        assert number(row[5]) == pytest.approx(100 * summary["success_rate"], abs=0.05)
        tree = run.policies[name].tree
        if tree is None:
            assert row[2] == row[3] == "n/a"
        else:
            assert number(row[2]) == tree.node_count and number(row[3]) == tree.depth
    # the every-stage table has one column per curriculum stage
    stage_header, stage_rows = next(
        t for t in tables(readme) if t[0][1:] == [f"`{s}`" for s in run.scenarios]
    )
    assert run.scenarios == ["empty", "static", "pedestrians", "crowd"]
    assert len(stage_rows) == len(run.policies) and stage_header[0] == "policy"
    assert "paper's Table I" in readme and "2651" in readme
    # a computed comparison of the two trees, whichever way it goes
    ss = run.summary("ssviper")["reward_per_timestep"]
    ms = run.summary("msviper")["reward_per_timestep"]
    expected = (
        "MSVIPER's reward/ts is higher than SSVIPER's"
        if ms - ss > 5e-4
        else "MSVIPER's reward/ts is lower than SSVIPER's"
        if ms - ss < -5e-4
        else "MSVIPER's reward/ts is equal to three decimals to SSVIPER's"
    )
    assert expected in readme
    assert f"with {run.policies['msviper'].tree.node_count} nodes" in readme
    assert "msviper demo --quick" in readme and "**Quick budget**" in readme


def test_metrics_json_is_strict_and_complete(run: DemoRun) -> None:
    def no_constants(name: str) -> None:
        raise AssertionError(f"non-strict JSON constant {name}")

    metrics = json.loads((run.out / "metrics.json").read_text(), parse_constant=no_constants)
    assert metrics["config"]["seeds"] == [3] and metrics["config"]["quick"] is True
    assert metrics["config"]["budget"] == QUICK_BUDGET["budget"]
    assert metrics["config"]["max_leaf_nodes"] == 128
    assert metrics["scenarios"] == run.scenarios and metrics["final_stage"] == "crowd"
    assert set(metrics["policies"]) == {"expert", "ssviper", "msviper"}
    for name in ("ssviper", "msviper"):
        history = metrics["distillation"][name]["history"]
        # the same budget for both: 8 trajectories of M = 2, on one stage or over four
        assert len(history) == 4
        assert all("eval_trials" not in row for row in history)
        assert metrics["policies"][name]["nodes"] == run.policies[name].tree.node_count
        assert set(metrics["policies"][name]["test"]) == set(run.scenarios)
    assert metrics["seeds"]["test_seeds"] == [TEST_SEED_BASE + 3000, TEST_SEED_BASE + 3001]
    assert metrics["seeds"]["test_disjoint_from_training_and_selection"] is True
    assert set(metrics["step_times"]) == {step.name for step in PIPELINE}
    assert metrics["wall_time"] > 0
    episodes = json.loads((run.out / "episodes.json").read_text())
    crowd = episodes["msviper"]["crowd"]["episodes"]
    assert [e["seed"] for e in crowd] == list(held_out_seeds(3, 2))


def test_test_seeds_differ_from_every_training_and_selection_seed(run: DemoRun) -> None:
    train, select = used_seeds(run.distillers)
    assert train and select
    test = set(held_out_seeds(3, QUICK_BUDGET["n_test_episodes"]))
    assert not test & train and not test & select
    # the histories really are where the seeds come from
    for d in run.distillers.values():
        for row in d.history_:
            assert row["rollout_seed"] in train
            assert {t["seed"] for t in row["eval_trials"]} <= select


def test_pictures_are_real_images(run: DemoRun) -> None:
    for rel in run.files.values():
        if rel.endswith(".png"):
            assert_png(run.out / rel)


def test_tree_files_load_and_predict_like_the_distilled_trees(run: DemoRun) -> None:
    rng = np.random.default_rng(0)
    for name in ("ssviper", "msviper"):
        tree = run.policies[name].tree
        loaded = DecisionTree.load(run.out / "trees" / f"{name}.json")
        X = rng.random((64, tree.n_features)).astype(np.float32)
        X[:, GOAL_ANGLE] = rng.uniform(-np.pi, np.pi, 64)
        np.testing.assert_array_equal(loaded.predict(X), tree.predict(X))
        assert loaded.node_count == tree.node_count
        text = (run.out / "trees" / f"{name}.txt").read_text()
        assert text.startswith("|--- ")
        assert (run.out / "trees" / f"{name}.dot").read_text().startswith("digraph")


def test_trajectories_start_from_the_same_state(run: DemoRun) -> None:
    starts = [t.poses[0] for t in run.trajectories.values()]
    assert len(starts) == 3
    for start in starts[1:]:
        np.testing.assert_array_equal(start, starts[0])
    # the trajectory is test episode 0 of the final stage, replayed with rendering
    for name, traj in run.trajectories.items():
        episode = run.evaluations[name][run.final_stage].episodes[0]
        assert episode["seed"] == traj.seed
        assert episode["length"] == traj.steps
        assert episode["reward"] == pytest.approx(traj.total_reward)
    data = json.loads((run.out / "trajectories" / "trajectories.json").read_text())
    for name, traj in run.trajectories.items():
        assert data[name]["seed"] == run.config.test_seed
        assert len(data[name]["path"]) == traj.steps + 1


# ---------------------------------------------------------------------------- the pipeline
def test_the_pipeline_is_a_list_of_named_steps() -> None:
    names = [step.name for step in PIPELINE]
    assert names == [
        "load expert",
        "distil SSVIPER",
        "distil MSVIPER",
        "detect and fix",
        "verify and repair",
        "evaluate",
        "render trajectories",
        "write report",
    ]
    assert all(callable(step.run) and step.cost(DemoConfig(), 4) > 0 for step in PIPELINE)


def test_a_step_added_to_the_pipeline_gets_its_policy_tested_and_reported(tmp_path) -> None:
    def copy_msviper(run: DemoRun) -> None:
        tree = run.policies["msviper"].tree.copy()
        run.policies["copy"] = PolicyEntry("copy", "MSVIPER copy", tree, tree=tree, source="a copy")

    k = [s.name for s in PIPELINE].index("evaluate")
    pipeline = [*PIPELINE[:k], Step("copy", copy_msviper, lambda c, n: 1.0), *PIPELINE[k:]]
    config = DemoConfig.quick_budget(
        out=str(tmp_path / "r"), curriculum=("empty", "crowd"), test_stages="final"
    )
    run = run_demo(config, expert=steering_expert(), verbose=False, pipeline=pipeline)
    readme = (run.out / "README.md").read_text()
    _, rows = tables(readme)[0]
    assert [r[0] for r in rows] == ["Expert NN", "SSVIPER", "MSVIPER", "MSVIPER copy"]
    assert rows[3][1:] == rows[2][1:]  # the copy acts exactly like the tree it copies
    assert (run.out / "trajectories" / "copy.png").is_file()
    assert (run.out / "trees" / "copy.json").is_file()
    assert "## Every stage" not in readme  # test_stages="final"
    assert run.step_times.keys() == {s.name for s in pipeline}


# ---------------------------------------------------------------------------- errors
def test_bad_settings_fail_before_any_work(tmp_path: Path) -> None:
    with pytest.raises(DemoError, match="does not exist") as info:
        run_demo(
            DemoConfig(expert=str(tmp_path / "none.zip"), out=str(tmp_path / "a")), verbose=False
        )
    assert isinstance(info.value, MsviperError) and isinstance(info.value, ValueError)
    assert not (tmp_path / "a").exists()
    with pytest.raises(DemoError, match="n_iter must be a positive integer or None"):
        DemoConfig(n_iter=0, budget=None).validate()
    with pytest.raises(DemoError, match="give n_iter or budget, not both"):
        DemoConfig(n_iter=2).validate()
    with pytest.raises(DemoError, match="max_leaf_nodes must be a positive integer"):
        DemoConfig(max_leaf_nodes=0).validate()
    with pytest.raises(DemoError, match="Did you mean 'final'"):
        DemoConfig(test_stages="finl").validate()
    with pytest.raises(DemoError, match="too large"):
        DemoConfig(seeds=(10**6,)).validate()
    with pytest.raises(DemoError, match="one seed"):
        DemoConfig(seeds=(1, 2)).validate()
    with pytest.raises(DemoError, match="at most 499 fix episodes"):
        DemoConfig(n_fix_episodes=500).validate()
    full = tmp_path / "full"
    full.mkdir()
    (full / "x").write_text("x")
    with pytest.raises(ReportError, match="not empty"):
        run_demo(DemoConfig.quick_budget(out=str(full)), expert=steering_expert(), verbose=False)


def test_held_out_seeds_sit_between_the_training_and_selection_ranges() -> None:
    seeds = held_out_seeds(0, 50)
    assert seeds.start == 3 * 2**29 and len(seeds) == 50
    assert seeds.start > 2**30 + 1000 and seeds.stop < 2**31
    assert held_out_seeds(2, 5).start == seeds.start + 2000
    with pytest.raises(SeedRangeError):
        held_out_seeds(0, 1001)
    assert DemoConfig(seeds=(4,)).test_seed == held_out_seeds(4, 1)[0]


def test_the_old_import_path_still_works() -> None:
    import msviper_gym.demo as old

    assert old.DemoConfig is DemoConfig and old.run_demo is run_demo


# ---------------------------------------------------------------------------- detect and fix
def test_the_fix_step_edits_a_copy_and_reports_before_and_after(run: DemoRun) -> None:
    from msviper_gym.tree import diff_trees

    fix = run.fix
    assert fix is not None and fix.scenario == "blockade"
    original = run.policies["msviper"].tree
    assert original.n_plus() == 0  # the distilled tree itself is left as it was
    assert diff_trees(original, fix.tree).n_plus == fix.modification.n_plus
    assert ("msviper_fixed" in run.policies) == (fix.modification.n_plus > 0)
    readme = (run.out / "README.md").read_text()
    assert "## Detect and fix: freezing in `blockade`" in readme
    _, rows = next(t for t in tables(readme) if t[0] == ["metric", "before", "after"])
    by_metric = {r[0]: r[1:] for r in rows}
    for label, key in (("freezing (paper's count)", "freezing_rate"),
                       ("stalled (no translation for 3 s)", "stall_rate"),
                       ("success", "success_rate")):
        before, after = (number(v) for v in by_metric[label])
        assert before == pytest.approx(100 * fix.before[key], abs=0.05)
        assert after == pytest.approx(100 * fix.after[key], abs=0.05)
    assert f"N+ = {fix.modification.n_plus} of N1 = {original.n_nodes}" in readme
    fix_seeds = set(range(fix.evaluation_seeds[0], fix.evaluation_seeds[-1] + 1))
    test_seeds = set(held_out_seeds(run.config.seed, run.config.n_test_episodes))
    d0, d1 = run.fix_plan["detection_seeds"]
    assert not fix_seeds & test_seeds and not fix_seeds & set(range(d0, d1 + 1))
    # the expanded env: Table II's options (slow turns, every zero-linear action stops)
    assert fix.options == FIX_OPTIONS and run.fix_plan["applied"]
    assert "stalled (no translation for 3 s)" in readme


def _tree_policy(tree: DecisionTree, run: DemoRun) -> PolicyEntry:
    from msviper_gym.policy import TreePolicy

    return PolicyEntry("msviper", "MSVIPER", TreePolicy.from_tree(tree, run.policies["msviper"]
                                                                  .policy), tree=tree)


def test_a_tree_that_never_freezes_is_not_fixed_and_the_report_says_so(run, tmp_path) -> None:
    from msviper_gym.experiments.demo import detect_and_fix, prepare
    from msviper_gym.experiments.demo_report import _fix_section

    # every leaf drives straight ahead: the detector may flag stop leaves, but the tree
    # never stops, so it neither freezes nor stalls in the detection episodes
    tree = run.policies["msviper"].tree.copy()
    for leaf in np.flatnonzero(tree.is_leaf):
        tree.set_leaf_action(int(leaf), 2)
    new = prepare(DemoConfig.quick_budget(out=str(tmp_path / "r"), seeds=(3,)),
                  expert=steering_expert(), verbose=False)
    new.actions, new.make_env = run.actions, run.make_env
    new.policies["msviper"] = _tree_policy(tree, run)
    detect_and_fix(new)
    plan = new.fix_plan
    assert plan["detection"]["freezing_rate"] == 0 and plan["detection"]["stall_rate"] == 0
    assert not plan["froze"] and not plan["applied"]
    assert new.fix is None and "msviper_fixed" not in new.policies
    text = "\n".join(_fix_section(new))
    assert "**Nothing to fix: the fix is not applied.**" in text
    assert f"flags **{plan['findings']} leaves**" in text


def test_fix_options_follow_the_env_action_set() -> None:
    from msviper_gym.actions import EXPANDED_ACTIONS, STANDARD_ACTIONS
    from msviper_gym.experiments.demo import fix_options

    options, why = fix_options(EXPANDED_ACTIONS)
    assert options == FIX_OPTIONS == {"stop_actions": [1, 3, 5, 7, 8], "rule": "forced",
                                      "right_action": 11, "left_action": 12}
    assert "drive forward" in why
    # the 6-action set has no slow turns: the paper's default rule, every id valid there
    options, why = fix_options(STANDARD_ACTIONS)
    assert options == {} and "paper's default rule" in why


def test_manifest_env_kwargs(tmp_path) -> None:
    from msviper_gym.experiments.demo import manifest_env_kwargs

    path = tmp_path / "manifest.json"
    assert manifest_env_kwargs({"env_kwargs": {"action_set": "standard"}}, path) == {
        "action_set": "standard"}
    assert manifest_env_kwargs({"env_kwargs": {}}, path) == {}
    assert manifest_env_kwargs(None, path) == {}
    with pytest.raises(DemoError, match="env_kwargs must be a mapping"):
        manifest_env_kwargs({"env_kwargs": ["standard"]}, path)


# ---------------------------------------------------------------------------- verify and repair
def test_the_first_violated_property_is_repaired_and_verified_again(run: DemoRun) -> None:
    from msviper_gym.experiments.demo import first_violated, spec_path
    from msviper_gym.verify import VIOLATED, load_spec, verify

    v = run.verification
    tree = run.policies["msviper"].tree
    spec = load_spec(spec_path(run.config.spec))
    fresh = verify(tree, spec, actions=run.actions)
    statuses = [r.status for r in fresh]
    assert VIOLATED in statuses  # the quick tree drives forward near obstacles
    chosen = first_violated(fresh)
    assert chosen.name == spec.names[statuses.index(VIOLATED)] == v["property"].name
    # the witness is a real counterexample: the tree sends it to a leaf whose action breaks it
    w = v["witness"]
    assert w.property == chosen.name and int(tree.apply(w.witness[None, :])[0]) == w.leaf
    assert_png(run.out / "verify" / "witness.png")
    # repaired through the fix pipeline: a copy, N+ from its edit log, and the property holds
    rep = v["report"]
    assert rep.modifier == "verified-repair" and tree.n_plus() == 0
    assert rep.modification.n_plus > 0
    again = verify(rep.tree, spec, actions=run.actions)
    assert again[chosen.name].holds and not fresh[chosen.name].holds
    # every property that held still holds: the repair spec keeps them
    for r in fresh:
        if r.holds:
            assert again[r.name].holds
    # "before" is the MSVIPER row of the results table (same seeds, same step cap)
    main = run.summary("msviper")
    for key in ("success_rate", "collision_rate", "reward_per_timestep"):
        assert v["measured"]["before"][key] == pytest.approx(main[key])
    readme = (run.out / "README.md").read_text()
    assert f"## Verify and repair: `{run.config.spec}`" in readme
    assert f"> **{chosen.name}** — " in readme and "![witness](verify/witness.png)" in readme
    assert f"**N+ = {rep.modification.n_plus}**" in readme
    assert "3. **Verified again: holds**" in readme and chosen.name in v["repair_spec"]
    assert set(v["repair_spec"]) == {chosen.name} | {r.name for r in fresh if r.holds}
    _, rows = next(t for t in tables(readme) if t[0] == ["property", "before", "after"])
    assert rows[statuses.index(VIOLATED)][1:] == [
        f"violated ({len(chosen.violating)} leaves)", "holds (0 leaves)"]
    data = json.loads((run.out / "verify" / "verification.json").read_text())
    assert data["property"] == chosen.name and data["repair"]["n_plus"] == rep.modification.n_plus


# ---------------------------------------------------------------------------- defaults, picture
def test_the_demo_uses_the_presets_shared_defaults() -> None:
    c = DemoConfig()
    assert (c.budget, c.max_leaf_nodes) == (400, 128)
    # N, M, n_s and n_cv are left to the presets, so the shared budget holds
    assert (c.n_iter, c.n_trajectories, c.sample_size, c.n_eval_episodes) == (None,) * 4


def test_the_trees_are_capped_and_their_size_is_reported(run: DemoRun) -> None:
    readme = (run.out / "README.md").read_text()
    ms = run.distillers["msviper"].tree_
    assert ms.n_leaves <= run.config.max_leaf_nodes
    assert f"The selected MSVIPER tree has **{ms.n_nodes} nodes** ({ms.n_leaves} leaves" in readme
    assert "our defaults (the paper gives none of them for Table I)" in readme
    assert "![the top of the MSVIPER tree](plots/msviper_tree_top.png)" in readme
    assert_png(run.out / "plots" / "msviper_tree_top.png")


def test_the_tree_picture_shows_the_top_levels_with_names_and_thresholds(tmp_path) -> None:
    from msviper_gym.report import plot_tree_top, tree_top_layout

    rng = np.random.default_rng(0)
    X = rng.normal(size=(400, 3))
    y = (X[:, 0] > 0).astype(int) * 2 + (X[:, 1] > 0.5).astype(int) + (X[:, 2] > 1).astype(int)
    from sklearn.tree import DecisionTreeClassifier

    clf = DecisionTreeClassifier(random_state=0).fit(X, y)
    tree = DecisionTree.from_sklearn(clf, feature_names=["a", "b", "c"],
                                     action_names=["v", "w", "x", "y", "z"])
    nodes = tree_top_layout(tree, max_depth=2)
    assert max(n["depth"] for n in nodes) == 2
    root = nodes[0]
    assert root["node"] == 0 and root["parent"] is None
    assert root["text"] == f"{tree.feature_names[tree.feature[0]]}\n<= {tree.threshold[0]:.3g}"
    cut = [n for n in nodes if n["cut"]]
    # every node at the limit with a subtree below says how many nodes it stands for
    assert cut and all(n["depth"] == 2 and n["text"].startswith("… → ") for n in cut)
    assert 1 + sum(1 + n["cut"] for n in nodes if n["depth"] == 2) + sum(
        1 for n in nodes if n["depth"] == 1) == tree.n_nodes
    # the yes branch (<=) is left of its parent, the no branch right
    by_id = {n["node"]: n for n in nodes}
    for n in nodes[1:]:
        assert (n["x"] < by_id[n["parent"]]["x"]) == (n["side"] == "yes")
    assert_png(plot_tree_top(tree, tmp_path / "top.png", max_depth=3))
    with pytest.raises(ReportError, match="max_depth must be an integer >= 0"):
        tree_top_layout(tree, -1)


def test_a_missing_spec_file_is_refused_before_any_work() -> None:
    with pytest.raises(DemoError, match=r"spec file 'nope\.toml' not found"):
        DemoConfig(spec="nope.toml").validate()
    DemoConfig(spec=None).validate()  # no verify-and-repair step
    DemoConfig().validate()  # the shipped spec (skipped with a note where it is not installed)


def test_the_default_spec_is_found_by_name_as_an_installed_wheel_finds_it() -> None:
    from msviper_gym import resources
    from msviper_gym.experiments.demo import DEFAULT_SPEC, spec_path

    assert spec_path(DEFAULT_SPEC) is not None
    assert spec_path("indoor-safety.toml") == resources.spec_path("indoor-safety")
    assert spec_path("specs/no-such-spec.toml") is None
    assert spec_path("/no/such/spec.toml") is None
