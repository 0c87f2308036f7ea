"""The report document: pages collected from the sections, a title page, a contents page, one atomic PDF.

Sections add pages to a :class:`PageCollector`; :func:`build_report` loads every requested section first (so
bad input fails before anything is drawn), renders them, puts the title and contents pages in front, numbers
the pages and writes the PDF through :func:`efclab.fileio.atomic_path` -- a report is never half-written.
"""

from __future__ import annotations

import logging
from collections.abc import Sequence
from dataclasses import dataclass, field
from datetime import UTC, datetime
from pathlib import Path
from typing import Any

from efclab.errors import InputError
from efclab.reports.pages import SECTIONS, Page, PageCollector, Section, SectionData

LOGGER = logging.getLogger(__name__)


def available_sections() -> dict[str, Section]:
    """The registered sections, in report order."""
    import efclab.reports.sections  # noqa: F401  (registers the built-in sections)

    return dict(sorted(SECTIONS.items(), key=lambda item: item[1].order))


@dataclass(frozen=True)
class ReportSummary:
    """What :func:`build_report` wrote: the file, the page count, included and absent sections."""

    path: Path
    page_count: int
    included: tuple[str, ...]
    absent: dict[str, str] = field(default_factory=dict)
    page_titles: tuple[str, ...] = ()


def build_report(
    results_directory: str | Path, output: str | Path, requested: Sequence[str] = ("all",)
) -> ReportSummary:
    """Build the PDF report of a results folder.

    Parameters
    ----------
    results_directory : folder laid out as docs/results.md describes
    output : the PDF to write (atomically)
    requested : section names, or ``("all",)`` for every section whose data exist

    Raises
    ------
    InputError
        The folder does not exist; a requested section's data are missing; any file is corrupt; ``all``
        finds no section with data.
    """
    from efclab.fileio import verify_manifest_files
    from efclab.reports.results import MissingResultsError, listed_files

    results_directory = Path(results_directory)
    if not results_directory.is_dir():
        raise InputError(f"{results_directory}: results folder not found")
    available = available_sections()
    names = list(requested)
    include_all = names == ["all"]
    if include_all:
        names = list(available)
    for name in names:
        if name not in available:
            raise InputError(f"unknown report section '{name}' (choose from {', '.join([*available, 'all'])})")

    # The manifest is the truth of the folder: only the files it lists are drawn, and each must be as written.
    manifest = _read_manifest(results_directory)
    listed = verify_manifest_files(results_directory, manifest)
    loaded: dict[str, SectionData] = {}
    absent: dict[str, str] = {}
    for name in names:
        try:
            with listed_files(listed):
                loaded[name] = available[name].load(results_directory)
        except MissingResultsError as error:
            if not include_all:
                raise
            absent[name] = str(error)
            LOGGER.info("report: section %s absent (%s)", name, error)
    if not loaded:
        raise MissingResultsError(
            f"{results_directory}: no results to report (looked for {', '.join(sorted(absent))}: "
            + "; ".join(absent.values())
            + ")"
        )

    import matplotlib

    from efclab.reports.style import REPORT_STYLE

    with matplotlib.rc_context(REPORT_STYLE):
        section_pages: list[Page] = []
        for name, data in loaded.items():
            collector = PageCollector(available[name].title)
            available[name].render(data, collector)
            section_pages.extend(collector.pages)
        front = PageCollector("Overview")
        _title_page(front, results_directory, manifest)
        _contents_page(front, available, loaded, absent, section_pages, front_page_count=2)
        pages = front.pages + section_pages
        _write_pdf(pages, Path(output))
    return ReportSummary(
        path=Path(output),
        page_count=len(pages),
        included=tuple(loaded),
        absent=absent,
        page_titles=tuple(page.title for page in pages),
    )


def _read_manifest(results_directory: Path) -> dict[str, Any] | None:
    from efclab.reports.results import MANIFEST, read_json

    path = results_directory / MANIFEST
    if not path.exists():
        return None
    manifest = read_json(path)
    if not isinstance(manifest, dict):
        raise InputError(f"{path}: expected a JSON object")
    return manifest


def _write_pdf(pages: list[Page], output: Path) -> None:
    from matplotlib.backends.backend_pdf import PdfPages

    from efclab import __version__
    from efclab.fileio import atomic_path

    with atomic_path(output) as temporary:
        metadata = {
            "Title": "efclab report",
            "Subject": "Secondary lateral semi-active MR suspension, energy flow control (EFC)",
            "Creator": f"efclab {__version__}",
        }
        with PdfPages(temporary, metadata=metadata) as document:
            for number, page in enumerate(pages, start=1):
                figure = page.figure
                figure.text(0.04, 0.02, f"efclab report · {page.section}", ha="left", va="bottom", fontsize=8.5)
                figure.text(0.96, 0.02, f"page {number} of {len(pages)}", ha="right", va="bottom", fontsize=8.5)
                document.savefig(figure)
    for page in pages:
        page.figure.clear()


def _title_page(front: PageCollector, results_directory: Path, manifest: dict[str, Any] | None) -> None:
    """What, when, from which inputs (with their hashes), with which versions; the run's stages and budgets."""
    from efclab import __version__
    from efclab.reports.tables import Table, draw_table

    figure = front.new_page(
        "efclab report",
        "Secondary lateral semi-active MR suspension of a metro vehicle — energy flow control (EFC)",
        constrained=False,
    )
    manifest = manifest or {}
    now = datetime.now(UTC).isoformat(timespec="seconds")
    lines = [
        ("Results folder", _shorten(str(results_directory.resolve()), 90)),
        ("Report written (UTC)", f"{now}, by efclab {__version__}"),
    ]
    if not manifest:
        lines.append(("Run manifest", "manifest.json absent: the run's inputs, settings and versions are unknown"))
    else:
        lines += [
            ("Run started (UTC)", str(manifest.get("created_utc", "unknown"))),
            ("Command", str(manifest.get("command", "unknown"))),
            ("Seed", str(manifest.get("seed", "none"))),
        ]
    settings = manifest.get("settings") if isinstance(manifest.get("settings"), dict) else {}
    scalars = {key: value for key, value in settings.items() if not isinstance(value, dict | list)}
    if scalars:
        lines.append(("Settings", _shorten(", ".join(f"{key} = {value}" for key, value in scalars.items()), 110)))
    header = figure.add_axes((0.04, 0.69, 0.92, 0.18))
    header.set_axis_off()
    for index, (key, value) in enumerate(lines):
        y = 1.0 - index * 0.16
        header.text(0.0, y, key, ha="left", va="top", fontsize=10.5, fontweight="bold")
        header.text(0.2, y, value, ha="left", va="top", fontsize=10.5)

    inputs = manifest.get("inputs") if isinstance(manifest.get("inputs"), list) else []
    input_rows = [
        [_shorten(str(entry.get("file", "?")), 58), str(entry.get("sha256", "?"))]
        for entry in inputs[:8]
        if isinstance(entry, dict)
    ]
    if len(inputs) > 8:
        input_rows.append([f"... and {len(inputs) - 8} more (see manifest.json)", ""])
    draw_table(
        figure.add_axes((0.04, 0.38, 0.62, 0.28)),
        Table(
            columns=["Input file", "SHA-256"],
            rows=input_rows or [["(no input files recorded)", ""]],
            column_weights=[0.95, 1.3],
            monospace_columns=frozenset({1}),
            caption="Inputs of the run",
        ),
        font_size=6.8,
        row_height=0.085,
    )
    stages = settings.get("stages") if isinstance(settings.get("stages"), list) else []
    stage_rows = [
        [
            str(stage.get("name", "?")),
            str(stage.get("status", "?")),
            _shorten(str(stage.get("detail", "")), 92),
            f"{float(stage.get('wall_time_s', float('nan'))):.0f}",
        ]
        for stage in stages
        if isinstance(stage, dict)
    ]
    if stage_rows:
        draw_table(
            figure.add_axes((0.04, 0.07, 0.62, 0.27)),
            Table(
                columns=["Stage", "Status", "Result", "Time / s"],
                rows=stage_rows,
                column_weights=[0.5, 0.45, 3.3, 0.4],
                caption="Stages of the run",
            ),
            font_size=6.8,
            row_height=0.1,
        )
    versions = manifest.get("versions") if isinstance(manifest.get("versions"), dict) else {}
    version_rows = [[str(name), _shorten(str(value), 24)] for name, value in versions.items()]
    draw_table(
        figure.add_axes((0.70, 0.38, 0.26, 0.28)),
        Table(columns=["Package", "Version"], rows=version_rows or [["(unknown)", ""]], caption="Versions of the run"),
        font_size=6.8,
        row_height=0.075,
    )
    budgets = settings.get("budgets") if isinstance(settings.get("budgets"), dict) else {}
    budget_rows = [[str(key), _shorten(str(value), 30)] for key, value in budgets.items()]
    if budget_rows:
        draw_table(
            figure.add_axes((0.70, 0.07, 0.26, 0.27)),
            Table(columns=["Budget", "Value"], rows=budget_rows, caption="Budgets of the run"),
            font_size=6.8,
            row_height=0.1,
        )


def _contents_page(
    front: PageCollector,
    available: dict[str, Section],
    loaded: dict[str, SectionData],
    absent: dict[str, str],
    section_pages: list[Page],
    front_page_count: int,
) -> None:
    from efclab.fileio import sha256_of_file
    from efclab.reports.tables import Table, draw_table

    figure = front.new_page(
        "Contents", "Sections of this report, where their pages start, and what is absent", constrained=False
    )
    axes = [figure.add_axes((0.04, 0.52, 0.92, 0.36)), figure.add_axes((0.04, 0.08, 0.92, 0.4))]
    first_page: dict[str, int] = {}
    for number, page in enumerate(section_pages, start=front_page_count + 1):
        first_page.setdefault(page.section, number)
    rows, bold = [], set()
    for name, section in available.items():
        if name in loaded:
            data = loaded[name]
            status = "included" + (f" ({'; '.join(data.notes)})" if data.notes else "")
            rows.append([section.title, _shorten(status, 95), str(first_page.get(section.title, "–"))])
        elif name in absent:
            rows.append([section.title, _shorten(f"absent: {absent[name]}", 95), "–"])
            bold.add((len(rows) - 1, 1))
    draw_table(
        axes[0],
        Table(
            columns=["Section", "Status", "Page"],
            rows=rows,
            bold=frozenset(bold),
            column_weights=[0.22, 0.7, 0.08],
        ),
        font_size=9.5,
        row_height=0.12,
    )
    file_rows = []
    for data in loaded.values():
        for path in data.files:
            file_rows.append([_shorten(str(path), 70), sha256_of_file(path)])
    shown = file_rows[:14]
    if len(file_rows) > 14:
        shown.append([f"... and {len(file_rows) - 14} more", ""])
    draw_table(
        axes[1],
        Table(
            columns=["Results file read", "SHA-256"],
            rows=shown,
            column_weights=[1.0, 1.1],
            monospace_columns=frozenset({1}),
            caption="Every page was drawn from these saved results (nothing recomputed)",
        ),
        font_size=7.5,
        row_height=0.065,
    )


def _shorten(text: str, length: int) -> str:
    """Keep the end of long paths (the informative part), the start of other text."""
    if len(text) <= length:
        return text
    if "/" in text and " " not in text:
        return "..." + text[-(length - 3) :]
    return text[: length - 3] + "..."
