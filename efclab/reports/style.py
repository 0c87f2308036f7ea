"""The shared look of every report page: A4 landscape, readable fonts, embedded TrueType, one colour per strategy.

Pages are plain :class:`matplotlib.figure.Figure` objects (no pyplot, so no display and no global figure
registry); the style is applied with :func:`matplotlib.rc_context` around building and saving, so importing
efclab never changes the user's matplotlib settings.
"""

from __future__ import annotations

from typing import Any

from efclab.control.catalogue import (  # noqa: F401 - the one home of the strategies' look, used by the sections
    STRATEGY_COLOURS,
    STRATEGY_LABELS,
    STRATEGY_ORDER,
    sort_strategies,
    strategy_colour,
    strategy_label,
    strategy_line_style,
)
from efclab.figures.compare import PROFILE_LABELS, profile_label  # noqa: F401 - for the sections

# A4 landscape, inches.
PAGE_SIZE_IN = (11.69, 8.27)

# The region of a page the content (axes, tables) may use, in figure fractions (left, bottom, width, height):
# the header (page title) sits above it, the footer (section, page number) below.
CONTENT_RECT = (0.04, 0.06, 0.93, 0.82)

# Fixed subplot margins inside the content region (figure fractions): room for tick labels and axis labels.
SUBPLOT_MARGINS = {"left": 0.075, "right": 0.965, "bottom": 0.11, "top": 0.855, "wspace": 0.28, "hspace": 0.42}

REPORT_STYLE: dict[str, Any] = {
    # TrueType (Type 42) fonts embedded in the PDF instead of Type 3 bitmaps: searchable, sharp, printable.
    "pdf.fonttype": 42,
    "ps.fonttype": 42,
    "font.family": "DejaVu Sans",
    "mathtext.fontset": "dejavusans",
    # Math in the regular face: no extra oblique font to embed, and labels match the body text.
    "mathtext.default": "regular",
    "font.size": 10,
    "axes.titlesize": 12,
    "axes.labelsize": 11,
    "xtick.labelsize": 10,
    "ytick.labelsize": 10,
    "legend.fontsize": 9,
    "legend.framealpha": 0.9,
    "axes.grid": True,
    "axes.grid.which": "both",
    "grid.alpha": 0.35,
    "grid.linewidth": 0.6,
    "lines.linewidth": 1.6,
    "axes.spines.top": False,
    "axes.spines.right": False,
    "savefig.dpi": 150,
    "figure.dpi": 100,
    "pdf.compression": 6,
}
