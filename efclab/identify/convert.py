"""Converter of the source's four-column text format to the CSV schema of :mod:`efclab.identify.measurements`.

The source (DanielMaurelE/vRTHS_AMBC_MRdamper, see data/mr-damper-sine/SOURCE.md) writes one sine test per
file named ``<amplitude>mm<frequency>Hz<current>A.txt``, ``x`` standing for the decimal point
(``10mm1Hz0x25A.txt``: 10 mm, 1 Hz, 0.25 A). Whitespace separated, no header, four columns:
time (s), piston displacement (mm), piston velocity (mm/s), damper force (N).
"""

from __future__ import annotations

import os
import re
import tempfile
from dataclasses import dataclass
from pathlib import Path

import numpy as np

from efclab.errors import InputError
from efclab.fileio import parse_number, read_text_file
from efclab.identify.measurements import (
    CURRENT,
    DISPLACEMENT,
    FORCE,
    MINIMUM_ROWS,
    TIME,
    VELOCITY,
    DamperTest,
    check_columns,
    read_test_csv,
    write_test_csv,
)

_NAME = re.compile(r"^(?P<amplitude>\d+(?:x\d+)?)mm(?P<frequency>\d+(?:x\d+)?)Hz(?P<current>\d+(?:x\d+)?)A$")
SOURCE_COLUMNS = ("time_s", "displacement_mm", "velocity_mm_per_s", "force_N")


@dataclass(frozen=True)
class SourceTestName:
    """What a source file name says: amplitude in m, frequency in Hz, current in A."""

    amplitude_m: float
    frequency_Hz: float
    current_A: float


def parse_source_name(path: str | os.PathLike[str]) -> SourceTestName:
    """Amplitude, frequency and current from a name like ``5mm3Hz0x75A.txt``."""
    stem = Path(path).stem
    match = _NAME.match(stem)
    if not match:
        raise InputError(
            f"{path}: file name {Path(path).name!r} is not <amplitude>mm<frequency>Hz<current>A.txt "
            "('x' for the decimal point, e.g. 10mm1Hz0x25A.txt)"
        )

    def number(text: str) -> float:
        return float(text.replace("x", "."))

    name = SourceTestName(
        amplitude_m=number(match["amplitude"]) * 1e-3,
        frequency_Hz=number(match["frequency"]),
        current_A=number(match["current"]),
    )
    if not 0.0 <= name.current_A <= 1.0:
        raise InputError(f"{path}: current {name.current_A:g} A in the file name is outside 0–1 A")
    if name.amplitude_m <= 0 or name.frequency_Hz <= 0:
        raise InputError(f"{path}: amplitude and frequency in the file name must be positive")
    return name


def source_moving_average_samples(time_s: np.ndarray, frequency_Hz: float) -> int:
    """The source's moving-average window: round(1/(10 T_s f)) samples."""
    sample_time = float(np.median(np.diff(time_s)))
    return max(1, int(round(1.0 / (10.0 * sample_time * frequency_Hz))))


def read_source_text(path: str | os.PathLike[str]) -> tuple[DamperTest, SourceTestName]:
    """Read one source text file into a :class:`DamperTest` in SI units (mm -> m, mm/s -> m/s)."""
    path = Path(path)
    name = parse_source_name(path)
    lines = read_text_file(path, "source file").splitlines()  # the one text reader: BOM, UTF-16, binary, folders
    rows: list[list[float]] = []
    row_numbers: list[int] = []
    for index, line in enumerate(lines, start=1):
        fields = line.split()
        if not fields:
            continue
        if len(fields) != len(SOURCE_COLUMNS):
            raise InputError(f"{path}: row {index}: expected 4 values, found {len(fields)}")
        row = []
        for column, text in zip(SOURCE_COLUMNS, fields, strict=True):
            value = parse_number(text, path, index, column)
            row.append(value)
        rows.append(row)
        row_numbers.append(index)
    if not rows:
        raise InputError(f"{path}: empty file")
    if len(rows) < MINIMUM_ROWS:
        raise InputError(f"{path}: row {row_numbers[-1]}: only {len(rows)} data rows (need {MINIMUM_ROWS})")
    table = np.asarray(rows)
    arrays = {
        TIME: table[:, 0],
        DISPLACEMENT: table[:, 1] * 1e-3,
        VELOCITY: table[:, 2] * 1e-3,
        FORCE: table[:, 3],
        CURRENT: np.full(len(table), name.current_A),
    }
    check_columns(path, arrays, np.asarray(row_numbers))
    test = DamperTest(
        name=path.stem,
        time_s=arrays[TIME],
        displacement_m=arrays[DISPLACEMENT],
        velocity_m_per_s=arrays[VELOCITY],
        force_N=arrays[FORCE],
        current_A=arrays[CURRENT],
        source=str(path),
        metadata={
            "converted_from": path.name,
            "amplitude_m": f"{name.amplitude_m:g}",
            "frequency_Hz": f"{name.frequency_Hz:g}",
            "current_A": f"{name.current_A:g}",
            "units_of_source": "time s, displacement mm, velocity mm/s, force N",
            # the source smoothed displacement and force with a causal moving average of a tenth of a period
            # (sincronize.m: windowSize = round(1/(10*Ts*f))); the fit models it (efclab.identify.smoothing)
            "moving_average_samples": str(source_moving_average_samples(arrays[TIME], name.frequency_Hz)),
        },
    )
    return test, name


def convert_files(
    sources: list[str | os.PathLike[str]], output_folder: str | os.PathLike[str], extra_metadata: dict | None = None
) -> list[Path]:
    """Convert each source file to ``<output_folder>/<stem>.csv``; validate every file before writing any.

    The written file is read back through :func:`~efclab.identify.measurements.read_test_csv`, so a
    converted test is known to satisfy the schema. Returns the written paths.
    """
    tests = [read_source_text(source)[0] for source in sources]
    output_folder = Path(output_folder)
    output_folder.mkdir(parents=True, exist_ok=True)
    # Written and read back in a temporary folder first; moved into place only when every file passed, so a
    # refused file leaves nothing behind (the folder is removed on any error, also on Ctrl-C and SIGTERM).
    with tempfile.TemporaryDirectory(prefix=".convert.", dir=output_folder) as staging:
        staged = []
        for test in tests:
            metadata = dict(test.metadata)
            metadata.update(extra_metadata or {})
            temporary = Path(staging) / f"{test.name}.csv"
            write_test_csv(test, temporary, metadata)
            read_test_csv(temporary)
            staged.append(temporary)
        written = []
        for temporary in staged:
            destination = output_folder / temporary.name
            os.replace(temporary, destination)
            written.append(destination)
    return written
