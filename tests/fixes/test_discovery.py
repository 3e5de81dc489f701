"""Discovery of plugins from entry points (msviper_gym.fixes.discovery)."""

from __future__ import annotations

import json
import os
import subprocess
import sys
import warnings
from pathlib import Path

import pytest

from msviper_gym.fixes import discovery
from msviper_gym.fixes.contract import (
    Detector,
    Modifier,
    PluginContractError,
    PluginError,
    PluginUnavailableError,
    UnknownPluginError,
)
from msviper_gym.fixes.discovery import (
    PluginLoadWarning,
    PluginRegistry,
    autoload_disabled,
    builtin_entry_points,
    discover,
    plugin_distribution,
    plugin_label,
)
from msviper_gym.fixes.testing import build_tree, synthetic_layout
from tests.fixes.conftest import FAKE_FAILURES, write_fake_distribution

BUILTINS = ("freezing", "oscillation", "vibration", "vibration-threshold")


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
        assert set(BUILTINS) <= set(builtin_entry_points(kind))
    assert isinstance(reg.get_detector("freezing"), Detector)
    assert isinstance(reg.get_modifier("oscillation"), Modifier)
    assert discovery.get_detector("vibration").name == "vibration"


@pytest.mark.usefixtures("clean_env")
def test_unknown_name_lists_known_ones_and_suggests() -> None:
    with pytest.raises(UnknownPluginError) as err:
        discovery.get_detector("freezng")
    msg = str(err.value)
    assert "unknown detector 'freezng'" in msg
    for name in BUILTINS:
        assert name in msg
    assert "Did you mean 'freezing'?" in msg
    assert isinstance(err.value, LookupError)


@pytest.mark.usefixtures("clean_env")
def test_block_by_argument_and_env_variable(monkeypatch: pytest.MonkeyPatch) -> None:
    reg = discover(block=["freezing"])
    assert reg.info("detector", "freezing").status == "blocked"
    assert reg.info("modifier", "freezing").status == "blocked"
    with pytest.raises(PluginUnavailableError, match="is blocked"):
        reg.get_detector("freezing")
    with pytest.raises(PluginUnavailableError):
        discovery.get_modifier("freezing", block="freezing")
    # kind-qualified blocking
    reg = discover(block="detector:oscillation")
    assert reg.info("detector", "oscillation").status == "blocked"
    assert reg.info("modifier", "oscillation").status == "loaded"
    monkeypatch.setenv(discovery.ENV_BLOCK, "vibration, vibration-threshold")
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
    # every failure is reported by name and distribution, once, and is skipped
    assert len(record) == len(FAKE_FAILURES)
    for name in FAKE_FAILURES:
        assert f"'{name}'" in warned
    for name in FAKE_FAILURES[:-1]:
        assert name not in reg.names("detector")
    assert "fake-msviper-plugins" in warned
    assert json.loads(reg.to_json())


def test_a_failed_plugin_is_named_as_failed_to_load(fake_dist: Path) -> None:
    reg = discover(warn=False)
    with pytest.raises(PluginUnavailableError) as err:
        reg.get_detector("fake-missing")
    msg = str(err.value)
    assert msg.startswith(
        "detector 'fake-missing' from distribution fake-msviper-plugins failed to load: "
        "breaks the detector contract: missing member 'detect'"
    )
    assert "is failed" not in msg
    assert reg.info("detector", "fake-missing").status_text.startswith("failed: ")


def test_disable_autoload_keeps_builtins(fake_dist: Path, monkeypatch: pytest.MonkeyPatch) -> None:
    monkeypatch.setenv(discovery.ENV_DISABLE_AUTOLOAD, "1")
    reg = discover(warn=False)
    assert reg.info("detector", "fake-good").status == "disabled"
    assert reg.info("detector", "fake-broken-import").status == "disabled"
    assert set(BUILTINS) <= set(reg.names("detector"))
    with pytest.raises(PluginUnavailableError, match="is disabled"):
        reg.get_detector("fake-good")
    # explicit registration still works
    import fake_msviper_plugins

    info = reg.register(fake_msviper_plugins.GoodDetector)
    assert info.status == "loaded" and reg.get_detector("fake-good").name == "fake-good"
    assert discover(autoload=True, warn=False).info("detector", "fake-good").status == "loaded"


@pytest.mark.parametrize(
    ("value", "disabled"),
    [
        ("1", True), ("true", True), ("TRUE", True), ("Yes", True), ("on", True), (" On ", True),
        ("0", False), ("false", False), ("False", False), ("no", False), ("OFF", False),
        ("", False), ("  ", False),
    ],
)
def test_which_values_of_the_autoload_variable_count(
    fake_dist: Path, monkeypatch: pytest.MonkeyPatch, value: str, disabled: bool
) -> None:
    assert autoload_disabled(value) is disabled
    monkeypatch.setenv(discovery.ENV_DISABLE_AUTOLOAD, value)
    with warnings.catch_warnings(record=True) as caught:
        warnings.simplefilter("always")
        reg = discover()
    status = reg.info("detector", "fake-good").status
    assert status == ("disabled" if disabled else "loaded")
    # no warning about the variable itself: each of these values counts
    assert not any(discovery.ENV_DISABLE_AUTOLOAD in str(w.message) for w in caught)


def test_an_autoload_value_that_does_not_count_is_named(
    fake_dist: Path, monkeypatch: pytest.MonkeyPatch
) -> None:
    assert autoload_disabled(None) is False and autoload_disabled("maybe") is None
    monkeypatch.setenv(discovery.ENV_DISABLE_AUTOLOAD, "maybe")
    with warnings.catch_warnings(record=True) as caught:
        warnings.simplefilter("always")
        reg = discover()
    assert reg.info("detector", "fake-good").status == "loaded"  # loading stays on
    about = [str(w.message) for w in caught if discovery.ENV_DISABLE_AUTOLOAD in str(w.message)]
    assert len(about) == 1 and about[0].startswith(
        "MSVIPER_GYM_DISABLE_PLUGIN_AUTOLOAD='maybe' is not a value that counts"
    )
    assert all(w.category is PluginLoadWarning for w in caught)
    assert discover(warn=False).info("detector", "fake-good").status == "loaded"


def test_process_registry_is_cached_and_reloadable(fake_dist: Path) -> None:
    with pytest.warns(PluginLoadWarning):
        first = discovery.plugin_registry()
    assert discovery.plugin_registry() is first
    with pytest.warns(PluginLoadWarning):
        again = discovery.reload_plugins()
    assert again is not first
    assert "fake-good" in [i.name for i in discovery.list_plugins() if i.loaded]


def test_register_rejects_contract_breakers() -> None:
    reg = PluginRegistry()

    class Half:
        name = "half"
        description = "no method"

    class Det:
        name = "d"
        description = "x"

        def detect(self, context):
            return None

    with pytest.raises(PluginContractError, match="cannot tell"):
        reg.register(Half())
    with pytest.raises(PluginContractError, match="missing member 'detect'"):
        reg.register(Half(), kind="detector", distribution="mydist")
    reg.register(Det)
    with pytest.raises(PluginError, match="already registered"):
        reg.register(Det())
    reg.register(Det(), replace=True)
    assert reg.names("detector") == ["d"]


# ----------------------------------------------------------------------------- naming plugins
def test_plugins_are_named_by_their_distribution(
    fake_dist: Path, monkeypatch: pytest.MonkeyPatch
) -> None:
    reg = discover(warn=False)
    crash = reg.get_detector("fake-crash")
    assert plugin_distribution(crash) == "fake-msviper-plugins"  # from the entry points
    assert plugin_label(crash, "detector") == (
        "detector 'fake-crash' from distribution fake-msviper-plugins"
    )
    assert plugin_distribution(reg.get_detector("freezing")) == "msviper-gym"

    class Local:
        name = "local"

    label = plugin_label(Local(), "modifier")
    assert label == (
        f"modifier 'local' (module {__name__}, not from an installed distribution)"
    )
    # explicitly registered with a distribution: the process registry's record says it
    registered = PluginRegistry()
    local = type("Local", (), {"name": "local", "description": "", "modify": Local.__init__})
    registered.register(local, kind="modifier", distribution="my-dist")
    monkeypatch.setattr(discovery, "_DEFAULT", registered)
    assert plugin_label(local(), "modifier") == "modifier 'local' from distribution my-dist"


# ----------------------------------------------------------------------------- one line each
def test_a_load_warning_is_formatted_as_one_line() -> None:
    text = warnings.formatwarning(
        PluginLoadWarning("plugin 'x' was skipped: import failed"), PluginLoadWarning,
        discovery.__file__, 123, None,
    )
    assert text == "PluginLoadWarning: plugin 'x' was skipped: import failed\n"
    other = warnings.formatwarning(UserWarning("u"), UserWarning, discovery.__file__, 1, "src")
    assert other.count("\n") == 2 and "UserWarning: u" in other  # others keep their format


def _env_with(path: Path) -> dict[str, str]:
    env = {k: v for k, v in os.environ.items()
           if k not in (discovery.ENV_BLOCK, discovery.ENV_DISABLE_AUTOLOAD)}
    env["PYTHONPATH"] = os.pathsep.join([str(path), env.get("PYTHONPATH", "")])
    return env


def test_each_load_warning_prints_one_line(tmp_path: Path) -> None:
    """The case of the issue: each warning printed two lines, the second a line of our source
    (``warnings.warn(...``). Now Python's own warning display prints one line per plugin."""
    write_fake_distribution(tmp_path)
    code = "from msviper_gym.fixes import discovery; discovery.discover()"
    proc = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True,
                          env=_env_with(tmp_path), cwd=tmp_path, timeout=120)
    assert proc.returncode == 0, proc.stderr
    lines = proc.stderr.splitlines()
    assert len(lines) == len(FAKE_FAILURES), proc.stderr
    assert all(ln.startswith("PluginLoadWarning: msviper-gym detector plugin '") for ln in lines)
    assert "warnings.warn" not in proc.stderr and ".py:" not in proc.stderr


@pytest.mark.slow
def test_a_failing_command_prints_one_line_per_broken_plugin(tmp_path: Path) -> None:
    """With broken plugins installed, a failing command prints one line per broken plugin, then
    its error line (it printed two per plugin)."""
    write_fake_distribution(tmp_path)
    tree, _ = build_tree(synthetic_layout(), ("goal_distance", 0.3, 3, 2))
    tree.save(tmp_path / "tree.json")
    proc = subprocess.run(
        [sys.executable, "-m", "msviper_gym", "detect", "freezng", str(tmp_path / "tree.json")],
        capture_output=True, text=True, env=_env_with(tmp_path), cwd=tmp_path, timeout=120,
    )
    assert proc.returncode == 1, proc.stderr
    lines = proc.stderr.splitlines()
    warned = [ln for ln in lines if ln.startswith("PluginLoadWarning: ")]
    assert len(warned) == len(FAKE_FAILURES), proc.stderr
    assert len(lines) == len(FAKE_FAILURES) + 1, proc.stderr
    assert lines[-1].startswith("msviper: error: unknown detector 'freezng'")
