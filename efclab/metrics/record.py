"""Reading a measured acceleration record: a CSV with a ``time_s`` column and accelerations in m/s^2.

Every defect of the file is an InputError of one line naming the file and, where there is one, the data row
(1-based, the header not counted; the file line is one more) and the column.
"""

from __future__ import annotations

import io
from dataclasses import dataclass
from pathlib import Path

import numpy as np

from efclab.errors import InputError
from efclab.fileio import read_text_file

TIME_COLUMN = "time_s"
# Largest relative deviation of one time step from the median step still counted as uniform sampling
# (covers time stamps printed with a few significant digits).
UNIFORM_STEP_TOLERANCE = 1e-3


@dataclass(frozen=True, eq=False)
class AccelerationRecord:
    """One acceleration channel of a CSV file.

    Attributes
    ----------
    path
        The file read.
    column
        Name of the acceleration column (m/s^2).
    time_s
        Sample times in s, strictly increasing, uniform.
    acceleration_m_per_s2
        The acceleration samples in m/s^2.
    sample_rate_Hz
        (N - 1) / (t_last - t_first) in Hz.
    """

    path: Path
    column: str
    time_s: np.ndarray
    acceleration_m_per_s2: np.ndarray
    sample_rate_Hz: float


def _rows(indices: np.ndarray) -> str:
    row = int(indices[0]) + 1
    return f"row {row} (file line {row + 1})"


def read_acceleration_csv(path: str | Path, column: str | None = None) -> AccelerationRecord:
    """Read the time and one acceleration column of a CSV file, checking it.

    Parameters
    ----------
    path
        CSV file with a header line; one column ``time_s`` (s) and one or more acceleration columns (m/s^2).
    column
        Acceleration column to read; may be omitted when the file has exactly one column besides ``time_s``.

    Returns
    -------
    AccelerationRecord

    Raises
    ------
    InputError
        Missing or empty file, missing column, no data rows, a missing, NaN or non-numeric value, non-increasing
        time, or non-uniform sampling.
    """
    import pandas as pd

    path = Path(path)
    text = read_text_file(path)  # one reader for every CSV: BOM, UTF-16, binary, folders
    if not text.strip():
        raise InputError(f"{path}: file is empty")
    try:
        # Blank lines are kept (as missing values) so that row numbers match the file's lines.
        table = pd.read_csv(
            io.StringIO(text), skipinitialspace=True, skip_blank_lines=False, dtype=str, keep_default_na=False
        )
    except (pd.errors.ParserError, pd.errors.EmptyDataError) as error:
        message = " ".join(str(error).split())
        raise InputError(f"{path}: not a readable CSV file ({message})") from None
    table.columns = [str(name).strip() for name in table.columns]
    names = list(table.columns)
    if TIME_COLUMN not in names:
        raise InputError(f"{path}: no '{TIME_COLUMN}' column (columns: {', '.join(names)})")
    others = [name for name in names if name != TIME_COLUMN]
    if column is None:
        if len(others) != 1:
            listed = ", ".join(others) if others else "none"
            raise InputError(f"{path}: choose the acceleration column with --column (columns besides time_s: {listed})")
        column = others[0]
    elif column not in names or column == TIME_COLUMN:
        raise InputError(f"{path}: no column '{column}' (columns besides time_s: {', '.join(others) or 'none'})")
    selected = table[[TIME_COLUMN, column]]
    # Trailing blank lines are not data.
    filled = (selected.apply(lambda series: series.str.strip()) != "").any(axis=1).to_numpy()
    if not filled.any():
        raise InputError(f"{path}: no data rows")
    selected = selected.iloc[: int(np.flatnonzero(filled)[-1]) + 1]
    values = {}
    for name in (TIME_COLUMN, column):
        text = selected[name].str.strip()
        numbers = pd.to_numeric(text, errors="coerce").to_numpy(dtype=float)
        missing = np.flatnonzero(text.to_numpy() == "")
        if missing.size:
            raise InputError(f"{path}: missing value in column '{name}' at {_rows(missing)}")
        bad = np.flatnonzero(~np.isfinite(numbers))
        if bad.size:
            cell = text.iloc[int(bad[0])]
            if not np.isnan(numbers[bad[0]]):
                kind = f"infinite value {cell!r}"
            elif cell.lower().lstrip("+-") == "nan":
                kind = "NaN"
            else:
                kind = f"non-numeric value {cell!r}"
            raise InputError(f"{path}: {kind} in column '{name}' at {_rows(bad)}")
        values[name] = numbers
    time = values[TIME_COLUMN]
    if time.size < 2:
        raise InputError(f"{path}: only {time.size} data row; a record needs at least 2")
    step = np.diff(time)
    not_increasing = np.flatnonzero(step <= 0.0)
    if not_increasing.size:
        raise InputError(f"{path}: {TIME_COLUMN} does not increase at {_rows(not_increasing + 1)}")
    median_step = float(np.median(step))
    uneven = np.flatnonzero(np.abs(step - median_step) > UNIFORM_STEP_TOLERANCE * median_step)
    if uneven.size:
        index = int(uneven[0])
        raise InputError(
            f"{path}: non-uniform sampling at {_rows(uneven + 1)}: step {step[index]:.6g} s, "
            f"median step {median_step:.6g} s"
        )
    return AccelerationRecord(
        path=path,
        column=column,
        time_s=time,
        acceleration_m_per_s2=values[column],
        sample_rate_Hz=float((time.size - 1) / (time[-1] - time[0])),
    )
