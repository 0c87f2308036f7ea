"""Tables drawn as real text grids on report pages (searchable text, not pictures of DataFrames)."""

from __future__ import annotations

from collections.abc import Sequence
from dataclasses import dataclass, field

from matplotlib.axes import Axes

from efclab.metrics.indices import change_against_reference_percent


@dataclass(frozen=True)
class Table:
    """A table to draw: a header row, body rows of strings, and which cells to emphasise.

    Attributes
    ----------
    columns : header labels (units in them, e.g. "RMS jerk / m s⁻³")
    rows : body rows, each as many strings as there are columns
    bold : (row, column) indices of body cells to print in bold (e.g. the best value of a column)
    column_weights : relative column widths; equal when empty
    monospace_columns : columns printed in a monospace font (hashes, file names)
    caption : a line printed above the table
    note : a line printed below the table
    """

    columns: Sequence[str]
    rows: Sequence[Sequence[str]]
    bold: frozenset[tuple[int, int]] = field(default_factory=frozenset)
    column_weights: Sequence[float] = ()
    monospace_columns: frozenset[int] = field(default_factory=frozenset)
    caption: str = ""
    note: str = ""

    def __post_init__(self) -> None:
        width = len(self.columns)
        if width == 0:
            raise ValueError("Table needs at least one column")
        for index, row in enumerate(self.rows):
            if len(row) != width:
                raise ValueError(f"Table row {index} has {len(row)} cells, expected {width}")
        if self.column_weights and len(self.column_weights) != width:
            raise ValueError("Table.column_weights needs one weight per column")


def draw_table(axes: Axes, table: Table, font_size: float = 9.5, row_height: float | None = None) -> None:
    """Draw ``table`` filling ``axes`` (whose frame and ticks are switched off).

    Cells are left-aligned in the first column and right-aligned (numbers) elsewhere; the header has a
    shaded band and body rows alternate a light shade, so long rows stay readable.
    """
    axes.set_axis_off()
    axes.set_xlim(0.0, 1.0)
    axes.set_ylim(0.0, 1.0)
    weights = list(table.column_weights) or [1.0] * len(table.columns)
    total = sum(weights)
    edges = [0.0]
    for weight in weights:
        edges.append(edges[-1] + weight / total)
    top = 0.96 if table.caption else 1.0
    bottom = 0.05 if table.note else 0.0
    line_count = len(table.rows) + 1 + 0.75 * max(str(label).count("\n") for label in table.columns)
    height = row_height if row_height is not None else min(0.08, (top - bottom) / max(line_count, 1))
    padding = 0.006
    if table.caption:
        axes.text(0.0, 1.0, table.caption, ha="left", va="top", fontsize=font_size + 1, fontweight="bold")

    # Numbers are right-aligned (digits line up), text left-aligned; a column is numeric when all its cells are.
    numeric_columns = {
        column
        for column in range(len(table.columns))
        if column > 0 and table.rows and all(_looks_numeric(row[column]) for row in table.rows)
    }

    def cell_text(row_index: int, column: int, text: str, y: float, header: bool) -> None:
        left, right = edges[column], edges[column + 1]
        align_right = column in numeric_columns
        x = right - padding if align_right else left + padding
        weight = "bold" if header or (row_index, column) in table.bold else "normal"
        family = "DejaVu Sans Mono" if column in table.monospace_columns and not header else "DejaVu Sans"
        axes.text(
            x,
            y,
            text,
            ha="right" if align_right else "left",
            va="center",
            fontsize=font_size,
            fontweight=weight,
            family=family,
            clip_on=False,
        )

    # A header with line breaks gets a taller band.
    header_lines = max(str(label).count("\n") + 1 for label in table.columns)
    header_height = height * (1.0 + 0.75 * (header_lines - 1))
    y_top = top
    axes.fill_between([0.0, 1.0], y_top - header_height, y_top, color="#d9e2ec", linewidth=0)
    for column, label in enumerate(table.columns):
        cell_text(-1, column, label, y_top - header_height / 2, header=True)
    axes.plot([0.0, 1.0], [y_top - header_height] * 2, color="#334e68", linewidth=1.0, clip_on=False)
    for row_index, row in enumerate(table.rows):
        row_top = y_top - header_height - height * row_index
        if row_index % 2 == 1:
            axes.fill_between([0.0, 1.0], row_top - height, row_top, color="#f0f4f8", linewidth=0)
        for column, text in enumerate(row):
            cell_text(row_index, column, text, row_top - height / 2, header=False)
    table_bottom = y_top - header_height - height * len(table.rows)
    axes.plot([0.0, 1.0], [table_bottom, table_bottom], color="#334e68", linewidth=1.0, clip_on=False)
    if table.note:
        axes.text(0.0, table_bottom - 0.015, table.note, ha="left", va="top", fontsize=font_size - 0.5, color="#333333")


def _looks_numeric(text: str) -> bool:
    """A cell that is a number, possibly with a bracketed change or a percent ("2.33", "−12.0 %", "4.31 (25.4 %)",
    "–" for missing), as opposed to text that merely starts with a digit ("10 mm 1 Hz")."""
    text = text.strip().replace("−", "-")
    if text in ("", "–", "-"):
        return True
    if "(" in text:
        text = text[: text.index("(")].strip()
    text = text.removesuffix("%").strip()
    try:
        float(text)
    except ValueError:
        return False
    return True


def chunk_rows(rows: Sequence[Sequence[str]], per_page: int) -> list[list[Sequence[str]]]:
    """Split table rows into pages of at most ``per_page`` rows (at least one page, possibly empty)."""
    if per_page < 1:
        raise ValueError("per_page must be at least 1")
    pages = [list(rows[start : start + per_page]) for start in range(0, len(rows), per_page)]
    return pages or [[]]


def format_number(value: float, digits: int = 3) -> str:
    """A number with ``digits`` significant digits, or an en dash when it is missing (NaN)."""
    if value is None or value != value:
        return "–"
    if value == 0:
        return "0"
    magnitude = abs(value)
    if magnitude >= 1e5 or magnitude < 1e-3:
        return f"{value:.{max(digits - 1, 0)}e}"
    return f"{value:.{digits}g}" if magnitude >= 10 ** (digits - 1) else f"{value:#.{digits}g}".rstrip(".")


def format_change_percent(value: float, reference: float) -> str:
    """The paper's change relative to soft: positive when the index fell (an improvement)."""
    change = change_against_reference_percent(value, reference)
    return "–" if change != change else f"{change:+.1f} %"
