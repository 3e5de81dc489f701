"""Fixtures of the plugin-system tests: a clean environment and a fake plugin distribution."""

from __future__ import annotations

import sys
import textwrap
from collections.abc import Iterator
from pathlib import Path

import pytest

from msviper_gym.fixes import discovery

FAKE_MODULE = '''
from msviper_gym.plugins import Finding, Findings


class GoodDetector:
    name = "fake-good"
    description = "flags the root"
    options = {"depth": 2}

    def detect(self, context):
        return Findings(self.name, [Finding(0, "root")], {"depth": context.options["depth"]})


class GoodModifier:
    name = "fake-good"
    description = "does nothing"

    def modify(self, tree, findings, context):
        return None


class Crashing:
    name = "fake-crash"
    description = "raises while detecting"

    def detect(self, context):
        raise ZeroDivisionError("oops")


class CrashingModifier:
    name = "fake-crash"
    description = "raises while modifying"

    def modify(self, tree, findings, context):
        raise KeyError("lost")


class Corrupting:
    name = "fake-corrupt"
    description = "breaks the tree behind the edit API's back"

    def modify(self, tree, findings, context):
        tree._threshold[0] = float("nan")
        tree._changed()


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
fake-crash = fake_msviper_plugins:Crashing
fake-missing = fake_msviper_plugins:NoDetect
fake-broken-import = no_such_module_for_msviper_tests:Thing
fake-raises = fake_msviper_plugins:Exploding
fake-misnamed = fake_msviper_plugins:Misnamed
freezing = fake_msviper_plugins:GoodDetector

[msviper_gym.modifiers]
fake-good = fake_msviper_plugins:GoodModifier
fake-crash = fake_msviper_plugins:CrashingModifier
fake-corrupt = fake_msviper_plugins:Corrupting
"""

#: The fake distribution's plugins that fail to load (each gives one warning).
FAKE_FAILURES = ("fake-missing", "fake-broken-import", "fake-raises", "fake-misnamed", "freezing")


def write_fake_distribution(where: Path) -> Path:
    """Write the module and the dist-info of 'fake-msviper-plugins' 1.2.3 into ``where``."""
    (where / "fake_msviper_plugins.py").write_text(FAKE_MODULE)
    info = where / "fake_msviper_plugins-1.2.3.dist-info"
    info.mkdir()
    (info / "METADATA").write_text(
        "Metadata-Version: 2.1\nName: fake-msviper-plugins\nVersion: 1.2.3\n"
    )
    (info / "entry_points.txt").write_text(textwrap.dedent(FAKE_ENTRY_POINTS))
    return where


@pytest.fixture
def clean_env(monkeypatch: pytest.MonkeyPatch) -> None:
    """No plugin env variables, and a process registry discovered afresh."""
    monkeypatch.delenv(discovery.ENV_BLOCK, raising=False)
    monkeypatch.delenv(discovery.ENV_DISABLE_AUTOLOAD, raising=False)
    monkeypatch.setattr(discovery, "_DEFAULT", None)


@pytest.fixture
def fake_dist(tmp_path: Path, monkeypatch: pytest.MonkeyPatch, clean_env: None) -> Iterator[Path]:
    """A distribution 'fake-msviper-plugins' with good and broken plugins on sys.path."""
    write_fake_distribution(tmp_path)
    monkeypatch.syspath_prepend(str(tmp_path))
    yield tmp_path
    sys.modules.pop("fake_msviper_plugins", None)
