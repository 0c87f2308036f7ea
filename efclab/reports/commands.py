"""The ``efclab report`` verb: the PDF from a results folder (``efclab run`` is :mod:`efclab.pipeline`'s)."""

from __future__ import annotations

import argparse
from pathlib import Path

SECTION_CHOICES = ("identify", "sweep", "compare", "tune", "all")


def register(subparsers) -> None:
    report = subparsers.add_parser(
        "report",
        help="write the PDF report of a results folder (nothing recomputed)",
        description="Write a multi-page PDF from the saved results of a results folder (docs/results.md). "
        "'all' includes every section whose data exist and lists the absent ones; a named section whose "
        "data are missing is an error.",
    )
    report.add_argument("section", nargs="?", default="all", choices=SECTION_CHOICES, help="section (default: all)")
    report.add_argument("--from", dest="results", required=True, type=Path, metavar="RESULTS_DIR")
    report.add_argument("--out", type=Path, default=None, help="PDF to write (default: RESULTS_DIR/report.pdf)")
    report.set_defaults(handler=_report)


def _report(arguments: argparse.Namespace) -> int:
    from efclab.fileio import check_output_file
    from efclab.reports.document import build_report

    output = arguments.out if arguments.out is not None else arguments.results / "report.pdf"
    check_output_file(output, "--out", (".pdf",))
    summary = build_report(arguments.results, output, [arguments.section])
    absent = f"; absent: {', '.join(summary.absent)}" if summary.absent else ""
    print(f"{summary.path}: {summary.page_count} pages ({', '.join(summary.included)}{absent})")
    return 0
