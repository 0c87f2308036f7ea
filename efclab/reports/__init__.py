"""PDF reports built only from saved results (docs/results.md).

Public entry points: :func:`build_report` (``efclab report``), :func:`available_sections` (the section
registry) and :func:`register_section`; ``efclab run`` (:mod:`efclab.pipeline`) calls them last. They are
imported on first use, so that ``efclab --help`` (which imports the verbs' modules) does not load matplotlib.
"""

from __future__ import annotations

import importlib
from typing import Any

_EXPORTS = {
    "MissingResultsError": "efclab.reports.results",
    "ReportSummary": "efclab.reports.document",
    "Section": "efclab.reports.pages",
    "SectionData": "efclab.reports.pages",
    "available_sections": "efclab.reports.document",
    "build_report": "efclab.reports.document",
    "register_section": "efclab.reports.pages",
}

__all__ = sorted(_EXPORTS)


def __getattr__(name: str) -> Any:
    if name in _EXPORTS:
        return getattr(importlib.import_module(_EXPORTS[name]), name)
    raise AttributeError(f"module 'efclab.reports' has no attribute {name!r}")
