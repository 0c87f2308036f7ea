"""Every script in benchmarks/ runs in its smallest mode (``--smallest``), so none of them can rot unnoticed.

The numbers they print are not checked here (benchmarks are measured, never timed tests): only that each runs to
the end, exits 0 and prints something.
"""

from __future__ import annotations

import subprocess
import sys
from pathlib import Path

import pytest

BENCHMARKS = sorted((Path(__file__).resolve().parents[1] / "benchmarks").glob("bench_*.py"))


def test_there_are_benchmarks():
    assert len(BENCHMARKS) >= 5


@pytest.mark.parametrize("script", BENCHMARKS, ids=lambda path: path.stem)
def test_benchmark_runs_in_its_smallest_mode(script):
    completed = subprocess.run(
        [sys.executable, str(script), "--smallest"], capture_output=True, text=True, timeout=600, check=False
    )
    assert completed.returncode == 0, completed.stderr[-2000:]
    assert completed.stdout.strip(), "the benchmark printed nothing"
