"""Plugin contracts and discovery from entry points (msviper_gym.plugins)."""

from __future__ import annotations

import json
import sys
import textwrap
from pathlib import Path

import numpy as np
import pytest

from msviper_gym import plugins
from msviper_gym.layout import FeatureLayout, MissingFeatureGroupError
from msviper_gym.plugins import (
    DetectionContext,
    Detector,
    Finding,
    Findings,
    MissingEnvError,
    Modifier,
    PluginContractError,
    PluginLoadWarning,
    PluginRegistry,
    PluginUnavailableError,
    UnknownOptionError,
    UnknownPluginError,
    check_options,
    contract_problems,
    discover,
)
from msviper_gym.testing import synthetic_tree

BUILTINS = ("freezing", "oscillation", "vibration", "vibration-threshold")

FAKE_MODULE = '''
from msviper_gym.plugins import Finding, Findings


class GoodDetector:
    name = "fake-good"
    description = "flags the root"

    def detect(self, context):
        return Findings(self.name, [Finding(0, "root")])


class GoodModifier:
    name = "fake-good"
    description = "does nothing"

    def modify(self, tree, findings, context):
        return None


class NoDetect:
    name = "fake-missing"
    description = "forgot its method"


class Exploding:
    name = "fake-raises"
    description = "cannot be built"

    def __init__(self):
        raise RuntimeError("no GPU here")

    def detect(self, context):
        return Findings(self.name)


class Misnamed(GoodDetector):
    name = "something-else"
'''

FAKE_ENTRY_POINTS = """
[msviper_gym.detectors]
fake-good = fake_msviper_plugins:GoodDetector
fake-missing = fake_msviper_plugins:NoDetect
fake-broken-import = no_such_module_for_msviper_tests:Thing
fake-raises = fake_msviper_plugins:Exploding
fake-misnamed = fake_msviper_plugins:Misnamed
freezing = fake_msviper_plugins:GoodDetector

[msviper_gym.modifiers]
fake-good = fake_msviper_plugins:GoodModifier
"""


@pytest.fixture
def fake_dist(tmp_path: Path, monkeypatch: pytest.MonkeyPatch) -> Path:
    """A distribution 'fake-msviper-plugins' with good and broken plugins on sys.path."""
    (tmp_path / "fake_msviper_plugins.py").write_text(FAKE_MODULE)
    info = tmp_path / "fake_msviper_plugins-1.2.3.dist-info"
    info.mkdir()
    (info / "METADATA").write_text(
        "Metadata-Version: 2.1\nName: fake-msviper-plugins\nVersion: 1.2.3\n"
    )
    (info / "entry_points.txt").write_text(textwrap.dedent(FAKE_ENTRY_POINTS))
    monkeypatch.syspath_prepend(str(tmp_path))
    monkeypatch.setattr(plugins, "_DEFAULT", None)
    monkeypatch.delenv(plugins.ENV_BLOCK, raising=False)
    monkeypatch.delenv(plugins.ENV_DISABLE_AUTOLOAD, raising=False)
    yield tmp_path
    sys.modules.pop("fake_msviper_plugins", None)


@pytest.fixture
def clean_env(monkeypatch: pytest.MonkeyPatch) -> None:
    monkeypatch.delenv(plugins.ENV_BLOCK, raising=False)
    monkeypatch.delenv(plugins.ENV_DISABLE_AUTOLOAD, raising=False)


# ----------------------------------------------------------------------------- built-ins
@pytest.mark.usefixtures("clean_env")
def test_builtins_are_discovered_through_entry_points() -> None:
    reg = discover()
    for kind in ("detector", "modifier"):
        for name in BUILTINS:
            info = reg.info(kind, name)
            assert info is not None and info.status == "loaded", (kind, name)
            assert info.distribution == "msviper-gym"
            assert info.version
            assert info.value.startswith("msviper_gym.fixes.")
    assert isinstance(reg.get_detector("freezing"), Detector)
    assert isinstance(reg.get_modifier("oscillation"), Modifier)
    assert plugins.get_detector("vibration").name == "vibration"


@pytest.mark.usefixtures("clean_env")
def test_unknown_name_lists_known_ones_and_suggests() -> None:
    with pytest.raises(UnknownPluginError) as err:
        plugins.get_detector("freezng")
    msg = str(err.value)
    assert "unknown detector 'freezng'" in msg
    for name in BUILTINS:
        assert name in msg
    assert "Did you mean 'freezing'?" in msg
    assert isinstance(err.value, LookupError)


def test_block_by_argument_and_env_variable(monkeypatch: pytest.MonkeyPatch) -> None:
    monkeypatch.delenv(plugins.ENV_DISABLE_AUTOLOAD, raising=False)
    monkeypatch.delenv(plugins.ENV_BLOCK, raising=False)
    reg = discover(block=["freezing"])
    assert reg.info("detector", "freezing").status == "blocked"
    assert reg.info("modifier", "freezing").status == "blocked"
    with pytest.raises(PluginUnavailableError, match="blocked"):
        reg.get_detector("freezing")
    with pytest.raises(PluginUnavailableError):
        plugins.get_modifier("freezing", block="freezing")
    # kind-qualified blocking
    reg = discover(block="detector:oscillation")
    assert reg.info("detector", "oscillation").status == "blocked"
    assert reg.info("modifier", "oscillation").status == "loaded"
    monkeypatch.setenv(plugins.ENV_BLOCK, "vibration, vibration-threshold")
    reg = discover()
    assert "vibration" not in reg.names("detector")
    assert "vibration-threshold" not in reg.names("modifier")
    assert "freezing" in reg.names("detector")


# ----------------------------------------------------------------------------- third-party
def test_third_party_good_and_broken_plugins_are_reported(fake_dist: Path) -> None:
    with pytest.warns(PluginLoadWarning) as record:
        reg = discover()
    warned = " ".join(str(w.message) for w in record)
    good = reg.info("detector", "fake-good")
    assert good.status == "loaded"
    assert (good.distribution, good.version) == ("fake-msviper-plugins", "1.2.3")
    assert reg.get_detector("fake-good").name == "fake-good"
    assert reg.get_modifier("fake-good").name == "fake-good"

    missing = reg.info("detector", "fake-missing")
    assert missing.status == "failed" and "missing member 'detect'" in missing.reason
    broken = reg.info("detector", "fake-broken-import")
    assert broken.status == "failed" and "import failed" in broken.reason
    assert "no_such_module_for_msviper_tests" in broken.reason
    raises = reg.info("detector", "fake-raises")
    assert "instantiating" in raises.reason and "no GPU here" in raises.reason
    misnamed = reg.info("detector", "fake-misnamed")
    assert "differs from the plugin's name 'something-else'" in misnamed.reason
    # a third-party plugin cannot shadow a built-in
    assert reg.info("detector", "freezing").distribution == "msviper-gym"
    shadow = [i for i in reg.infos("detector") if i.name == "freezing" and i.status == "failed"]
    assert shadow and "already provided by msviper-gym" in shadow[0].reason
    # every failure is reported by name and distribution, and is skipped
    for name in ("fake-missing", "fake-broken-import", "fake-raises", "fake-misnamed"):
        assert f"'{name}'" in warned
        assert name not in reg.names("detector")
    assert "fake-msviper-plugins" in warned
    with pytest.raises(PluginUnavailableError, match="missing member 'detect'"):
        reg.get_detector("fake-missing")
    assert json.loads(reg.to_json())


def test_disable_autoload_keeps_builtins(fake_dist: Path, monkeypatch: pytest.MonkeyPatch) -> None:
    monkeypatch.setenv(plugins.ENV_DISABLE_AUTOLOAD, "1")
    reg = discover(warn=False)
    assert reg.info("detector", "fake-good").status == "disabled"
    assert reg.info("detector", "fake-broken-import").status == "disabled"
    assert set(BUILTINS) <= set(reg.names("detector"))
    with pytest.raises(PluginUnavailableError, match="disabled"):
        reg.get_detector("fake-good")
    # explicit registration still works
    sys.path.insert(0, str(fake_dist))
    try:
        import fake_msviper_plugins

        info = reg.register(fake_msviper_plugins.GoodDetector)
    finally:
        sys.path.remove(str(fake_dist))
    assert info.status == "loaded" and reg.get_detector("fake-good").name == "fake-good"
    assert discover(autoload=True, warn=False).info("detector", "fake-good").status == "loaded"


def test_process_registry_is_cached_and_reloadable(fake_dist: Path) -> None:
    with pytest.warns(PluginLoadWarning):
        first = plugins.plugin_registry()
    assert plugins.plugin_registry() is first
    with pytest.warns(PluginLoadWarning):
        again = plugins.reload_plugins()
    assert again is not first
    assert "fake-good" in [i.name for i in plugins.list_plugins() if i.loaded]


# ----------------------------------------------------------------------------- contract
class _Det:
    name = "d"
    description = "x"

    def detect(self, context: DetectionContext) -> Findings:
        return Findings(self.name)


def test_contract_problems_name_each_member() -> None:
    assert contract_problems(_Det(), "detector") == []

    class NoName:
        description = "x"

        def detect(self, context: DetectionContext) -> Findings:
            return Findings("?")

    class BadSig:
        name = "b"
        description = "x"

        def detect(self) -> Findings:
            return Findings("b")

    class BadReq(_Det):
        requires = "grid"

    class BadMod:
        name = "m"
        description = 3
        modify = 5

    assert any("missing member 'name'" in p for p in contract_problems(NoName(), "detector"))
    assert any("must accept (context)" in p for p in contract_problems(BadSig(), "detector"))
    assert any("'requires'" in p for p in contract_problems(BadReq(), "detector"))
    probs = contract_problems(BadMod(), "modifier")
    assert any("'description' must be a str" in p for p in probs)
    assert any("'modify' must be callable" in p for p in probs)
    assert any("missing member 'modify'" in p for p in contract_problems(_Det(), "modifier"))


def test_register_rejects_contract_breakers() -> None:
    reg = PluginRegistry()

    class Half:
        name = "half"
        description = "no method"

    with pytest.raises(PluginContractError, match="cannot tell"):
        reg.register(Half())
    with pytest.raises(PluginContractError, match="missing member 'detect'"):
        reg.register(Half(), kind="detector", distribution="mydist")
    reg.register(_Det)
    with pytest.raises(plugins.PluginError, match="already registered"):
        reg.register(_Det())
    reg.register(_Det(), replace=True)
    assert reg.names("detector") == ["d"]


# ----------------------------------------------------------------------------- data types
def test_findings_are_json_ready() -> None:
    f = Findings(
        "x",
        [Finding(np.int64(3), "why", {"a": np.float32(0.5), "cells": np.array([[1, 2]]),
                                       "inf": float("inf"), "s": {2, 1}})],
        summary={"n": np.int64(1), "t": (1, 2)},
    )
    d = f.to_dict()
    assert json.loads(json.dumps(d)) == {
        "detector": "x",
        "nodes": [3],
        "summary": {"n": 1, "t": [1, 2]},
        "findings": [{"node": 3, "reason": "why",
                      "evidence": {"a": 0.5, "cells": [[1, 2]], "inf": None, "s": [1, 2]}}],
    }
    assert f.nodes == (3,) and len(f) == 1 and next(iter(f)).reason == "why"


def test_context_requirements_are_named() -> None:
    tree = synthetic_tree()
    bare = tree.copy()
    bare.layout = None
    ctx = DetectionContext.for_tree(bare)
    with pytest.raises(MissingFeatureGroupError, match="has none"):
        ctx.require_layout("grid", by="detector 'x'")
    with pytest.raises(MissingEnvError, match="--env"):
        ctx.require_env(by="detector 'x'")
    ctx = DetectionContext.for_tree(tree)
    assert isinstance(ctx.layout, FeatureLayout)
    with pytest.raises(MissingFeatureGroupError, match="'elevation'"):
        ctx.require_layout(["grid", "elevation"], by="detector 'x'")


def test_check_options_rejects_unknown_keys() -> None:
    det, mod = plugins.get_detector("freezing"), plugins.get_modifier("freezing")
    assert check_options({"m_a": 1, "left_action": 5}, det, mod) == {"m_a": 1, "left_action": 5}
    with pytest.raises(UnknownOptionError) as err:
        check_options({"m_A": 1}, det, mod)
    assert "Did you mean 'm_a'?" in str(err.value) and "'freezing'" in str(err.value)
