"""Damper test measurements: the CSV schema, its validation, and the in-memory test record.

One test per file. Optional comment lines ``# key: value`` come first (provenance, e.g. ``# synthetic: true``),
then a header naming the columns with their units, then one row per sample::

    # source: 10mm1Hz0x5A.txt of DanielMaurelE/vRTHS_AMBC_MRdamper
    time_s,displacement_m,velocity_m_per_s,force_N,current_A
    0,4.2749043e-06,0.00101,25.208754,0.5

``velocity_m_per_s`` is optional (derived from the displacement by central differences when absent).
``current_A`` is the *commanded* current: constant in a sine test, changing in a current-step test.
Every problem is reported as an :class:`~efclab.errors.InputError` with one line naming the file, the row
(the line number in the file) and the column.
"""

from __future__ import annotations

import csv
import os
from collections.abc import Mapping
from dataclasses import dataclass, field
from pathlib import Path

import numpy as np

from efclab.errors import InputError
from efclab.fileio import atomic_path, parse_number, read_text_file

TIME = "time_s"
DISPLACEMENT = "displacement_m"
VELOCITY = "velocity_m_per_s"
FORCE = "force_N"
CURRENT = "current_A"
COLUMNS = (TIME, DISPLACEMENT, VELOCITY, FORCE, CURRENT)
OPTIONAL_COLUMNS = frozenset({VELOCITY})

# Largest plausible magnitudes of a damper-rig test, used to catch values in the wrong unit (mm in a metres
# column, mm/s in a m/s column, kN or kgf confusions that overshoot).
PLAUSIBLE_LIMIT = {DISPLACEMENT: 0.5, VELOCITY: 5.0, FORCE: 1.0e6}
UNIT_HINT = {DISPLACEMENT: "millimetres in a metres column?", VELOCITY: "mm/s in a m/s column?", FORCE: ""}
CURRENT_RANGE_A = (0.0, 1.0)
MINIMUM_ROWS = 10
# Relative deviation of one sampling interval from the file's median interval that is still "uniform".
SAMPLING_TOLERANCE = 0.01
# A current that varies by less than this over a test counts as constant (sine test).
CONSTANT_CURRENT_TOLERANCE_A = 1.0e-6


@dataclass(frozen=True, eq=False)
class DamperTest:
    """One rig test in SI units.

    Attributes
    ----------
    name : short name (the file stem), used in reports
    time_s : sample times, s, strictly increasing and uniformly spaced
    displacement_m : piston displacement x_m, m
    velocity_m_per_s : piston velocity, m/s
    force_N : measured damper force, N
    current_A : commanded coil current, A, in 0–1 A
    source : the file the test was read from ("" when built in memory)
    metadata : the ``# key: value`` comment lines of the file
    velocity_derived : True when the file had no velocity column
    """

    name: str
    time_s: np.ndarray
    displacement_m: np.ndarray
    velocity_m_per_s: np.ndarray
    force_N: np.ndarray
    current_A: np.ndarray
    source: str = ""
    metadata: Mapping[str, str] = field(default_factory=dict)
    velocity_derived: bool = False

    def __post_init__(self) -> None:
        size = np.shape(self.time_s)
        for name in (DISPLACEMENT, VELOCITY, FORCE, CURRENT):
            if np.shape(getattr(self, name)) != size:
                raise ValueError(
                    f"DamperTest {self.name}: {name} has shape {np.shape(getattr(self, name))}, not {size}"
                )

    @property
    def sample_count(self) -> int:
        return int(np.size(self.time_s))

    @property
    def sample_time_s(self) -> float:
        return float(np.median(np.diff(self.time_s)))

    @property
    def duration_s(self) -> float:
        return float(self.time_s[-1] - self.time_s[0])

    @property
    def constant_current(self) -> bool:
        return float(np.ptp(self.current_A)) <= CONSTANT_CURRENT_TOLERANCE_A

    @property
    def kind(self) -> str:
        """``"sine"`` when the current is constant, ``"step"`` otherwise."""
        return "sine" if self.constant_current else "step"

    @property
    def mean_current_A(self) -> float:
        return float(np.mean(self.current_A))

    @property
    def synthetic(self) -> bool:
        return str(self.metadata.get("synthetic", "false")).strip().lower() == "true"


def _number(text: str, path: Path, row: int, column: str) -> float:
    return parse_number(text, path, row, column)


def read_test_csv(path: str | os.PathLike[str]) -> DamperTest:
    """Read and validate one test file of the schema above.

    Raises
    ------
    InputError
        For a missing or empty file, a missing, unknown or repeated column, a row of the wrong length, a
        value that is not a finite number, time that does not increase or is not uniformly sampled, a current
        outside 0–1 A, or a value implausible for its unit. The message names file, row and column.
    """
    path = Path(path)
    lines = read_text_file(path).splitlines()  # one reader for every CSV: BOM, UTF-16, binary, folders

    metadata: dict[str, str] = {}
    header_row = 0
    for index, line in enumerate(lines):
        stripped = line.strip()
        if not stripped:
            continue
        if stripped.startswith("#"):
            key, separator, value = stripped.lstrip("#").partition(":")
            if separator:
                metadata[key.strip()] = value.strip()
            continue
        header_row = index + 1
        break
    if header_row == 0:
        raise InputError(f"{path}: empty file (expected a header {','.join(COLUMNS)})")

    header = [name.strip() for name in next(csv.reader([lines[header_row - 1]]))]
    seen: set[str] = set()
    for position, name in enumerate(header, start=1):
        if name not in COLUMNS:
            raise InputError(
                f"{path}: row {header_row}, column {position}: unknown column {name!r} "
                f"(expected {', '.join(COLUMNS)}; {', '.join(sorted(OPTIONAL_COLUMNS))} optional)"
            )
        if name in seen:
            raise InputError(f"{path}: row {header_row}, column {position}: column {name!r} appears twice")
        seen.add(name)
    for name in COLUMNS:
        if name not in seen and name not in OPTIONAL_COLUMNS:
            raise InputError(f"{path}: row {header_row}: missing column {name!r} (header: {','.join(header)})")

    values: dict[str, list[float]] = {name: [] for name in header}
    row_numbers: list[int] = []
    for index in range(header_row, len(lines)):
        line = lines[index]
        if not line.strip() or line.lstrip().startswith("#"):
            continue
        row = index + 1
        fields = next(csv.reader([line]))
        if len(fields) != len(header):
            raise InputError(f"{path}: row {row}: expected {len(header)} values, found {len(fields)}")
        for name, text in zip(header, fields, strict=True):
            values[name].append(_number(text, path, row, name))
        row_numbers.append(row)
    if len(row_numbers) < MINIMUM_ROWS:
        raise InputError(f"{path}: row {header_row + 1}: only {len(row_numbers)} data rows (need {MINIMUM_ROWS})")

    rows = np.asarray(row_numbers)
    arrays = {name: np.asarray(column, dtype=float) for name, column in values.items()}
    check_columns(path, arrays, rows)
    velocity_derived = VELOCITY not in arrays
    if velocity_derived:
        arrays[VELOCITY] = np.gradient(arrays[DISPLACEMENT], arrays[TIME])
        _check_ranges(path, {VELOCITY: arrays[VELOCITY]}, rows, derived=True)
    return DamperTest(
        name=path.stem,
        time_s=arrays[TIME],
        displacement_m=arrays[DISPLACEMENT],
        velocity_m_per_s=arrays[VELOCITY],
        force_N=arrays[FORCE],
        current_A=arrays[CURRENT],
        source=str(path),
        metadata=metadata,
        velocity_derived=velocity_derived,
    )


def check_columns(path: str | os.PathLike[str], arrays: Mapping[str, np.ndarray], rows: np.ndarray) -> None:
    """Validate SI columns (time increasing and uniform, current in range, plausible magnitudes).

    ``rows`` gives the file row of each sample, for the messages. Raises :class:`InputError`.
    """
    path = Path(path)
    _check_time(path, arrays[TIME], rows)
    _check_ranges(path, arrays, rows)


def _check_time(path: Path, time_s: np.ndarray, rows: np.ndarray) -> None:
    steps = np.diff(time_s)
    bad = np.flatnonzero(steps <= 0.0)
    if bad.size:
        k = bad[0] + 1
        raise InputError(
            f"{path}: row {rows[k]}, column {TIME}: time {time_s[k]:g} s does not increase "
            f"(previous row {time_s[k - 1]:g} s)"
        )
    typical = float(np.median(steps))
    uneven = np.flatnonzero(np.abs(steps - typical) > SAMPLING_TOLERANCE * typical)
    if uneven.size:
        k = uneven[0] + 1
        raise InputError(
            f"{path}: row {rows[k]}, column {TIME}: sampling interval {steps[k - 1]:g} s differs from the "
            f"file's {typical:g} s by more than {100 * SAMPLING_TOLERANCE:g} % (uniform sampling required)"
        )


def _check_ranges(path: Path, arrays: Mapping[str, np.ndarray], rows: np.ndarray, derived: bool = False) -> None:
    if CURRENT in arrays:
        current = arrays[CURRENT]
        low, high = CURRENT_RANGE_A
        outside = np.flatnonzero((current < low) | (current > high))
        if outside.size:
            k = outside[0]
            raise InputError(
                f"{path}: row {rows[k]}, column {CURRENT}: current {current[k]:g} A outside {low:g}–{high:g} A"
            )
    for name, limit in PLAUSIBLE_LIMIT.items():
        if name not in arrays:
            continue
        column = arrays[name]
        outside = np.flatnonzero(np.abs(column) > limit)
        if outside.size:
            k = outside[0]
            what = f"column {name}" + (" (derived from displacement_m)" if derived else "")
            unit = name.rsplit("_", 1)[-1] if name != VELOCITY else "m/s"
            raise InputError(
                f"{path}: row {rows[k]}, {what}: {column[k]:g} {unit} is implausible for a damper test "
                f"(|value| <= {limit:g}) {UNIT_HINT[name]}".rstrip()
            )


def write_test_csv(test: DamperTest, path: str | os.PathLike[str], metadata: Mapping[str, str] | None = None) -> Path:
    """Write ``test`` in the schema above, atomically; ``metadata`` (or the test's own) becomes comment lines."""
    path = Path(path)
    comments = dict(test.metadata if metadata is None else metadata)
    table = np.column_stack([test.time_s, test.displacement_m, test.velocity_m_per_s, test.force_N, test.current_A])
    with atomic_path(path) as temporary:
        with open(temporary, "w", encoding="utf-8", newline="") as stream:
            for key, value in comments.items():
                stream.write(f"# {key}: {value}\n")
            stream.write(",".join(COLUMNS) + "\n")
            np.savetxt(stream, table, delimiter=",", fmt=["%.9g", "%.9g", "%.9g", "%.9g", "%.6g"])
    return path
