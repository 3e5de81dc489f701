"""The plugin authors' checks (msviper_gym.fixes.testing, re-exported as msviper_gym.testing)."""

from __future__ import annotations

import numpy as np
import pytest

from msviper_gym.fixes import discovery
from msviper_gym.fixes.contract import DetectionContext, Finding, Findings, PluginContractError
from msviper_gym.fixes.pipeline import Modification
from msviper_gym.fixes.testing import (
    PluginCheckError,
    SyntheticNavEnv,
    build_tree,
    check_detector,
    check_modifier,
    synthetic_context,
    synthetic_layout,
    synthetic_tree,
)
from msviper_gym.tree import DecisionTree

BUILTINS = ("freezing", "oscillation", "vibration", "vibration-threshold")


@pytest.mark.parametrize("name", BUILTINS)
def test_builtins_pass_their_own_checks(name: str) -> None:
    findings = check_detector(discovery.get_detector(name))
    assert findings.detector == name and len(findings) > 0
    change = check_modifier(discovery.get_modifier(name))
    assert isinstance(change, Modification) and change.n_plus > 0


def test_synthetic_data_is_consistent() -> None:
    layout = synthetic_layout(extra_groups=["elevation", "grid"])
    assert layout.groups == ("grid", "goal", "prev_action", "imu", "elevation")
    assert layout.grid_shape() == (3, 2, 4)
    tree = synthetic_tree(layout, seed=3)
    tree.validate()
    assert tree.n_features == len(layout) and tree.layout == layout.to_list()
    assert synthetic_tree(layout, seed=3).to_dict() == tree.to_dict()
    env = SyntheticNavEnv(layout)
    obs, _ = env.reset(seed=1)
    assert env.observation_space.contains(obs)
    for _ in range(30):
        obs, _, term, trunc, info = env.step(2)
        if term or trunc:
            break
    assert term or trunc
    assert set(info) >= {"is_success", "collision", "timeout"}
    ctx = synthetic_context(with_env=False)
    assert ctx.make_env is None and ctx.layout == synthetic_layout()


class Good:
    name = "good"
    description = "flags every stop leaf"

    def detect(self, context: DetectionContext) -> Findings:
        tree = context.tree
        leaves = np.flatnonzero(tree.is_leaf & (tree.action == 3))
        return Findings(self.name, [Finding(int(i), "stop") for i in leaves])


def test_a_correct_third_party_detector_passes() -> None:
    assert check_detector(Good()).nodes


def test_missing_members_are_named_with_plugin_and_distribution() -> None:
    class NoDetect:
        name = "lazy"
        description = "x"

    with pytest.raises(PluginContractError) as err:
        check_detector(NoDetect())
    msg = str(err.value)
    assert "detector 'lazy'" in msg and "distribution" in msg and "missing member 'detect'" in msg

    class NoName:
        description = "x"

        def modify(self, tree, findings, context):
            return None

    with pytest.raises(PluginContractError, match=r"modifier NoName .*missing member 'name'"):
        check_modifier(NoName())

    class WrongSignature(Good):
        def detect(self):  # type: ignore[override]
            return Findings(self.name)

    with pytest.raises(PluginContractError, match=r"must accept \(context\)"):
        check_detector(WrongSignature())


def test_misbehaving_detectors_are_caught() -> None:
    class Mutating(Good):
        def detect(self, context):
            context.tree.set_leaf_action(int(np.flatnonzero(context.tree.is_leaf)[0]), 0)
            return Findings(self.name)

    class Random(Good):
        calls = 0

        def detect(self, context):
            Random.calls += 1
            return Findings(self.name, [Finding(Random.calls % 2, "?")])

    class OutOfRange(Good):
        def detect(self, context):
            return Findings(self.name, [Finding(10_000, "?")])

    class WrongType(Good):
        def detect(self, context):
            return [1, 2]

    class Crashing(Good):
        def detect(self, context):
            raise ZeroDivisionError("oops")

    class OtherName(Good):
        def detect(self, context):
            return Findings("someone-else")

    cases = {
        Mutating: "edited the tree",
        Random: "not deterministic",
        OutOfRange: "node 10000",
        WrongType: "must return Findings",
        Crashing: "ZeroDivisionError: oops",
        OtherName: "expected its own name",
    }
    for cls, message in cases.items():
        with pytest.raises(PluginCheckError, match=message) as err:
            check_detector(cls())
        assert "detector 'good'" in str(err.value)
        assert isinstance(err.value, AssertionError)


class SlowDown:
    name = "slowdown"
    description = "reduce every flagged leaf"

    def modify(self, tree: DecisionTree, findings: Findings, context: DetectionContext):
        for n in findings.nodes:
            tree.set_leaf_action(n, context.actions.reduced(int(tree.action[n])))
        return {"n": len(findings)}


def test_a_correct_third_party_modifier_passes() -> None:
    change = check_modifier(SlowDown())  # no detector of that name: every leaf is flagged
    assert change.findings.detector == "synthetic" and change.n_plus > 0
    change = check_modifier(SlowDown(), detector=Good())
    assert set(change.diff.changed) <= set(change.findings.nodes)
    assert check_modifier(SlowDown(), detector="freezing").findings.detector == "freezing"


def test_misbehaving_modifiers_are_caught() -> None:
    class Corrupting(SlowDown):
        def modify(self, tree, findings, context):
            tree._threshold[0] = np.nan  # behind the edit API's back
            tree._changed()

    class Eager(SlowDown):
        def modify(self, tree, findings, context):
            tree.set_leaf_action(int(np.flatnonzero(tree.is_leaf)[0]), 0)
            tree.set_leaf_action(int(np.flatnonzero(tree.is_leaf)[0]), 1)

    class BadAction(SlowDown):
        def modify(self, tree, findings, context):
            tree.add_action("warp")
            for n in findings.nodes:
                tree.set_leaf_action(n, 15)

    class BadNotes(SlowDown):
        def modify(self, tree, findings, context):
            return ["not", "a", "mapping"]

    cases = {
        Corrupting: "invalid tree",
        Eager: "although no node was flagged",
        BadAction: "only 15 actions",
        BadNotes: "returns a mapping or None",
    }
    for cls, message in cases.items():
        with pytest.raises(PluginCheckError, match=message) as err:
            check_modifier(cls())
        assert "modifier 'slowdown'" in str(err.value)


def test_build_tree_tags_leaves() -> None:
    layout = synthetic_layout()
    tree, tags = build_tree(layout, ("goal_angle", 0.0, (1, "right"), ("goal_distance", 1, 3, 5)))
    assert tree.n_nodes == 5 and tags == {"right": 1}
    x = np.zeros(len(layout))
    x[layout.index("goal_angle")] = -0.5
    assert tree.predict(x)[0] == 1 and tree.apply(x)[0] == tags["right"]


class Picky:
    name = "picky"
    description = "flags only the slow+left leaves (the synthetic tree has none)"

    def detect(self, context: DetectionContext) -> Findings:
        tree = context.tree
        leaves = np.flatnonzero(tree.is_leaf & (tree.action == 12))
        return Findings(self.name, [Finding(int(i), "slow+left") for i in leaves])


class AlwaysInvalid:
    name = "always-invalid"
    description = "breaks the tree of every flagged node"

    def modify(self, tree, findings, context):
        for n in findings.nodes:
            tree._threshold[0] = np.nan  # behind the edit API's back
            tree._changed()
            del n


def test_check_modifier_fails_when_the_detector_flags_nothing() -> None:
    """The case of the issue: a modifier that always produces an invalid tree passed, because
    the detector flagged nothing on the synthetic tree and the modifier was never exercised."""
    assert check_detector(Picky()).nodes == ()
    with pytest.raises(PluginCheckError) as err:
        check_modifier(AlwaysInvalid(), detector=Picky())
    msg = str(err.value)
    assert "modifier 'always-invalid'" in msg and "was not exercised" in msg
    assert "detector 'picky'" in msg and "flagged no node of the synthetic tree" in msg
    assert "context=DetectionContext.for_tree(tree)" in msg and "build_tree" in msg
    # given a tree the detector flags, the same modifier is exercised and caught
    tree, _ = build_tree(synthetic_layout(), ("goal_angle", 0.0, (12, "left"), 3))
    with pytest.raises(PluginCheckError, match="invalid tree"):
        check_modifier(AlwaysInvalid(), detector=Picky(), context=DetectionContext.for_tree(tree))
    # and on a given context where nothing is flagged either, it says so
    tree, _ = build_tree(synthetic_layout(), ("goal_angle", 0.0, 2, 3))
    with pytest.raises(PluginCheckError, match="flagged no node of the given context's tree"):
        check_modifier(SlowDown(), detector=Picky(), context=DetectionContext.for_tree(tree))


@pytest.mark.parametrize("kind", ["detector", "modifier"])
def test_a_name_clashing_with_a_builtin_is_rejected(kind: str) -> None:
    """The case of the issue: check_detector accepted a third-party detector named like a
    built-in, which discovery then skips in favour of the built-in."""
    class Clash(Good if kind == "detector" else SlowDown):  # type: ignore[misc]
        name = "freezing"

    check = check_detector if kind == "detector" else check_modifier
    with pytest.raises(PluginCheckError) as err:
        check(Clash())
    msg = str(err.value)
    assert f"the name 'freezing' is taken by the built-in {kind} of msviper-gym" in msg
    assert "choose another name" in msg
    builtin = getattr(discovery, f"get_{kind}")("freezing")
    check(builtin)  # the built-in itself passes
