"""The one JSON sanitiser and atomic writer (``msviper_gym._jsonio``)."""

from __future__ import annotations

import json
import math
import os
from dataclasses import dataclass
from pathlib import Path

import numpy as np
import pytest

from msviper_gym._jsonio import atomic_write_bytes, dumps, to_jsonable, write_json


@dataclass
class _Point:
    x: float
    tags: tuple[str, ...]


def test_to_jsonable_turns_everything_into_json_types() -> None:
    value = {
        1: np.int64(3),
        "f": np.float32(0.5),
        "nan": math.nan,
        "inf": np.float64(np.inf),
        "b": np.bool_(True),
        "arr": np.arange(3),
        "set": {5, 1, 3, 8},
        "range": range(2),
        "path": Path("a/b"),
        "dc": _Point(1.0, ("a",)),
        "obj": object,
    }
    out = to_jsonable(value)
    assert out == {
        "1": 3,
        "f": 0.5,
        "nan": None,
        "inf": None,
        "b": True,
        "arr": [0, 1, 2],
        "set": [1, 3, 5, 8],
        "range": [0, 1],
        "path": os.fspath(Path("a/b")),
        "dc": {"x": 1.0, "tags": ["a"]},
        "obj": str(object),
    }
    assert type(out["1"]) is int and type(out["b"]) is bool
    json.dumps(out, allow_nan=False)  # strict JSON


def test_a_set_of_mixed_types_keeps_its_members() -> None:
    assert sorted(map(str, to_jsonable({1, "a"}))) == ["1", "a"]


def test_dumps_is_strict_and_stable() -> None:
    assert dumps({"b": 1, "a": [1.5, math.nan]}, indent=None, sort_keys=True) == '{"a": [1.5, null], "b": 1}'


def test_write_json_is_atomic_and_leaves_no_temporary(tmp_path: Path) -> None:
    target = tmp_path / "sub" / "out.json"
    assert write_json(target, {"a": np.int32(1)}) == target
    assert target.read_text(encoding="utf-8") == '{\n  "a": 1\n}\n'
    assert [p.name for p in target.parent.iterdir()] == ["out.json"]
    assert target.stat().st_mode & 0o777 == 0o644
    target.chmod(0o600)
    write_json(target, [1])
    assert json.loads(target.read_text()) == [1] and target.stat().st_mode & 0o777 == 0o600


def test_a_failed_write_keeps_the_old_file(tmp_path: Path) -> None:
    target = tmp_path / "keep.bin"
    atomic_write_bytes(target, b"old")
    with pytest.raises(TypeError):
        atomic_write_bytes(target, "not bytes")  # type: ignore[arg-type]
    assert target.read_bytes() == b"old"
    assert [p.name for p in tmp_path.iterdir()] == ["keep.bin"]


def test_the_report_and_dataset_writers_are_this_one() -> None:
    from msviper_gym import report
    from msviper_gym.distill import dataset

    assert report.to_jsonable is to_jsonable
    assert dataset.atomic_write_bytes is atomic_write_bytes
