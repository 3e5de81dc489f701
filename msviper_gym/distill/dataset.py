"""The aggregated dataset D of distillation, held compactly in memory and on disk.

Each iteration's samples form one :class:`Chunk`. A feature whose values in the chunk are all
exactly 0 or 1 (the occupancy-grid cells of the paper's 213-dimensional state) is stored as one
bit (``numpy.packbits``); every other feature as float32. 1,000,000 samples of the paper's state
(210 binary cells + 3 continuous) take about 27 + 12 bytes of features per sample instead of 852
as float32. Trees compare features in float32 (as scikit-learn does), so storing float32 loses
nothing a tree could split on.

A chunk is one ``.npz`` file, written atomically (temporary file, ``fsync``, rename), so a file
either exists whole or not at all. :class:`AggregatedDataset` is the list of chunks, ``D`` of
Algorithm 1, from which :meth:`AggregatedDataset.take` gathers the rows drawn for ``D'``.
"""

from __future__ import annotations

import hashlib
import json
import os
import zipfile
from collections.abc import Iterator, Sequence
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

import numpy as np
from numpy.typing import NDArray

from msviper_gym._jsonio import atomic_write_bytes
from msviper_gym.errors import MsviperError

__all__ = ["AggregatedDataset", "Chunk", "ChunkFileError", "atomic_write_bytes", "file_sha256"]

CHUNK_FORMAT = "msviper-gym/distill-chunk"
CHUNK_VERSION = 1

# Per-sample columns besides the observation, with their on-disk dtypes.
_COLUMNS: dict[str, Any] = {
    "labels": np.int16,
    "actions": np.int16,
    "episode": np.int32,
    "step": np.int32,
    "reward": np.float32,
    "terminated": np.bool_,
    "truncated": np.bool_,
}
_EPISODE_COLUMNS = ("seed", "length", "return", "success", "collision", "timeout")


class ChunkFileError(MsviperError, OSError):
    """A chunk file is missing, truncated or not a chunk."""


def file_sha256(path: str | os.PathLike[str]) -> str:
    """SHA-256 of a file's bytes."""
    h = hashlib.sha256()
    with open(path, "rb") as fh:
        for block in iter(lambda: fh.read(1 << 20), b""):
            h.update(block)
    return h.hexdigest()


@dataclass
class Chunk:
    """One iteration's labelled samples, compactly.

    ``binary_cols`` are the feature indices stored as bits (in ``bits``, one row per sample,
    ``ceil(len(binary_cols) / 8)`` bytes), ``float_cols`` those stored as float32 (in
    ``floats``). ``columns`` holds the per-sample labels and bookkeeping, ``episodes`` the
    per-episode table of the collection, ``gap`` the weighting's raw gap (or ``None``) and
    ``meta`` free JSON (iteration, scenario, seeds).
    """

    n_features: int
    binary_cols: NDArray[np.int32]
    float_cols: NDArray[np.int32]
    bits: NDArray[np.uint8]
    floats: NDArray[np.float32]
    columns: dict[str, NDArray[Any]]
    episodes: dict[str, NDArray[Any]]
    gap: NDArray[np.float32] | None = None
    meta: dict[str, Any] = field(default_factory=dict)

    # ------------------------------------------------------------------ construction
    @classmethod
    def from_arrays(
        cls,
        obs: NDArray[Any],
        labels: NDArray[Any],
        *,
        columns: dict[str, NDArray[Any]] | None = None,
        episodes: dict[str, NDArray[Any]] | None = None,
        gap: NDArray[Any] | None = None,
        meta: dict[str, Any] | None = None,
    ) -> Chunk:
        """Pack observations ``(n, n_features)`` and labels ``(n,)`` (plus optional columns)."""
        X = np.asarray(obs)
        if X.ndim != 2:
            X = X.reshape(X.shape[0], -1)
        n, d = X.shape
        X32 = X.astype(np.float32, copy=False)
        binary = np.all((X32 == 0.0) | (X32 == 1.0), axis=0) if n else np.zeros(d, dtype=bool)
        binary_cols = np.flatnonzero(binary).astype(np.int32)
        float_cols = np.flatnonzero(~binary).astype(np.int32)
        bits = np.packbits(X32[:, binary_cols].astype(np.uint8), axis=1)  # (n, ceil(nb / 8))
        labels = np.asarray(labels)
        if labels.shape != (n,):
            raise ValueError(f"expected {n} labels, got shape {labels.shape}")
        if labels.size and (labels.min() < 0 or labels.max() > np.iinfo(np.int16).max):
            raise ValueError(
                f"labels must be action ids in [0, 32767], got range {labels.min()}..{labels.max()}"
            )
        cols: dict[str, NDArray[Any]] = {"labels": labels.astype(np.int16)}
        for name, dtype in _COLUMNS.items():
            if name == "labels":
                continue
            if columns is not None and name in columns:
                value = np.asarray(columns[name]).astype(dtype)
            elif name in ("terminated", "truncated"):
                value = np.zeros(n, dtype=dtype)
            else:
                value = np.zeros(n, dtype=dtype) if name != "actions" else cols["labels"].copy()
            if value.shape != (n,):
                raise ValueError(f"column {name!r} must have shape ({n},), got {value.shape}")
            cols[name] = value
        return cls(
            n_features=d,
            binary_cols=binary_cols,
            float_cols=float_cols,
            bits=np.ascontiguousarray(bits),
            floats=np.ascontiguousarray(X32[:, float_cols]),
            columns=cols,
            episodes={k: np.asarray(v) for k, v in (episodes or {}).items()},
            gap=None if gap is None else np.asarray(gap, dtype=np.float32),
            meta=dict(meta or {}),
        )

    @classmethod
    def from_rollouts(cls, rollouts: Any, meta: dict[str, Any] | None = None) -> Chunk:
        """Pack a :class:`~msviper_gym.rollouts.Rollouts` collection."""
        return cls.from_arrays(
            rollouts.obs,
            rollouts.labels,
            columns={
                "actions": rollouts.actions,
                "episode": rollouts.episode,
                "step": rollouts.step,
                "reward": rollouts.reward,
                "terminated": rollouts.terminated,
                "truncated": rollouts.truncated,
            },
            episodes=rollouts.episodes,
            gap=rollouts.gap,
            meta=meta,
        )

    # ------------------------------------------------------------------ access
    def __len__(self) -> int:
        return int(self.columns["labels"].shape[0])

    @property
    def labels(self) -> NDArray[np.int16]:
        """The expert's action per sample."""
        return self.columns["labels"]

    @property
    def nbytes(self) -> int:
        """Bytes held by the chunk's arrays."""
        total = self.bits.nbytes + self.floats.nbytes + sum(c.nbytes for c in self.columns.values())
        total += sum(np.asarray(c).nbytes for c in self.episodes.values())
        return int(total + (self.gap.nbytes if self.gap is not None else 0))

    def obs(self, rows: NDArray[np.integer[Any]] | None = None) -> NDArray[np.float32]:
        """Unpack the observations (all, or the given rows) as float32 ``(k, n_features)``."""
        bits = self.bits if rows is None else self.bits[rows]
        floats = self.floats if rows is None else self.floats[rows]
        out = np.empty((floats.shape[0], self.n_features), dtype=np.float32)
        if self.binary_cols.size:
            unpacked = np.unpackbits(bits, axis=1, count=int(self.binary_cols.size))
            out[:, self.binary_cols] = unpacked
        if self.float_cols.size:
            out[:, self.float_cols] = floats
        return out

    # ------------------------------------------------------------------ files
    def to_bytes(self) -> bytes:
        """The chunk as ``.npz`` bytes."""
        import io

        arrays: dict[str, NDArray[Any]] = {
            "binary_cols": self.binary_cols,
            "float_cols": self.float_cols,
            "bits": self.bits,
            "floats": self.floats,
        }
        for name, value in self.columns.items():
            arrays[f"col_{name}"] = value
        for name, value in self.episodes.items():
            arrays[f"ep_{name}"] = np.asarray(value)
        if self.gap is not None:
            arrays["gap"] = self.gap
        header = {
            "format": CHUNK_FORMAT,
            "version": CHUNK_VERSION,
            "n_features": self.n_features,
            "n_samples": len(self),
            "meta": self.meta,
        }
        arrays["header"] = np.frombuffer(
            json.dumps(header, sort_keys=True).encode(), dtype=np.uint8
        )
        buf = io.BytesIO()
        np.savez(buf, **arrays)
        return buf.getvalue()

    def save(self, path: str | os.PathLike[str]) -> None:
        """Write the chunk to ``path`` atomically."""
        atomic_write_bytes(path, self.to_bytes())

    @classmethod
    def load(cls, path: str | os.PathLike[str]) -> Chunk:
        """Read a chunk written by :meth:`save`; :class:`ChunkFileError` if it is not one."""
        path = Path(path)
        try:
            with np.load(path, allow_pickle=False) as data:
                arrays = {k: data[k] for k in data.files}
        except (OSError, ValueError, EOFError, zipfile.BadZipFile) as exc:
            raise ChunkFileError(f"cannot read chunk file {str(path)!r}: {exc}") from exc
        try:
            header = json.loads(arrays.pop("header").tobytes().decode())
            if header.get("format") != CHUNK_FORMAT:
                raise ValueError(f"format {header.get('format')!r}, expected {CHUNK_FORMAT!r}")
            if int(header.get("version", 0)) > CHUNK_VERSION:
                raise ValueError(
                    f"version {header.get('version')}; this msviper-gym reads up to {CHUNK_VERSION}"
                )
            columns = {name: arrays[f"col_{name}"] for name in _COLUMNS}
            episodes = {k[3:]: v for k, v in arrays.items() if k.startswith("ep_")}
            chunk = cls(
                n_features=int(header["n_features"]),
                binary_cols=arrays["binary_cols"],
                float_cols=arrays["float_cols"],
                bits=arrays["bits"],
                floats=arrays["floats"],
                columns=columns,
                episodes=episodes,
                gap=arrays.get("gap"),
                meta=header.get("meta", {}),
            )
            n = int(header["n_samples"])
            if len(chunk) != n or chunk.bits.shape[0] != n or chunk.floats.shape[0] != n:
                raise ValueError(f"row counts disagree with the header's {n} samples")
        except (KeyError, ValueError, json.JSONDecodeError, UnicodeDecodeError) as exc:
            raise ChunkFileError(f"chunk file {str(path)!r} is malformed: {exc}") from exc
        return chunk


class AggregatedDataset:
    """``D`` of Algorithm 1: every iteration's chunk, in order (aggregation keeps all samples)."""

    def __init__(self, chunks: Sequence[Chunk] = ()) -> None:
        self.chunks: list[Chunk] = []
        self._offsets = [0]
        for chunk in chunks:
            self.append(chunk)

    def append(self, chunk: Chunk) -> None:
        """Add one iteration's chunk (``D <- D ∪ D_i``)."""
        if self.chunks and chunk.n_features != self.chunks[0].n_features:
            raise ValueError(
                f"chunk has {chunk.n_features} features, the dataset {self.chunks[0].n_features}"
            )
        self.chunks.append(chunk)
        self._offsets.append(self._offsets[-1] + len(chunk))

    def __len__(self) -> int:
        return self._offsets[-1]

    def __iter__(self) -> Iterator[Chunk]:
        return iter(self.chunks)

    @property
    def n_features(self) -> int:
        """Length of an observation (0 while empty)."""
        return self.chunks[0].n_features if self.chunks else 0

    @property
    def nbytes(self) -> int:
        """Bytes held by all chunks."""
        return sum(c.nbytes for c in self.chunks)

    @property
    def has_gap(self) -> bool:
        """Whether every chunk carries weighting gaps."""
        return bool(self.chunks) and all(c.gap is not None for c in self.chunks)

    def labels(self) -> NDArray[np.int64]:
        """All labels, concatenated."""
        return (
            np.concatenate([c.labels for c in self.chunks]).astype(np.int64)
            if self.chunks
            else np.zeros(0, np.int64)
        )

    def gaps(self) -> NDArray[np.float32] | None:
        """All weighting gaps, concatenated (``None`` when a chunk has none)."""
        if not self.has_gap:
            return None
        return np.concatenate([c.gap for c in self.chunks if c.gap is not None])

    def take(
        self, rows: NDArray[np.integer[Any]] | None = None
    ) -> tuple[NDArray[np.float32], NDArray[np.int64], NDArray[np.float32] | None]:
        """Gather ``(X, y, gap)`` for global row indices (all rows when ``None``), in that order."""
        if rows is None:
            rows = np.arange(len(self))
        rows = np.asarray(rows, dtype=np.int64)
        if rows.size and (rows.min() < 0 or rows.max() >= len(self)):
            raise IndexError(
                f"row indices must be in [0, {len(self)}), got {rows.min()}..{rows.max()}"
            )
        X = np.empty((rows.size, self.n_features), dtype=np.float32)
        y = np.empty(rows.size, dtype=np.int64)
        gap = np.empty(rows.size, dtype=np.float32) if self.has_gap else None
        which = np.searchsorted(self._offsets, rows, side="right") - 1
        for c in np.unique(which):
            pos = np.flatnonzero(which == c)
            local = rows[pos] - self._offsets[c]
            chunk = self.chunks[c]
            X[pos] = chunk.obs(local)
            y[pos] = chunk.labels[local]
            if gap is not None and chunk.gap is not None:
                gap[pos] = chunk.gap[local]
        return X, y, gap

    def summary(self) -> dict[str, Any]:
        """Sample and episode counts, per scenario, and memory held."""
        per_scenario: dict[str, int] = {}
        for c in self.chunks:
            key = str(c.meta.get("scenario"))
            per_scenario[key] = per_scenario.get(key, 0) + len(c)
        return {
            "n_samples": len(self),
            "n_chunks": len(self.chunks),
            "n_episodes": int(sum(len(c.episodes.get("seed", ())) for c in self.chunks)),
            "n_features": self.n_features,
            "samples_per_scenario": per_scenario,
            "nbytes": self.nbytes,
            "label_counts": {
                int(k): int(v)
                for k, v in zip(*np.unique(self.labels(), return_counts=True), strict=True)
            },
        }
