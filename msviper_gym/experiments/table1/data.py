"""What a finished distillation collected, read back from its run directory.

Table I runs every distillation with a run directory (``out/runs/seed<S>-<method>``), so the
aggregated dataset D each method collected can be reused after the run: by the capacity sweep
(:mod:`.sweep`) and by the tree-size-against-samples curve (:mod:`.curves`).
"""

from __future__ import annotations

import json
from pathlib import Path
from typing import Any

import numpy as np
from numpy.typing import NDArray

from msviper_gym.experiments.spec import RunSpecError

__all__ = ["load_dataset", "stage_of_rows"]


def load_dataset(run_dir: str | Path, upto: int | None = None) -> Any:
    """The aggregated dataset D of the run in ``run_dir``: the chunks of iterations
    ``0 .. upto`` (all committed ones when ``None``), as an
    :class:`~msviper_gym.distill.dataset.AggregatedDataset` in iteration order."""
    from msviper_gym.distill.dataset import AggregatedDataset, Chunk

    path = Path(run_dir)
    try:
        manifest = json.loads((path / "manifest.json").read_text())
    except (OSError, ValueError) as exc:
        raise RunSpecError(f"{path}: no readable distillation run ({exc})") from None
    entries = manifest["iterations"]
    if upto is not None:
        if not 0 <= upto < len(entries):
            raise RunSpecError(
                f"{path}: iteration {upto} asked for, the run has {len(entries)} (0 .. "
                f"{len(entries) - 1})"
            )
        entries = entries[: upto + 1]
    return AggregatedDataset([Chunk.load(path / e["chunk"]) for e in entries])


def stage_of_rows(dataset: Any, history: list[dict[str, Any]]) -> NDArray[np.int64]:
    """Per row of ``dataset``: the stage (index into E) of the iteration that collected it."""
    return np.concatenate(
        [np.full(len(c), int(history[k]["stage"]), dtype=np.int64) for k, c in enumerate(dataset)]
    )
