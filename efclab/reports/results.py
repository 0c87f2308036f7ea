"""Reading a results folder (docs/results.md) with one-line errors that name what is missing or corrupt.

The report reads only saved results; every loader goes through these helpers, so a missing file, a missing
column or a value that is not a finite number is reported as ``PATH: ...`` (with row and column where known)
before any page is drawn.
"""

from __future__ import annotations

import contextlib
import contextvars
import io
import json
import math
from collections.abc import Iterable, Iterator, Sequence
from pathlib import Path
from typing import Any

from efclab.errors import InputError
from efclab.fileio import parse_number, read_text_file
from efclab.layout import (  # noqa: F401 - the layout's names, re-exported for the section loaders
    COMPARE_DELAY,
    COMPARE_INDICES,
    COMPARE_MOVING_SPERLING,
    COMPARE_SPECTRA,
    COMPARE_SPEED_RAMP,
    COMPARE_TIME_HISTORIES,
    IDENTIFY_CURVES,
    IDENTIFY_DAMPER,
    IDENTIFY_FIT,
    IDENTIFY_INVERSE_MAP,
    IDENTIFY_STEPS,
    MANIFEST,
    REPORT,
    SWEEP_BETA_STUDY,
    SWEEP_TABLE,
    TUNE_C_CODE,
    TUNE_CONFIG,
    TUNE_EVALUATIONS,
    TUNE_GRID,
    TUNE_RESULT,
)


class MissingResultsError(InputError):
    """A results file a section needs does not exist (as opposed to existing but being corrupt).

    ``efclab report all`` lists such a section as absent; naming the section explicitly makes it an error.
    """


# The files the folder's manifest vouches for (set by build_report through listed_files); None: every file present.
_LISTED: contextvars.ContextVar[frozenset[Path] | None] = contextvars.ContextVar("listed_files", default=None)


@contextlib.contextmanager
def listed_files(files: frozenset[Path] | None) -> Iterator[None]:
    """Within this block the loaders see only ``files`` (None: every file), see :func:`present`."""
    token = _LISTED.set(files)
    try:
        yield
    finally:
        _LISTED.reset(token)


def present(path: Path) -> bool:
    """A results file exists and, when the folder's manifest lists its files, is one of them: a file the run did
    not write (left from another run, or from an interrupted stage) is not drawn."""
    listed = _LISTED.get()
    return path.is_file() and (listed is None or path.resolve() in listed)


def require_file(path: Path) -> Path:
    if not present(path):
        unlisted = " (not written by the run of manifest.json)" if path.is_file() else ""
        raise MissingResultsError(f"{path}: missing{unlisted}")
    return path


def read_json(path: Path) -> Any:
    """A JSON results file; missing -> MissingResultsError, unreadable -> InputError."""
    require_file(path)
    try:
        return json.loads(path.read_text(encoding="utf-8"))
    except json.JSONDecodeError as error:
        raise InputError(f"{path}: not valid JSON (line {error.lineno}, column {error.colno}: {error.msg})") from None
    except UnicodeDecodeError:
        raise InputError(f"{path}: not a UTF-8 text file") from None


def read_csv(
    path: Path,
    required: Sequence[str],
    numeric: Iterable[str] = (),
    optional_numeric: Iterable[str] = (),
    text: Iterable[str] = (),
):
    """A CSV results file as a pandas DataFrame, checked column by column.

    Parameters
    ----------
    path : the file
    required : columns that must be present
    numeric : columns whose every value must be a finite number
    optional_numeric : columns whose values must be finite numbers where not empty (NaN allowed)
    text : columns whose every value must be a non-empty string

    Rows are numbered as a spreadsheet shows them: the header is row 1, the first data row is row 2.
    """
    import pandas

    require_file(path)
    content = read_text_file(path, "results file")  # one reader for every CSV: BOM, UTF-16, binary
    try:
        frame = pandas.read_csv(io.StringIO(content), dtype=str, keep_default_na=False, skipinitialspace=True)
    except pandas.errors.EmptyDataError:
        raise InputError(f"{path}: empty") from None
    except pandas.errors.ParserError as error:
        raise InputError(f"{path}: not a readable CSV file ({str(error).splitlines()[0]})") from None
    frame.columns = [str(name).strip() for name in frame.columns]
    for column in required:
        if column not in frame.columns:
            raise InputError(f"{path}: column '{column}' missing")
    if len(frame) == 0:
        raise InputError(f"{path}: no data rows")
    for column in text:
        for index, value in enumerate(frame[column]):
            if not str(value).strip():
                raise InputError(f"{path}: row {index + 2}, column '{column}': empty")
        frame[column] = frame[column].str.strip()
    for column, allow_empty in [(name, False) for name in numeric] + [(name, True) for name in optional_numeric]:
        if column not in frame.columns:
            continue
        values = _finite_column(frame[column], allow_empty)
        if values is None:  # a bad cell: the cell by cell reading names it
            values = []
            for index, raw in enumerate(frame[column]):
                if not allow_empty and str(raw).strip().lower() in ("", "nan"):
                    raise InputError(f"{path}: row {index + 2}, column '{column}': empty or NaN")
                values.append(parse_number(raw, path, index + 2, f"'{column}'", allow_empty=allow_empty))
        frame[column] = values
    return frame


def _finite_column(cells, allow_empty: bool):
    """The column's numbers (NaN for empty or "nan" cells if ``allow_empty``) when every other cell is a finite
    number, else None. One pass in C: the same float() per stripped cell as parse_number (a report's 64 000-row
    time histories took 0.26 s cell by cell, 0.07 s so)."""
    import numpy as np

    stripped = cells.astype(str).str.strip()
    empty = stripped.str.lower().isin(("", "nan")).to_numpy()
    if empty.any() and not allow_empty:
        return None
    try:
        values = np.asarray(stripped.where(~empty, "nan").to_numpy(dtype=object), dtype=float)
    except (TypeError, ValueError):
        return None
    if not np.isfinite(values[~empty]).all():
        return None
    return values


def check_range(path: Path, frame, column: str, lower: float | None = None, upper: float | None = None) -> None:
    """Every non-NaN value of ``column`` within [lower, upper]; the first offending row is named."""
    for index, value in enumerate(frame[column]):
        if value != value:
            continue
        if (lower is not None and value < lower) or (upper is not None and value > upper):
            bounds = f"[{'-inf' if lower is None else lower}, {'inf' if upper is None else upper}]"
            raise InputError(f"{path}: row {index + 2}, column '{column}': {value:g} outside {bounds}")


def check_choices(path: Path, frame, column: str, choices: Sequence[str]) -> None:
    """Every value of the text column ``column`` is one of ``choices``; the first other row is named."""
    for index, value in enumerate(frame[column]):
        if value not in choices:
            raise InputError(
                f"{path}: row {index + 2}, column '{column}': unknown value {value!r} (expected {', '.join(choices)})"
            )


def check_unique(path: Path, frame, columns: Sequence[str]) -> None:
    """No two rows share the same values of ``columns`` (e.g. strategy and frequency)."""
    duplicated = frame.duplicated(subset=list(columns), keep="first")
    if duplicated.any():
        index = int(duplicated.to_numpy().nonzero()[0][0])
        key = ", ".join(f"{name}={frame[name].iloc[index]}" for name in columns)
        raise InputError(f"{path}: row {index + 2}: duplicate row for {key}")


def require_keys(path: Path, mapping: Any, keys: Sequence[str], where: str = "") -> None:
    """A JSON object has every key in ``keys``; ``where`` names the object inside the file."""
    location = f" {where}" if where else ""
    if not isinstance(mapping, dict):
        raise InputError(f"{path}:{location} expected a JSON object")
    for key in keys:
        if key not in mapping:
            raise InputError(f"{path}:{location} key '{key}' missing")


def finite_number(path: Path, value: Any, where: str) -> float:
    if isinstance(value, bool) or not isinstance(value, int | float) or not math.isfinite(value):
        raise InputError(f"{path}: {where}: expected a finite number, got {value!r}")
    return float(value)
