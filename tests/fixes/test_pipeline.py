"""The fix pipeline: running plugins with the contract's checks (msviper_gym.fixes.pipeline)."""

from __future__ import annotations

from collections.abc import Mapping
from pathlib import Path
from typing import Any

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
