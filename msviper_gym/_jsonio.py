"""The one JSON sanitiser and the one atomic file writer of msviper-gym.

Everything the package writes as JSON (reports, findings, manifests, run folders) goes through
:func:`to_jsonable`, so the same value is written the same way everywhere:

* mappings become objects with string keys; lists, tuples and ranges become arrays; sets become
  sorted arrays (so a file does not depend on hash order);
* dataclass instances become objects of their fields;
* numpy scalars and arrays become Python numbers, booleans and nested lists;
* non-finite floats (NaN, infinity) become ``null``, as strict JSON has neither;
* paths become strings; anything else becomes its ``str``.

Files are written by :func:`atomic_write_bytes`: to a temporary file beside the target that is
flushed to disk and renamed over it, so a reader (or a crash) never sees half a file. The
temporary name starts with ``.`` and ends with ``.tmp``, which is how a run folder recognises a
stale one.

The tree's JSON format keeps its own validator (:func:`msviper_gym.tree._checks.jsonable`): it
*checks* a document and refuses what is not JSON with a :class:`~msviper_gym.tree.TreeError`
naming the path, where this module *converts* what it is given.
"""

from __future__ import annotations

import json
import math
import os
import tempfile
from collections.abc import Mapping
from dataclasses import fields, is_dataclass
from pathlib import Path
from typing import Any

import numpy as np

__all__ = ["atomic_write_bytes", "atomic_write_text", "dumps", "to_jsonable", "write_json"]


def _sorted(values: Any) -> list[Any]:
    try:
        return sorted(values)
    except TypeError:  # mixed types: keep the set's own order
        return list(values)


def to_jsonable(obj: Any) -> Any:
    """``obj`` as plain JSON types (see the module docstring for the rules)."""
    if isinstance(obj, Mapping):
        return {str(k): to_jsonable(v) for k, v in obj.items()}
    if is_dataclass(obj) and not isinstance(obj, type):
        return {f.name: to_jsonable(getattr(obj, f.name)) for f in fields(obj)}
    if isinstance(obj, set | frozenset):
        return [to_jsonable(v) for v in _sorted(obj)]
    if isinstance(obj, list | tuple | range):
        return [to_jsonable(v) for v in obj]
    if isinstance(obj, np.ndarray):
        return to_jsonable(obj.tolist())
    if isinstance(obj, np.bool_ | bool):
        return bool(obj)
    if isinstance(obj, np.integer):
        return int(obj)
    if isinstance(obj, float | np.floating):
        value = float(obj)
        return value if math.isfinite(value) else None
    if isinstance(obj, os.PathLike):
        return os.fspath(obj)
    if obj is None or isinstance(obj, str | int):
        return obj
    return str(obj)


def dumps(obj: Any, *, indent: int | None = 2, sort_keys: bool = False) -> str:
    """Strict JSON text of :func:`to_jsonable` ``(obj)`` (no NaN, no trailing newline)."""
    return json.dumps(to_jsonable(obj), indent=indent, sort_keys=sort_keys, allow_nan=False)


def _fsync_dir(path: Path) -> None:
    try:
        fd = os.open(path, os.O_RDONLY)
    except OSError:  # pragma: no cover - platforms without directory fds
        return
    try:
        os.fsync(fd)
    except OSError:  # pragma: no cover
        pass
    finally:
        os.close(fd)


def atomic_write_bytes(path: str | os.PathLike[str], data: bytes) -> Path:
    """Write ``data`` to ``path`` so that the file is either absent/old or complete; return it.

    The bytes go to a temporary file in the same folder, are flushed to disk, and the file is
    renamed over ``path`` (an atomic operation on POSIX and Windows). An existing file keeps its
    permissions; a new one gets ``0o644``.
    """
    target = Path(path)
    folder = target.parent
    try:
        mode = target.stat().st_mode & 0o777
    except FileNotFoundError:
        mode = 0o644
    fd, tmp = tempfile.mkstemp(prefix=f".{target.name}.", suffix=".tmp", dir=folder)
    try:
        with os.fdopen(fd, "wb") as fh:
            fh.write(data)
            fh.flush()
            os.fsync(fh.fileno())
        os.chmod(tmp, mode)  # mkstemp makes the file private
        os.replace(tmp, target)
    except BaseException:
        Path(tmp).unlink(missing_ok=True)
        raise
    _fsync_dir(folder)
    return target


def atomic_write_text(path: str | os.PathLike[str], text: str) -> Path:
    """:func:`atomic_write_bytes` of ``text`` in UTF-8."""
    return atomic_write_bytes(path, text.encode("utf-8"))


def write_json(
    path: str | os.PathLike[str], data: Any, *, indent: int | None = 2, sort_keys: bool = False
) -> Path:
    """Write :func:`dumps` ``(data)`` and a newline to ``path`` atomically, creating its folder."""
    target = Path(path)
    target.parent.mkdir(parents=True, exist_ok=True)
    return atomic_write_text(target, dumps(data, indent=indent, sort_keys=sort_keys) + "\n")
