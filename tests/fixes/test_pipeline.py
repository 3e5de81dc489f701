"""The fix pipeline: running plugins with the contract's checks (msviper_gym.fixes.pipeline)."""

from __future__ import annotations

from collections.abc import Mapping
from pathlib import Path
from typing import Any, ClassVar

import numpy as np
import pytest

from msviper_gym.fixes import discovery
from msviper_gym.fixes.contract import (
    DetectionContext,
    Finding,
    Findings,
    InvalidModificationError,
    PluginRuntimeError,
)
from msviper_gym.fixes.pipeline import (
    SeedOverlapError,
    apply_modifier,
    detect_tree,
    fix_tree,
    run_detector,
)
from msviper_gym.fixes.testing import synthetic_context, synthetic_tree

FROM_FAKE = "from distribution fake-msviper-plugins"


def test_runtime_faults_name_the_distribution(fake_dist: Path) -> None:
    """The case of the issue: a plugin raising in detect/modify, or an invalid edit, was named
    by its Python package (``fake_msviper_plugins``), not its distribution as load failures
    are."""
    reg = discovery.discover(warn=False)
    ctx = DetectionContext.for_tree(synthetic_tree())
    with pytest.raises(PluginRuntimeError) as err:
        run_detector(reg.get_detector("fake-crash"), ctx)
    assert str(err.value) == f"detector 'fake-crash' {FROM_FAKE} raised ZeroDivisionError: oops"
    with pytest.raises(PluginRuntimeError) as err:
        apply_modifier(reg.get_modifier("fake-crash"), Findings("x", [Finding(0)]), ctx)
    assert str(err.value) == f"modifier 'fake-crash' {FROM_FAKE} raised KeyError: 'lost'"
    with pytest.raises(InvalidModificationError) as err:
        apply_modifier(reg.get_modifier("fake-corrupt"), Findings("x", [Finding(0)]), ctx)
    assert str(err.value).startswith(
        f"modifier 'fake-corrupt' {FROM_FAKE} produced an invalid tree, refused: "
    )
    # the same through fix_tree, by name
    with pytest.raises(PluginRuntimeError, match=f"detector 'fake-crash' {FROM_FAKE}"):
        fix_tree(synthetic_tree(), "fake-crash", registry=reg)


def test_a_plugin_outside_any_distribution_is_named_by_its_module() -> None:
    class Broken:
        name = "broken"
        description = "returns a list"

        def detect(self, context: DetectionContext) -> Any:
            return []

    with pytest.raises(PluginRuntimeError) as err:
        run_detector(Broken(), DetectionContext.for_tree(synthetic_tree()))
    assert str(err.value) == (
        f"detector 'broken' (module {__name__}, not from an installed distribution) returned "
        "list; detect() must return Findings"
    )


class Reads:
    """A detector and modifier pair that read their options from ``context.options``."""

    name = "reads"
    description = "records the options it sees"
    options: Mapping[str, Any] = {"depth": 2, "mode": "fast"}

    def detect(self, context: DetectionContext) -> Findings:
        leaf = int(context.tree.is_leaf.nonzero()[0][0])
        return Findings(self.name, [Finding(leaf)], {"seen": dict(context.options)})


class ReadsToo:
    name = "reads"
    description = "records the options it sees"
    options: Mapping[str, Any] = {"z": False}

    def modify(self, tree: Any, findings: Findings, context: DetectionContext) -> dict[str, Any]:
        return {"z": context.options["z"], "seen": sorted(context.options)}


def test_declared_defaults_are_in_context_options() -> None:
    """The case of the issue: a plugin reading ``context.options["depth"]`` for an option it
    declares got a KeyError unless the user gave it."""
    ctx = DetectionContext.for_tree(synthetic_tree())
    found = run_detector(Reads(), ctx)
    assert found.summary["seen"] == {"depth": 2, "mode": "fast"}
    ctx = DetectionContext.for_tree(synthetic_tree(), options={"mode": "slow"})
    assert run_detector(Reads(), ctx).summary["seen"] == {"depth": 2, "mode": "slow"}
    assert dict(ctx.options) == {"mode": "slow"}
    change = apply_modifier(ReadsToo(), found, ctx)
    assert change.notes == {"z": False, "seen": ["mode", "z"]}
    assert detect_tree(synthetic_tree(), Reads(), options={"depth": 5}).summary["seen"] == {
        "depth": 5, "mode": "fast",
    }


def test_the_report_records_the_options_used() -> None:
    """The case of the issue: the report's "options" held only the options given, not the
    values the plugins ran with."""
    report = fix_tree(synthetic_tree(), Reads(), ReadsToo(), options={"mode": "slow"})
    d = report.to_dict()
    assert d["options"] == {"mode": "slow", "depth": 2, "z": False}
    assert d["options_given"] == {"mode": "slow"}
    assert report.options == {"mode": "slow"}
    assert "- options: {'mode': 'slow', 'depth': 2, 'z': False} (defaults: depth, z)" in (
        report.to_markdown()
    )


@pytest.mark.usefixtures("clean_env")
def test_evaluation_seeds_must_be_held_out() -> None:
    ctx = synthetic_context()
    with pytest.raises(SeedOverlapError, match=r"evaluation seeds 2\.\.4 overlap"):
        fix_tree(ctx.tree, "oscillation", make_env=ctx.make_env, n_episodes=3, eval_seed=2)


# --------------------------------------------------------------------------- action options
class PicksActions:
    """A detector whose ``stop_actions`` and ``spin`` options are actions; it records what it
    was given and whether it ran."""

    name = "picks-actions"
    description = "records its action options"
    needs_env = True
    options: Mapping[str, Any] = {"stop_actions": None, "spin": None, "window": 3}
    action_options = ("stop_actions", "spin")
    calls: ClassVar[list[dict[str, Any]]] = []

    def detect(self, context: DetectionContext) -> Findings:
        PicksActions.calls.append(dict(context.options))
        return Findings(self.name, [], {})


@pytest.fixture
def picks() -> PicksActions:
    PicksActions.calls = []
    return PicksActions()


BAD_ACTION_OPTIONS = [
    ({"stop_actions": 99}, r"^option 'stop_actions': action 99 is out of range; "
     r"the env has 15 actions: ids 0\.\.14, names 'fwd\+right', 'spin\+right', 'fwd', 'stop'"),
    ({"stop_actions": -1}, r"^option 'stop_actions': action -1 is out of range; the env has 15"),
    ({"stop_actions": [1, 3, 15]}, r"^option 'stop_actions': action 15 is out of range"),
    ({"spin": "spin-left"}, r"^unknown action 'spin-left' in option 'spin' \(the env has 15 "
     r"actions: ids 0\.\.14 or these names\); expected one of \['fwd\+right', .*"
     r"Did you mean 'spin\+left'\?$"),
    ({"stop_actions": ["stop", "stpo"]}, r"^unknown action 'stpo' .*Did you mean 'stop'\?$"),
    ({"spin": 2.0}, r"^option 'spin': expected an action id or name, got 2\.0 \(float\); "
     r"the env has 15 actions"),
    ({"spin": True}, r"^option 'spin': expected an action id or name, got True \(bool\)"),
]


@pytest.mark.usefixtures("clean_env")
@pytest.mark.parametrize(("options", "message"), BAD_ACTION_OPTIONS)
def test_action_options_outside_the_envs_actions_are_refused_before_detection(
    picks, options, message
) -> None:
    """The case of the issue: ``msviper detect ... --option stop_actions=99`` exited 0."""
    from msviper_gym.fixes.contract import OptionError

    ctx = synthetic_context()
    with pytest.raises(OptionError, match=message):
        detect_tree(ctx.tree, picks, make_env=ctx.make_env, n_episodes=2, options=options)
    with pytest.raises(OptionError, match=message):
        fix_tree(ctx.tree, picks, "freezing", make_env=ctx.make_env, n_episodes=2,
                 options=options)  # fmt: skip
    assert picks.calls == []  # refused before the detector ran (and so before any episode)


@pytest.mark.usefixtures("clean_env")
def test_action_names_become_ids_and_the_report_records_the_ids(picks) -> None:
    ctx = synthetic_context()
    options = {"stop_actions": ["stop", 6, np.int64(1)], "spin": "spin+left", "window": 5}
    detect_tree(ctx.tree, picks, make_env=ctx.make_env, n_episodes=2, options=options)
    assert picks.calls[-1] == {"stop_actions": [3, 6, 1], "spin": 5, "window": 5}
    report = fix_tree(ctx.tree, picks, "freezing", make_env=ctx.make_env, n_episodes=2,
                      eval_episodes=2, options={"spin": "stop"})  # fmt: skip
    assert picks.calls[-1]["spin"] == 3 and picks.calls[-1]["stop_actions"] is None
    assert report.options == {"spin": 3}
    detect_tree(ctx.tree, picks, make_env=ctx.make_env, n_episodes=2, options={"spin": None})
    assert picks.calls[-1]["spin"] is None  # the plugin's default stays its own


def test_without_an_env_action_options_are_checked_against_the_table_in_use(picks) -> None:
    from msviper_gym.actions import STANDARD_ACTIONS
    from msviper_gym.fixes.contract import OptionError

    class Offline(PicksActions):
        needs_env = False

    picks = Offline()
    tree = synthetic_tree()
    with pytest.raises(OptionError, match=r"the 'expanded' action table has 15 actions: ids 0\.\.14"):
        detect_tree(tree, picks, options={"spin": 15})
    with pytest.raises(OptionError, match=r"the 'standard' action table has 6 actions: ids 0\.\.5, "
                       r"names 'fwd\+right', 'spin\+right', 'fwd', 'stop', 'fwd\+left', 'spin\+left'$"):  # fmt: skip
        detect_tree(tree, picks, options={"spin": 6}, actions=STANDARD_ACTIONS)
    detect_tree(tree, picks, options={"spin": "spin+left"}, actions=STANDARD_ACTIONS)
    assert picks.calls[-1]["spin"] == 5


def test_an_env_without_action_names_takes_ids_only(picks) -> None:
    import gymnasium as gym

    from msviper_gym.fixes.contract import OptionError

    class Plain(gym.Env):
        observation_space = gym.spaces.Box(-1.0, 1.0, (synthetic_tree().n_features,))
        action_space = gym.spaces.Discrete(4)

        def reset(self, *, seed=None, options=None):
            super().reset(seed=seed)
            return self.observation_space.sample(), {}

        def step(self, action):
            return self.observation_space.sample(), 0.0, True, False, {}

    def make(scenario: Any, seed: int) -> gym.Env:
        return Plain()

    with pytest.raises(OptionError, match=r"^option 'spin': action 'stop' is a name, but the env "
                       r"has 4 actions: ids 0\.\.3 \(no names\); give an action id$"):  # fmt: skip
        detect_tree(synthetic_tree(), picks, make_env=make, options={"spin": "stop"})
    with pytest.raises(OptionError, match=r"action 4 is out of range; the env has 4 actions"):
        detect_tree(synthetic_tree(), picks, make_env=make, options={"spin": 4})
    assert picks.calls == []


def test_the_built_in_plugins_declare_their_action_options() -> None:
    from msviper_gym.fixes import FreezingDetector, FreezingModifier
    from msviper_gym.fixes.contract import contract_problems
    from msviper_gym.verify.repair import VerifiedRepairModifier

    assert FreezingDetector.action_options == ("stop_actions",)
    assert FreezingModifier.action_options == ("right_action", "left_action")
    assert VerifiedRepairModifier.action_options == ("allowed_actions",)

    class Undeclared(PicksActions):
        action_options = ("stop_actions", "speed")

    class NotATuple(PicksActions):
        action_options = "stop_actions"

    assert contract_problems(PicksActions(), "detector") == []
    assert contract_problems(Undeclared(), "detector") == [
        "member 'action_options' names options that 'options' does not declare: ['speed']"
    ]
    assert contract_problems(NotATuple(), "detector") == [
        "member 'action_options' must be a tuple of option names, got 'stop_actions'"
    ]


@pytest.mark.usefixtures("clean_env")
@pytest.mark.parametrize(("mapping", "message"), [
    ({"3": 99}, r"^option 'mapping' maps to action 99, which is out of range: the env has 15 "
     r"actions \(ids 0\.\.14; 'expanded' table\)$"),
    ({20: 1}, r"^option 'mapping' maps action 20, which is out of range: the env has 15"),
    ({"2": -1}, r"^option 'mapping' maps to action -1, which is out of range"),
    ({"fwd": 3}, r"^option 'mapping' must map action ids, got 'fwd': 3$"),
    ("fastest", r"^option 'mapping' must be 'reduced', 'paper' or a dict of action ids"),
])
def test_the_vibration_mapping_is_checked_against_the_envs_actions_before_detection(
    picks, mapping, message
) -> None:
    """The vibration modifier's ``mapping`` (``--option mapping={"3": 99}``) is refused before
    the detector runs, by the modifier's own ``check_options``; before, a bad target was found
    only after the detection episodes and a bad source action never."""
    from msviper_gym.fixes.contract import OptionError
    from msviper_gym.fixes.vibration import VibrationSpaceModifier

    class Picks(PicksActions):
        options: ClassVar[dict[str, Any]] = {**PicksActions.options, "mapping": "reduced"}

    ctx = synthetic_context()
    with pytest.raises(OptionError, match=message):
        fix_tree(ctx.tree, Picks(), VibrationSpaceModifier(), make_env=ctx.make_env,
                 n_episodes=2, options={"mapping": mapping})  # fmt: skip
    assert PicksActions.calls == []
    fix_tree(ctx.tree, Picks(), VibrationSpaceModifier(), make_env=ctx.make_env, n_episodes=2,
             eval_episodes=2, options={"mapping": {"3": 14}})  # fmt: skip
    assert len(PicksActions.calls) == 1


def test_a_plugin_check_options_hook_sees_the_defaults_and_its_faults_are_named() -> None:
    from msviper_gym.actions import EXPANDED_ACTIONS
    from msviper_gym.fixes.contract import PluginRuntimeError
    from msviper_gym.fixes.pipeline import check_plugin_options

    seen = []

    class Hooked:
        name = "hooked"
        options: ClassVar[dict[str, Any]] = {"level": 2, "mode": "a"}

        def detect(self, context):  # pragma: no cover - not run
            raise AssertionError

        def check_options(self, options, actions, n_actions):
            seen.append((dict(options), actions.name, n_actions))
            if options["mode"] == "broken":
                raise KeyError("mode")

    check_plugin_options(Hooked(), {"mode": "b"}, EXPANDED_ACTIONS, 15)
    assert seen == [({"level": 2, "mode": "b"}, "expanded", 15)]
    with pytest.raises(PluginRuntimeError, match=r"check_options raised KeyError: 'mode'"):
        check_plugin_options(Hooked(), {"mode": "broken"}, EXPANDED_ACTIONS, 15)
    check_plugin_options(object(), {"mode": "b"}, EXPANDED_ACTIONS, 15)  # no hook: nothing to do
