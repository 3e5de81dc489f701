"""``msviper_gym.demo``: the demo experiment, now :mod:`msviper_gym.experiments.demo`.

Kept so that ``from msviper_gym.demo import DemoConfig, run_demo`` goes on working; new code
imports from :mod:`msviper_gym.experiments.demo`.
"""

from __future__ import annotations

from msviper_gym.experiments.demo import (
    DEFAULT_BUDGET,
    FIX_OPTIONS,
    PIPELINE,
    QUICK_BUDGET,
    TEST_SEED_BASE,
    DemoConfig,
    DemoError,
    DemoRun,
    PolicyEntry,
    Step,
    prepare,
    run_demo,
)

__all__ = [
    "DEFAULT_BUDGET",
    "FIX_OPTIONS",
    "PIPELINE",
    "QUICK_BUDGET",
    "TEST_SEED_BASE",
    "DemoConfig",
    "DemoError",
    "DemoRun",
    "PolicyEntry",
    "Step",
    "prepare",
    "run_demo",
]
