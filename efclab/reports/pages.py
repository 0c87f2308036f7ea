"""What a report section is made of: pages collected in a :class:`PageCollector`, the section's loaded data, and the
registry of sections (:func:`register_section`). The sections import this, the document imports the sections.
"""

from __future__ import annotations

from collections.abc import Callable
from dataclasses import dataclass
from pathlib import Path
from typing import Any

from matplotlib.figure import Figure

from efclab.reports.style import PAGE_SIZE_IN, SUBPLOT_MARGINS


@dataclass
class Page:
    """One page: its figure, the section it belongs to and its title (printed in the header)."""

    figure: Figure
    section: str
    title: str


class PageCollector:
    """Where sections put their pages; :meth:`new_page` gives a blank A4 landscape figure with a header."""

    def __init__(self, section: str) -> None:
        self.section = section
        self.pages: list[Page] = []

    def new_page(self, title: str, subtitle: str = "", constrained: bool = True) -> Figure:
        """A new page titled ``title``; lay out axes in it with ``figure.subplots``/``add_gridspec``.

        With ``constrained`` (the default) ``figure.subplots`` places the axes in the content region with fixed
        margins that leave room for tick and axis labels (faster to draw than matplotlib's constrained layout:
        benchmarks/bench_report.py); otherwise place them yourself within ``style.CONTENT_RECT``.
        """
        figure = Figure(figsize=PAGE_SIZE_IN)
        if constrained:
            figure.subplots_adjust(**SUBPLOT_MARGINS)
        figure.text(0.04, 0.955, title, ha="left", va="top", fontsize=16, fontweight="bold")
        if subtitle:
            figure.text(0.04, 0.915, subtitle, ha="left", va="top", fontsize=10.5, color="#333333")
        self.pages.append(Page(figure=figure, section=self.section, title=title))
        return figure


@dataclass(frozen=True)
class SectionData:
    """What a section's loader returns: the checked data, the files it read, and notes for the contents page."""

    content: Any
    files: tuple[Path, ...]
    notes: tuple[str, ...] = ()


@dataclass(frozen=True)
class Section:
    """A report section: a name for the command line, a title, a loader and a renderer.

    ``load(results_directory) -> SectionData`` checks the files and raises
    :class:`~efclab.reports.results.MissingResultsError` (absent) or :class:`InputError` (corrupt);
    ``render(data, pages)`` draws from the loaded data only. Sections appear in increasing ``order``
    (the pipeline's: identify 10, sweep 20, compare 30, tune 40).
    """

    name: str
    title: str
    description: str
    load: Callable[[Path], SectionData]
    render: Callable[[SectionData, PageCollector], None]
    order: int = 100


SECTIONS: dict[str, Section] = {}


def register_section(section: Section) -> Section:
    if section.name in SECTIONS or section.name == "all":
        raise ValueError(f"report section '{section.name}' registered twice")
    SECTIONS[section.name] = section
    return section
