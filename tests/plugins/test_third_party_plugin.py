"""The third-party plugin distribution plugins/msviper-gym-speedguard, used only through
discovery (it is installed into the venv by the Makefile, like any user's plugin)."""

from __future__ import annotations

import importlib.metadata as importlib_metadata

import pytest

from msviper_gym import plugins
from msviper_gym.actions import EXPANDED_ACTIONS
from msviper_gym.fixes import apply_modifier, discovery, run_detector
from msviper_gym.layout import FeatureLayout
from msviper_gym.plugins import DetectionContext, PluginUnavailableError
from msviper_gym.testing import build_tree, check_detector, check_modifier


def test_installed_as_its_own_distribution() -> None:
    """`make test` installs the plugin like a user would; without it the rest cannot run."""
    try:
        importlib_metadata.distribution("msviper-gym-speedguard")
    except importlib_metadata.PackageNotFoundError:  # pragma: no cover - depends on the venv
        pytest.fail(
            "msviper-gym-speedguard is not installed; `make test` installs it "
            "(pip install --no-deps ./plugins/msviper-gym-speedguard)"
        )


@pytest.fixture(autouse=True)
def fresh_registry(monkeypatch: pytest.MonkeyPatch) -> None:
    monkeypatch.delenv(plugins.ENV_BLOCK, raising=False)
    monkeypatch.delenv(plugins.ENV_DISABLE_AUTOLOAD, raising=False)
    monkeypatch.setattr(discovery, "_DEFAULT", None)


def test_discovered_from_its_own_distribution() -> None:
    reg = plugins.plugin_registry()
    for kind in ("detector", "modifier"):
        info = reg.info(kind, "speedguard")
        assert info is not None and info.status == "loaded"
        assert info.distribution == "msviper-gym-speedguard" and info.version == "0.1.0"
        assert info.value.startswith("msviper_speedguard:")
    assert plugins.get_detector("speedguard").target_metric == "collision_rate"


def test_passes_the_contract_checks() -> None:
    check_detector(plugins.get_detector("speedguard"))
    change = check_modifier(plugins.get_modifier("speedguard"))
    assert change.findings.detector == "speedguard"


def test_slows_full_speed_leaves_that_may_meet_an_obstacle_ahead() -> None:
    layout = FeatureLayout.navigation()  # 10 sectors: 4 and 5 are just right/left of ahead
    spec = (
        "grid[l0,r0,s4]", 0.5,
        ("grid[l0,r1,s5]", 0.5,
            ("grid[l0,r0,s5]", 0.5,
                ("grid[l0,r1,s4]", 0.5, (2, "clear_ahead"), (2, "near_right")),
                (9, "near_left")),
            (6, "slow_already")),
        ("goal_angle", 0.0, (0, "fast_blocked"), (5, "spin")),
    )
    tree, tags = build_tree(layout, spec)
    detector, modifier = plugins.get_detector("speedguard"), plugins.get_modifier("speedguard")
    ctx = DetectionContext.for_tree(tree, actions=EXPANDED_ACTIONS)
    found = run_detector(detector, ctx)
    assert set(found.nodes) == {tags["near_right"], tags["near_left"], tags["fast_blocked"]}
    assert found.summary["sectors_ahead"] == [4, 5]
    blocked = next(f for f in found if f.node == tags["fast_blocked"])
    assert blocked.evidence["cells_occupied"] == ["grid[l0,r0,s4]"]
    change = apply_modifier(modifier, found, ctx)
    assert change.tree.action[tags["near_right"]] == 6
    assert change.tree.action[tags["near_left"]] == 13
    assert change.tree.action[tags["fast_blocked"]] == 13
    assert change.tree.action[tags["clear_ahead"]] == 2
    assert change.n_plus == 3
    # guarding only the nearest ring ignores the possible obstacle in ring 1
    near = run_detector(detector, DetectionContext.for_tree(tree, options={"rings": 1}))
    assert set(near.nodes) == {tags["near_left"], tags["fast_blocked"]}


def test_can_be_blocked() -> None:
    with pytest.raises(PluginUnavailableError, match="blocked"):
        plugins.get_detector("speedguard", block="speedguard")
