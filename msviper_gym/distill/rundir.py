"""The run directory of a distillation: every iteration on disk, so a killed run resumes.

Layout::

    run_dir/
      config.json        the settings the run was started with (a resume must match them)
      manifest.json      the committed iterations: chunk and tree files with their SHA-256
      history.jsonl      one JSON line per committed iteration (Distiller.history_)
      data/iter_00000.npz   iteration 0's samples (a :class:`~msviper_gym.distill.dataset.Chunk`)
      trees/iter_00000.json iteration 0's candidate tree (DecisionTree JSON)
      best_tree.json     the selected tree, once the run finished
      result.json        the selection and summary, once the run finished

An iteration is committed in this order: chunk file, tree file (each written to a temporary
name and renamed), the history line (appended and fsynced), then ``manifest.json`` (rewritten
atomically). The manifest is the commit point: whatever it lists is complete and checksummed;
anything else (``*.tmp`` files, a chunk or tree of an uncommitted iteration, history lines
beyond the manifest) is left-over from a kill and is removed on resume. A run killed with
SIGKILL at any instant therefore resumes from its last committed iteration with every sample
that iteration saved.
"""

from __future__ import annotations

import json
import os
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

from msviper_gym.distill.dataset import Chunk, ChunkFileError, atomic_write_bytes, file_sha256
from msviper_gym.errors import MsviperError

__all__ = [
    "ConfigMismatchError",
    "CorruptRunError",
    "ResumeState",
    "RunDir",
    "RunDirBusyError",
    "RunDirError",
]

RUN_FORMAT = "msviper-gym/distill-run"
RUN_VERSION = 1
CONFIG = "config.json"
MANIFEST = "manifest.json"
HISTORY = "history.jsonl"
BEST_TREE = "best_tree.json"
RESULT = "result.json"
_TMP_PREFIX = ".tmp-"


class RunDirError(MsviperError, OSError):
    """A run directory cannot be created, written or resumed."""


class CorruptRunError(RunDirError):
    """A file of a run directory is missing or damaged (the message names the file)."""


class RunDirBusyError(RunDirError):
    """Another run or resume holds the run directory's lock."""


class ConfigMismatchError(MsviperError, ValueError):
    """A resume with settings other than those the run was started with."""


class _DirLock:
    """An exclusive, non-blocking ``flock`` on a directory, released when closed or collected."""

    def __init__(self, path: Path) -> None:
        self.fd = -1
        try:
            import fcntl
        except ImportError:  # pragma: no cover - Windows has no flock: runs are not locked
            return
        self.fd = os.open(path, os.O_RDONLY)
        try:
            fcntl.flock(self.fd, fcntl.LOCK_EX | fcntl.LOCK_NB)
        except OSError:
            os.close(self.fd)
            self.fd = -1
            raise RunDirBusyError(
                f"{str(path)!r} is in use by another distillation run (its lock is held); wait "
                "for it to finish or choose another directory"
            ) from None

    def release(self) -> None:
        if self.fd >= 0:
            os.close(self.fd)
            self.fd = -1

    def __del__(self) -> None:
        self.release()


def _dumps(data: Any) -> bytes:
    return (json.dumps(data, indent=2, sort_keys=True, allow_nan=False) + "\n").encode()


@dataclass
class ResumeState:
    """What a resumed run gets back: the committed chunks, candidate trees and history."""

    chunks: list[Chunk] = field(default_factory=list)
    trees: list[Any] = field(default_factory=list)
    history: list[dict[str, Any]] = field(default_factory=list)

    @property
    def n_done(self) -> int:
        """Number of committed iterations."""
        return len(self.history)


class RunDir:
    """A distillation run directory (see the module docstring)."""

    def __init__(self, path: str | os.PathLike[str]) -> None:
        self.path = Path(path)
        self.data_dir = self.path / "data"
        self.tree_dir = self.path / "trees"
        self._entries: list[dict[str, Any]] = []
        self._lock: Any = None

    # ------------------------------------------------------------------ the lock
    def lock(self) -> None:
        """Take the directory's lock (an OS file lock on the directory itself, held while this
        object lives or until :meth:`unlock`), or raise :class:`RunDirBusyError` when another
        run or resume holds it. The OS drops the lock when the process dies, even by SIGKILL."""
        if self._lock is None:
            self._lock = _DirLock(self.path)

    def unlock(self) -> None:
        """Release the lock taken by :meth:`lock`."""
        if self._lock is not None:
            self._lock.release()
            self._lock = None

    # ------------------------------------------------------------------ opening
    def ensure_writable(self) -> None:
        """Create the directory if needed and prove it is writable (before any work starts)."""
        try:
            self.path.mkdir(parents=True, exist_ok=True)
            self.data_dir.mkdir(exist_ok=True)
            self.tree_dir.mkdir(exist_ok=True)
            probe = self.path / f"{_TMP_PREFIX}write-probe"
            probe.write_bytes(b"ok")
            probe.unlink()
        except OSError as exc:
            raise RunDirError(
                f"run directory {str(self.path)!r} is not writable: {exc.strerror or exc}; "
                "choose a directory you can write to"
            ) from exc

    def exists(self) -> bool:
        """Whether a run was started here (``config.json`` exists)."""
        return (self.path / CONFIG).is_file()

    def start(self, config: dict[str, Any]) -> None:
        """Begin a new run: refuse a directory that already holds one, then write the config."""
        self.ensure_writable()
        self.lock()
        if self.exists():
            raise RunDirError(
                f"{str(self.path)!r} already holds a distillation run; resume it (resume=True, "
                "CLI --resume) or choose an empty directory"
            )
        leftovers = [p.name for p in (self.path / MANIFEST, self.path / HISTORY) if p.exists()]
        if leftovers:
            raise CorruptRunError(
                f"{str(self.path)!r} has {leftovers} but no {CONFIG}; it is not a usable run "
                "directory (delete it or choose another)"
            )
        atomic_write_bytes(
            self.path / CONFIG,
            _dumps({"format": RUN_FORMAT, "version": RUN_VERSION, "settings": config}),
        )
        self._entries = []

    def resume(self, config: dict[str, Any]) -> ResumeState:
        """Reopen a run: check the settings, clean left-overs, load every committed iteration.

        A directory without ``config.json`` is started fresh (nothing was committed there).
        """
        self.ensure_writable()
        self.lock()
        if not self.exists():
            self.start(config)
            return ResumeState()
        saved = self._read_json(CONFIG)
        if (
            not isinstance(saved, dict)
            or saved.get("format") != RUN_FORMAT
            or "settings" not in saved
        ):
            fmt = saved.get("format") if isinstance(saved, dict) else None
            raise CorruptRunError(
                f"{self.path / CONFIG}: not a distillation run config (format {fmt!r}, "
                f"expected {RUN_FORMAT!r})"
            )
        self._check_settings(saved["settings"], config)
        entries = self._read_manifest()
        self._check_entries(entries)
        history = self._read_history(len(entries))
        state = ResumeState(history=history)
        from msviper_gym.tree import DecisionTree

        for entry in entries:
            chunk_path = self.path / entry["chunk"]
            tree_path = self.path / entry["tree"]
            for p, key in ((chunk_path, "chunk_sha256"), (tree_path, "tree_sha256")):
                if not p.is_file():
                    raise CorruptRunError(
                        f"{p}: listed in {MANIFEST} but missing; the run directory is damaged"
                    )
                if file_sha256(p) != entry[key]:
                    raise CorruptRunError(
                        f"{p}: checksum differs from {MANIFEST}; the file is damaged"
                    )
            try:
                chunk = Chunk.load(chunk_path)
            except ChunkFileError as exc:
                raise CorruptRunError(str(exc)) from exc
            if len(chunk) != entry["n_samples"]:
                raise CorruptRunError(
                    f"{chunk_path}: {len(chunk)} samples, {MANIFEST} says {entry['n_samples']}"
                )
            try:
                tree = DecisionTree.load(tree_path)
            except Exception as exc:
                raise CorruptRunError(f"{tree_path}: cannot be read as a tree: {exc}") from exc
            state.chunks.append(chunk)
            state.trees.append(tree)
        self._clean(entries)  # only once every committed file has been checked
        self._entries = list(entries)
        return state

    def _check_entries(self, entries: list[dict[str, Any]]) -> None:
        """Refuse manifest paths other than the ones :meth:`commit` writes, and a manifest
        missing from a directory that has committed iterations, before anything is removed."""
        for i, e in enumerate(entries):
            expected = (f"data/iter_{i:05d}.npz", f"trees/iter_{i:05d}.json")
            if (e["chunk"], e["tree"]) != expected:
                raise CorruptRunError(
                    f"{self.path / MANIFEST}: iteration {i} lists {e['chunk']!r:.80} and "
                    f"{e['tree']!r:.80}; expected {list(expected)} (the manifest is damaged)"
                )
        if entries or (self.path / MANIFEST).exists():
            return
        # Without a manifest only iteration 0 can have been in flight (killed before its commit);
        # files of a later iteration mean a manifest existed and was lost.
        later = sorted(
            p.name
            for folder in (self.data_dir, self.tree_dir)
            if folder.is_dir()
            for p in folder.iterdir()
            if p.is_file() and p.name.startswith("iter_") and not p.name.startswith("iter_00000.")
        )
        history = self.path / HISTORY
        n_lines = len(history.read_bytes().splitlines()) if history.is_file() else 0
        if later or n_lines > 1:
            raise CorruptRunError(
                f"{self.path / MANIFEST} is missing, but the run directory holds committed "
                f"iterations ({len(later)} iteration files such as {later[:2]}, {n_lines} "
                "history lines); refusing to start it over. Restore the manifest, or delete the "
                "directory to start again"
            )

    def _check_settings(self, saved: dict[str, Any], config: dict[str, Any]) -> None:
        current = json.loads(json.dumps(config))  # normalise tuples etc. as they were saved
        if saved == current:
            return
        keys = sorted(set(saved) | set(current))
        diffs = [
            f"{k}: run has {saved.get(k, '<unset>')!r}, now {current.get(k, '<unset>')!r}"
            for k in keys
            if saved.get(k, "<unset>") != current.get(k, "<unset>")
        ]
        raise ConfigMismatchError(
            f"cannot resume {str(self.path)!r} with different settings ({'; '.join(diffs)}); "
            "resume with the original settings or start a new run directory"
        )

    def _read_json(self, name: str) -> Any:
        path = self.path / name
        try:
            return json.loads(path.read_text(encoding="utf-8"))
        except (OSError, UnicodeDecodeError, json.JSONDecodeError) as exc:
            raise CorruptRunError(
                f"{path}: cannot be read as JSON ({exc}); the run directory is damaged"
            ) from exc

    def _read_manifest(self) -> list[dict[str, Any]]:
        if not (self.path / MANIFEST).exists():
            return []
        data = self._read_json(MANIFEST)
        entries = data.get("iterations") if isinstance(data, dict) else None
        required = {"iteration", "chunk", "chunk_sha256", "tree", "tree_sha256", "n_samples"}
        if not isinstance(entries, list) or any(
            not isinstance(e, dict) or not required <= e.keys() for e in entries
        ):
            raise CorruptRunError(
                f"{self.path / MANIFEST}: malformed (expected 'iterations' records with "
                f"{sorted(required)})"
            )
        for i, e in enumerate(entries):
            if e["iteration"] != i:
                raise CorruptRunError(
                    f"{self.path / MANIFEST}: iteration records out of order at #{i}"
                )
        return entries

    def _read_history(self, n: int) -> list[dict[str, Any]]:
        path = self.path / HISTORY
        if not path.exists():
            if n:
                raise CorruptRunError(f"{path}: missing, but {MANIFEST} lists {n} iterations")
            return []
        lines = path.read_bytes().split(b"\n")
        rows: list[dict[str, Any]] = []
        for i, raw in enumerate(lines):
            if len(rows) == n:
                break
            if not raw.strip():
                continue
            try:
                rows.append(json.loads(raw))
            except (json.JSONDecodeError, UnicodeDecodeError) as exc:
                raise CorruptRunError(f"{path}: line {i + 1} is not JSON ({exc})") from exc
        if len(rows) < n:
            raise CorruptRunError(
                f"{path}: has {len(rows)} records, {MANIFEST} lists {n} iterations"
            )
        # Drop lines of an iteration that was not committed (or a half-written line).
        atomic_write_bytes(
            path, b"".join(json.dumps(r, sort_keys=True).encode() + b"\n" for r in rows)
        )
        return rows

    def _clean(self, entries: list[dict[str, Any]]) -> None:
        keep = {self.path / e["chunk"] for e in entries} | {self.path / e["tree"] for e in entries}
        for folder in (self.path, self.data_dir, self.tree_dir):
            for p in folder.iterdir():
                if not p.is_file():
                    continue
                stale_tmp = p.name.startswith(_TMP_PREFIX) or p.name.endswith(".tmp")
                uncommitted = folder != self.path and p not in keep
                if stale_tmp or uncommitted:
                    p.unlink()

    # ------------------------------------------------------------------ committing
    def commit(self, iteration: int, chunk: Chunk, tree: Any, record: dict[str, Any]) -> None:
        """Persist one finished iteration (see the module docstring for the order)."""
        if iteration != len(self._entries):
            raise RunDirError(
                f"iteration {iteration} committed out of order (expected {len(self._entries)})"
            )
        stem = f"iter_{iteration:05d}"
        chunk_path = self.data_dir / f"{stem}.npz"
        tree_path = self.tree_dir / f"{stem}.json"
        chunk.save(chunk_path)
        tree.save(tree_path)  # DecisionTree.save writes a temporary file and renames it
        with open(tree_path, "rb+") as fh:
            os.fsync(fh.fileno())
        with open(self.path / HISTORY, "ab") as fh:
            fh.write(json.dumps(record, sort_keys=True).encode() + b"\n")
            fh.flush()
            os.fsync(fh.fileno())
        self._entries.append(
            {
                "iteration": iteration,
                "scenario": record.get("scenario"),
                "chunk": str(chunk_path.relative_to(self.path)),
                "chunk_sha256": file_sha256(chunk_path),
                "n_samples": len(chunk),
                "tree": str(tree_path.relative_to(self.path)),
                "tree_sha256": file_sha256(tree_path),
            }
        )
        manifest = {"format": RUN_FORMAT, "version": RUN_VERSION, "iterations": self._entries}
        atomic_write_bytes(self.path / MANIFEST, _dumps(manifest))

    def finish(self, best_tree: Any, result: dict[str, Any]) -> None:
        """Write the selected tree and the run's result (after the last iteration)."""
        best_tree.save(self.path / BEST_TREE)
        atomic_write_bytes(self.path / RESULT, _dumps(result))
