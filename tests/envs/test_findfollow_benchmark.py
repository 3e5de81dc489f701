"""The find-and-follow benchmark runs end to end and prints every figure (no timing is asserted)."""

from __future__ import annotations

import pytest

from benchmarks import bench_findfollow


def test_quick_benchmark_prints_all_figures(capsys: pytest.CaptureFixture[str]) -> None:
    bench_findfollow.main(["--quick", "--single-steps", "200", "--batch-steps", "5",
                           "--highway-steps", "3"])
    out = capsys.readouterr().out
    for label in ("exit, single env", "find, single env", "follow, single env",
                  "follow, batched x64", "warehouse generation", "MSViper/Indoor-v0",
                  "highway-fast-v0", "ratio FindFollow batched / highway"):
        assert label in out, label
    assert out.count("target >= 10,000") == 4 and out.count("target >= 100,000") == 2
    assert out.count("; cpu ") == 7 and out.startswith("load average")  # 6 rates, generation
