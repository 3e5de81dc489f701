"""The env benchmark runs end to end and reports every figure (no timing is asserted)."""

from __future__ import annotations

import pytest

from benchmarks import bench_env


def test_quick_benchmark_prints_all_figures(capsys: pytest.CaptureFixture[str]) -> None:
    bench_env.main(["--quick", "--single-steps", "300", "--batch-steps", "10", "--highway-steps", "3"])
    out = capsys.readouterr().out
    for label in ("single env", "batched x64", "memory per env", "tracemalloc", "RSS growth",
                  "highway-fast-v0", "ratio single / highway", "ratio batched / highway"):
        assert label in out, label
    assert "target >= 10,000" in out and "target >= 100,000" in out and "target <= 1 MB" in out
