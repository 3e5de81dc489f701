"""``msviper_gym.plugins``: the import path plugin authors use re-exports the plugin system."""

from __future__ import annotations

import pytest

from msviper_gym import plugins
from msviper_gym.fixes import contract, discovery


def test_every_name_is_the_plugin_systems_own() -> None:
    for name in plugins.__all__:
        home = contract if hasattr(contract, name) and name in contract.__all__ else discovery
        assert getattr(plugins, name) is getattr(home, name), name
    # what a plugin (the speedguard example, a user's) imports from here
    for name in ("DetectionContext", "Finding", "Findings", "PluginError", "PluginLoadWarning",
                 "get_detector", "get_modifier", "check_options", "contract_problems",
                 "plugin_registry", "reload_plugins", "ENV_BLOCK", "ENV_DISABLE_AUTOLOAD"):
        assert name in plugins.__all__, name


def test_the_docstring_says_it_is_a_re_export() -> None:
    assert "re-export" in (plugins.__doc__ or "")
    assert "msviper_gym.fixes.contract" in (plugins.__doc__ or "")


@pytest.mark.usefixtures("monkeypatch")
def test_a_plugin_written_against_the_old_path_runs(monkeypatch: pytest.MonkeyPatch) -> None:
    from msviper_gym.fixes.pipeline import run_detector
    from msviper_gym.testing import synthetic_tree

    monkeypatch.delenv(plugins.ENV_BLOCK, raising=False)

    class Old:
        name = "old"
        description = "flags the root"

        def detect(self, context: plugins.DetectionContext) -> plugins.Findings:
            return plugins.Findings(self.name, [plugins.Finding(0, "root")])

    found = run_detector(Old(), plugins.DetectionContext.for_tree(synthetic_tree()))
    assert found.nodes == (0,)
    assert plugins.get_detector("freezing").name == "freezing"
