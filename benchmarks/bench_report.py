"""Benchmark of the PDF report: pages per second, and fixed margins against matplotlib's constrained layout.

Builds the report of a complete synthetic results folder (every section, every optional file; the generator
of the report tests) twice in one run -- with the report's fixed subplot margins and with constrained layout --
and prints the wall times and their ratio. Run: ``python benchmarks/bench_report.py``.
"""

from __future__ import annotations

import sys
import tempfile
import time
from pathlib import Path

sys.path.insert(0, str(Path(__file__).resolve().parents[1] / "tests" / "reports"))

from reports_testkit import (  # noqa: E402
    sweep_frame,
    write_beta_study,
    write_compare_results,
    write_identify_results,
    write_manifest,
    write_tune_results,
)

import efclab.reports.pages as report_pages  # noqa: E402
from efclab.reports import build_report  # noqa: E402
from efclab.reports.style import CONTENT_RECT  # noqa: E402


def results_folder(base: Path) -> Path:
    directory = base / "results"
    (directory / "sweep").mkdir(parents=True)
    write_identify_results(directory)
    sweep_frame().to_csv(directory / "sweep" / "sweep.csv", index=False)
    write_beta_study(directory)
    write_compare_results(directory)
    write_tune_results(directory)
    write_manifest(directory, [directory / "sweep" / "sweep.csv"])
    return directory


def timed_build(directory: Path, output: Path, sections: tuple[str, ...] = ("all",)) -> tuple[float, int]:
    started = time.perf_counter()
    summary = build_report(directory, output, list(sections))
    return time.perf_counter() - started, summary.page_count


def main() -> None:
    import argparse

    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument(
        "--smallest", action="store_true", help="one build, no comparison (a smoke test of this script)"
    )
    arguments = parser.parse_args()
    with tempfile.TemporaryDirectory() as temporary:
        directory = results_folder(Path(temporary))
        if arguments.smallest:
            seconds, count = timed_build(directory, Path(temporary) / "smallest.pdf", ("sweep",))
            print(f"report of {count} pages in {seconds:.2f} s (--smallest: the sweep section, no layout comparison)")
            return
        timed_build(directory, Path(temporary) / "warm-up.pdf")  # font cache, imports
        fixed_s, pages = timed_build(directory, Path(temporary) / "fixed.pdf")
        original = report_pages.Figure.subplots_adjust

        def constrained(self, **_margins):
            self.set_layout_engine("constrained", rect=CONTENT_RECT, h_pad=0.08, w_pad=0.08)

        report_pages.Figure.subplots_adjust = constrained
        try:
            constrained_s, _ = timed_build(directory, Path(temporary) / "constrained.pdf")
        finally:
            report_pages.Figure.subplots_adjust = original
    print(f"report of {pages} pages: fixed margins {fixed_s:.1f} s ({pages / fixed_s:.2f} pages/s)")
    print(f"same report with constrained layout: {constrained_s:.1f} s")
    print(f"constrained / fixed = {constrained_s / fixed_s:.2f}")


if __name__ == "__main__":
    main()
