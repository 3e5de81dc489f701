"""Distillation of an expert policy into a decision tree (VIPER, SSVIPER, MSVIPER, BC).

>>> from msviper_gym.distill import make_distiller
>>> d = make_distiller("msviper", scenarios=["empty", "static", "crowd"], run_dir="runs/a")
>>> d.fit(expert, env_id="MSViper/Indoor-v0")                            # doctest: +SKIP
>>> d.tree_, d.policy_, d.history_[-1]["fidelity"], d.best_index_          # doctest: +SKIP

``tree_`` is the selected :class:`~msviper_gym.tree.DecisionTree`, ``policy_`` the same tree as
an SB3 policy. The presets (:mod:`msviper_gym.distill.presets`) share one budget, one capacity
(:mod:`msviper_gym.distill.capacity`) and one selection; the per-stage weights w_e and the
hold-out split are in :mod:`msviper_gym.distill.sampling`.

Names load on first use, so that the light parts (weighting, dataset) can be imported without
scikit-learn's start-up cost.
"""

from __future__ import annotations

import importlib
from typing import TYPE_CHECKING, Any

if TYPE_CHECKING:  # pragma: no cover
    from msviper_gym.distill.capacity import CAPACITY_GRID, DEFAULT_MAX_LEAF_NODES, CapacityError
    from msviper_gym.distill.dataset import AggregatedDataset, Chunk, ChunkFileError
    from msviper_gym.distill.distiller import (
        ROLLOUT_POLICIES,
        SELECTIONS,
        WEIGHT_APPLICATIONS,
        Distiller,
        DistillerParamError,
        derive_seed,
    )
    from msviper_gym.distill.presets import (
        DEFAULT_BUDGET,
        PRESETS,
        SHARED,
        UnknownPresetError,
        make_distiller,
    )
    from msviper_gym.distill.rundir import (
        ConfigMismatchError,
        CorruptRunError,
        ResumeState,
        RunDir,
        RunDirError,
    )
    from msviper_gym.distill.sampling import STAGE_WEIGHT_RULES, StageWeightError
    from msviper_gym.distill.weighting import (
        WEIGHTINGS,
        UnknownWeightingError,
        WeightingError,
        expert_gap,
        resolve_weighting,
        weights_from_gap,
    )

_LAZY = {
    "CAPACITY_GRID": "capacity",
    "DEFAULT_MAX_LEAF_NODES": "capacity",
    "CapacityError": "capacity",
    "DEFAULT_BUDGET": "presets",
    "SHARED": "presets",
    "STAGE_WEIGHT_RULES": "sampling",
    "StageWeightError": "sampling",
    "AggregatedDataset": "dataset",
    "Chunk": "dataset",
    "ChunkFileError": "dataset",
    "ROLLOUT_POLICIES": "distiller",
    "SELECTIONS": "distiller",
    "WEIGHT_APPLICATIONS": "distiller",
    "Distiller": "distiller",
    "DistillerParamError": "distiller",
    "derive_seed": "distiller",
    "PRESETS": "presets",
    "UnknownPresetError": "presets",
    "make_distiller": "presets",
    "ConfigMismatchError": "rundir",
    "CorruptRunError": "rundir",
    "ResumeState": "rundir",
    "RunDir": "rundir",
    "RunDirError": "rundir",
    "WEIGHTINGS": "weighting",
    "UnknownWeightingError": "weighting",
    "WeightingError": "weighting",
    "expert_gap": "weighting",
    "resolve_weighting": "weighting",
    "weights_from_gap": "weighting",
}

__all__ = [
    "CAPACITY_GRID",
    "DEFAULT_BUDGET",
    "DEFAULT_MAX_LEAF_NODES",
    "PRESETS",
    "ROLLOUT_POLICIES",
    "SELECTIONS",
    "SHARED",
    "STAGE_WEIGHT_RULES",
    "WEIGHTINGS",
    "WEIGHT_APPLICATIONS",
    "AggregatedDataset",
    "CapacityError",
    "Chunk",
    "ChunkFileError",
    "ConfigMismatchError",
    "CorruptRunError",
    "Distiller",
    "DistillerParamError",
    "ResumeState",
    "RunDir",
    "RunDirError",
    "StageWeightError",
    "UnknownPresetError",
    "UnknownWeightingError",
    "WeightingError",
    "derive_seed",
    "expert_gap",
    "make_distiller",
    "resolve_weighting",
    "weights_from_gap",
]


def __getattr__(name: str) -> Any:
    if name in _LAZY:
        module = importlib.import_module(f"msviper_gym.distill.{_LAZY[name]}")
        return getattr(module, name)
    raise AttributeError(f"module 'msviper_gym.distill' has no attribute {name!r}")


def __dir__() -> list[str]:
    return sorted([*globals(), *_LAZY])
