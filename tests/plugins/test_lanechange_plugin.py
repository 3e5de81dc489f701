"""The third-party plugin distribution plugins/msviper-gym-lanechange, used only through
discovery (it is installed into the venv by the Makefile, like any user's plugin): lane-change
oscillation in highway-env trees, found from rollouts and fixed by editing the leaves."""

from __future__ import annotations

import importlib.metadata as importlib_metadata
from pathlib import Path
from typing import Any, ClassVar

import gymnasium as gym
import numpy as np
import pytest

from msviper_gym import plugins
from msviper_gym.fixes import apply_modifier, discovery, fix_tree, run_detector
from msviper_gym.layout import FeatureLayout
from msviper_gym.plugins import DetectionContext, PluginError
from msviper_gym.testing import build_tree, check_detector, check_modifier

HIGHWAY = str(Path(__file__).resolve().parents[2] / "envs" / "highway.toml")
LEFT, IDLE, RIGHT, FASTER, SLOWER = range(5)


def test_installed_as_its_own_distribution() -> None:
    """`make` installs the plugin like a user would; without it the rest cannot run."""
    try:
        importlib_metadata.distribution("msviper-gym-lanechange")
    except importlib_metadata.PackageNotFoundError:  # pragma: no cover - depends on the venv
        pytest.fail(
            "msviper-gym-lanechange is not installed; `make test` installs it "
            "(pip install --no-deps ./plugins/msviper-gym-lanechange)"
        )


@pytest.fixture(autouse=True)
def fresh_registry(monkeypatch: pytest.MonkeyPatch) -> None:
    monkeypatch.delenv(plugins.ENV_BLOCK, raising=False)
    monkeypatch.delenv(plugins.ENV_DISABLE_AUTOLOAD, raising=False)
    monkeypatch.setattr(discovery, "_DEFAULT", None)


def _plugin_module() -> Any:
    """The plugin's module, reached through the entry point (never imported by name here)."""
    import sys

    return sys.modules[type(plugins.get_detector("lanechange")).__module__]


# ---------------------------------------------------------------------------- the predicate
def test_weaving_masks_mark_alternating_lane_changes_within_the_window() -> None:
    masks = _plugin_module().weaving_masks
    osc, rev = masks([IDLE, LEFT, IDLE, RIGHT, FASTER, FASTER, LEFT])
    assert osc.astype(int).tolist() == [0, 1, 1, 1, 0, 0, 0]
    assert rev.astype(int).tolist() == [0, 0, 0, 1, 0, 0, 0]
    # an overtake (LEFT FASTER FASTER RIGHT) is 3 steps apart: not within the default window 3
    assert not masks([LEFT, FASTER, FASTER, RIGHT])[0].any()
    assert masks([LEFT, FASTER, FASTER, RIGHT], window=4)[1].tolist() == [0, 0, 0, 1]
    # two lane changes the same way are no oscillation
    assert not masks([LEFT, LEFT, LEFT])[0].any()
    # count=3 needs LEFT RIGHT LEFT; a single reversal is not enough
    assert not masks([LEFT, RIGHT, IDLE, IDLE], count=3)[0].any()
    osc, rev = masks([LEFT, RIGHT, LEFT, IDLE], count=3)
    assert osc.tolist() == [1, 1, 1, 0] and rev.tolist() == [0, 1, 1, 0]
    assert _plugin_module().oscillation_rate([[LEFT, RIGHT], [IDLE, IDLE]]) == 0.5


# ---------------------------------------------------------------------------- a toy road
class LaneToyEnv(gym.Env):
    """Four lanes; ``ego.y`` is the lane centre (0, 1/3, 2/3, 1), ``gap`` a random distance to
    the car ahead and ``t`` the time. LANE_LEFT/LANE_RIGHT move one lane (lane 0 is the
    leftmost); FASTER on a gap under 0.2 crashes. Reward 1 per step, 0 on the crash."""

    metadata: ClassVar[dict[str, Any]] = {"render_modes": []}
    observation_space = gym.spaces.Box(-1.0, 1.0, (3,), np.float32)
    action_space = gym.spaces.Discrete(5)

    def reset(self, *, seed=None, options=None):
        super().reset(seed=seed)
        self.lane, self.t = int(self.np_random.integers(0, 4)), 0
        return self._obs(), {}

    def _obs(self):
        self.gap = float(self.np_random.uniform(0.0, 1.0))
        return np.array([self.lane / 3, self.gap, self.t / 20], np.float32)

    def step(self, action):
        action = int(action)
        crashed = action == FASTER and self.gap < 0.2
        if action == LEFT:
            self.lane = max(0, self.lane - 1)
        elif action == RIGHT:
            self.lane = min(3, self.lane + 1)
        self.t += 1
        info = {"crashed": crashed, "speed": 25.0}
        return self._obs(), 0.0 if crashed else 1.0, crashed, self.t >= 20, info


def make_toy(scenario, seed):
    env = gym.wrappers.TimeLimit(LaneToyEnv(), 20)
    env.action_space.seed(int(seed))
    return env


LAYOUT = FeatureLayout.from_names(["ego.y", "gap", "t"], "obs")
# a weaver: right of the middle go left, left of it go right, so it zig-zags around the middle;
# late in the episode (t > 0.5) the left half just drives on
WEAVER = (
    "ego.y", 0.5,
    ("t", 0.5, (RIGHT, "go_right"), (FASTER, "late")),
    ("gap", 0.2, (SLOWER, "close"), (LEFT, "go_left")),
)


def weaver_context(**kw) -> DetectionContext:
    tree, _ = build_tree(LAYOUT, WEAVER, action_names=[str(a) for a in range(5)])
    return DetectionContext.for_tree(tree, make_env=make_toy, n_episodes=4, seed=0, **kw)


def test_discovered_from_its_own_distribution() -> None:
    reg = plugins.plugin_registry()
    for kind in ("detector", "modifier"):
        info = reg.info(kind, "lanechange")
        assert info is not None and info.status == "loaded"
        assert info.distribution == "msviper-gym-lanechange" and info.version == "0.1.0"
        assert info.value.startswith("msviper_lanechange:")
    det = plugins.get_detector("lanechange")
    assert det.needs_env and det.target_metric == "lane_change_oscillation_rate"
    assert {"window", "count"} <= set(det.options)


def test_passes_the_contract_checks() -> None:
    check_detector(plugins.get_detector("lanechange"))  # the synthetic navigation tree and env
    findings = check_detector(plugins.get_detector("lanechange"), context=weaver_context())
    assert findings.items
    change = check_modifier(plugins.get_modifier("lanechange"), context=weaver_context())
    assert change.findings.detector == "lanechange" and change.n_plus >= 1


def test_flags_the_leaves_that_reverse_a_lane_change() -> None:
    context = weaver_context()
    _, tags = build_tree(LAYOUT, WEAVER)
    findings = run_detector(plugins.get_detector("lanechange"), context)
    assert set(findings.nodes) <= {tags["go_right"], tags["go_left"]} and findings.nodes
    s = findings.summary
    assert s["window"] == 3 and s["count"] == 2 and s["reversing_lane_changes"] > 0
    assert 0 < s["lane_change_oscillation_rate"] <= 1
    # the visits the modifier needs: every reversing step was issued at a flagged leaf
    visits = findings.data["visits"]
    assert set(visits.leaves[visits.reversing].tolist()) == set(findings.nodes)
    assert np.isin(visits.actions[visits.reversing], [LEFT, RIGHT]).all()


def test_the_fix_keeps_the_lane_and_the_oscillation_goes() -> None:
    module = _plugin_module()
    report = fix_tree(
        weaver_context().tree, "lanechange", make_env=make_toy, n_episodes=4, seed=0,
        eval_episodes=6, eval_seed=100,
    )
    change = report.modification
    changed = change.tree.action[change.tree.is_leaf]
    assert IDLE in changed.tolist() and change.n_plus >= 1

    def rate(tree):
        from msviper_gym.evaluation import evaluate

        run = evaluate(tree, make_toy, None, seeds=range(100, 106))
        return module.oscillation_rate([ep.actions for ep in run.recordings])

    before, after = rate(change.original), rate(change.tree)
    assert before > 0.3 and after < before
    # the oscillation found on the held-out seeds goes, not only on the detection seeds
    assert after <= 0.5 * before


def test_split_keeps_the_lane_changes_that_reverse_nothing() -> None:
    context = weaver_context(options={"split": True})
    findings = run_detector(plugins.get_detector("lanechange"), context)
    change = apply_modifier(plugins.get_modifier("lanechange"), findings, context)
    whole = apply_modifier(
        plugins.get_modifier("lanechange"), findings,
        weaver_context(options={"split": False}),
    )
    # without split every flagged leaf becomes IDLE in place: N+ = the flagged leaves
    assert whole.n_plus == len(findings) and whole.n2 == whole.n1
    for node, note in change.notes.items():
        if note.get("split"):
            kept = change.tree.action[note["kept_leaf"]]
            assert kept == context.tree.action[int(node)]  # the other side still changes lane
            assert change.tree.action[note["changed_leaf"]] == IDLE


def test_previous_replacement_and_bad_options() -> None:
    context = weaver_context(options={"replacement": "previous", "split": False})
    findings = run_detector(plugins.get_detector("lanechange"), context)
    change = apply_modifier(plugins.get_modifier("lanechange"), findings, context)
    for node in findings.nodes:
        assert change.tree.action[node] not in (LEFT, RIGHT)
    for options, match in (
        ({"window": 1}, "'window' must be an integer >= 2"),
        ({"count": "2"}, "'count' must be an integer >= 2"),
        ({"lane_left": 7}, "the tree has 5 actions"),
        ({"idle": 0}, "three different actions"),
    ):
        with pytest.raises(PluginError, match=match):
            run_detector(plugins.get_detector("lanechange"), weaver_context(options=options))
    # the action options are declared (action_options): the pipeline checks them against the
    # env's 5 actions before any episode runs
    with pytest.raises(PluginError, match=r"lane_left.*ids 0\.\.4"):
        fix_tree(context.tree, "lanechange", make_env=make_toy, options={"lane_left": 9})
    with pytest.raises(PluginError, match="'replacement' must be one of"):
        apply_modifier(plugins.get_modifier("lanechange"), findings,
                       weaver_context(options={"replacement": "left"}))
    with pytest.raises(PluginError, match="needs the visits"):
        apply_modifier(plugins.get_modifier("lanechange"),
                       plugins.Findings("other", [plugins.Finding(1)]), weaver_context())


@pytest.mark.slow
def test_on_highway_fast_v0_a_weaving_tree_is_found_and_fixed() -> None:
    """A hand-built weaver on the real highway-fast-v0 (the highway stage of envs/highway.toml):
    left of the line between the two middle lanes go right, else go left, so it zig-zags."""
    pytest.importorskip("highway_env")
    from msviper_gym.rollouts import ScenarioSetFactory

    factory = ScenarioSetFactory(HIGHWAY)
    layout = FeatureLayout.from_list(factory("highway", 0).feature_layout.to_list())
    lanes = factory("highway", 0).unwrapped.config["lanes_count"]
    # ego.y is normalised by the road's width (4 m lanes): between the middle lane pair
    middle = (lanes // 2 + 0.5) / lanes
    tree, tags = build_tree(layout, ("ego.y", middle, (RIGHT, "right"), (LEFT, "left")),
                            action_names=[str(a) for a in range(5)])
    module = _plugin_module()
    context = DetectionContext.for_tree(tree, make_env=factory, scenario="highway",
                                        n_episodes=2, seed=0, options={"max_steps": 12})
    findings = run_detector(plugins.get_detector("lanechange"), context)
    assert set(findings.nodes) <= {tags["right"], tags["left"]} and findings.nodes
    change = apply_modifier(plugins.get_modifier("lanechange"), findings, context,
                            n_env_actions=5)
    from msviper_gym.evaluation import evaluate

    runs = [evaluate(t, factory, "highway", seeds=[50, 51], max_steps=12)
            for t in (tree, change.tree)]
    before, after = (module.oscillation_rate([ep.actions for ep in r.recordings]) for r in runs)
    assert before > 0 and after < before
