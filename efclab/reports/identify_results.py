"""The identification's saved results for the report: the model force simulated on every rig test, once.

The report draws measured against model loops, residuals and step responses, but never recomputes; this
module (called by ``efclab run`` after the damper is identified) simulates the identified damper -- at lab scale,
lag and delay included -- on each test with :func:`efclab.models.damper.mr_damper.simulate_force` and writes
``identify/fit.csv``, ``curves.csv``, ``steps.csv`` and ``inverse_map.csv`` (formats in docs/results.md).

fit % = 100 (1 - ||y - y_model|| / ||y - mean(y)||) and the RMSE are computed here over the whole test on the
measured force as recorded (no smoothing), so they can differ slightly from the identification's own figures.
"""

from __future__ import annotations

import math
from collections.abc import Iterable, Mapping, Sequence
from dataclasses import dataclass
from pathlib import Path
from typing import Any

import numpy as np

# The loops show the last whole cycles of each sine test (past the start-up transient), at most this many.
LOOP_CYCLES = 2
# Velocities and forces (lab scale) at which the inverse model's current is tabulated for the map.
INVERSE_MAP_VELOCITIES = 31
INVERSE_MAP_FORCES = 41


@dataclass(frozen=True)
class TestFit:
    """How well the model reproduces one test."""

    series: str
    test: str
    current_A: float
    used_in_fit: bool
    fit_percent: float
    rmse_N: float


def fit_percent(measured: np.ndarray, model: np.ndarray) -> float:
    """100 (1 - ||y - y_model|| / ||y - mean(y)||), %."""
    spread = float(np.linalg.norm(measured - np.mean(measured)))
    return 100.0 * (1.0 - float(np.linalg.norm(measured - model)) / spread) if spread > 0 else math.nan


def series_label(test: Any) -> str:
    """The amplitude and frequency of a sine test ("10 mm 1 Hz") from its metadata, else the kind of test."""
    metadata = getattr(test, "metadata", {}) or {}
    try:
        amplitude_mm = 1e3 * float(metadata["amplitude_m"])
        frequency = float(metadata["frequency_Hz"])
        return f"{amplitude_mm:g} mm {frequency:g} Hz"
    except (KeyError, ValueError):
        return "step tests" if getattr(test, "kind", "sine") == "step" else "sine tests"


def _last_cycles(test: Any, frequency_Hz: float | None) -> np.ndarray:
    """Indices of the last LOOP_CYCLES whole cycles of a sine test (the whole test if the frequency is unknown)."""
    time = np.asarray(test.time_s)
    if not frequency_Hz:
        return np.arange(time.size)
    start = time[-1] - LOOP_CYCLES / frequency_Hz
    return np.flatnonzero(time >= max(start, time[0]))


def save_identification_results(
    directory: str | Path,
    model: Any,
    tests: Sequence[Any],
    fitted: Iterable[str] = (),
    figures: Mapping[str, tuple[float, float]] | None = None,
) -> list[Path]:
    """Simulate ``model`` on every test and write the identify/ files the report reads.

    Parameters
    ----------
    directory : the results folder (files go to its ``identify/``)
    model : an :class:`~efclab.models.damper.mr_damper.MRDamperModel` (simulated at lab scale)
    tests : :class:`~efclab.identify.measurements.DamperTest` objects, sine and step tests
    fitted : names of the tests the model was fitted on (the others are validation tests)
    figures : the identification's own (fit %, RMSE in N) per test name, e.g. scored after its warm-up and
        through the rig's smoothing; they replace the figures computed here for those tests

    Returns
    -------
    The files written.
    """
    import pandas

    from efclab.backend import NUMPY
    from efclab.fileio import write_csv_atomic
    from efclab.models.damper.mr_damper import simulate_force
    from efclab.reports.results import IDENTIFY_CURVES, IDENTIFY_FIT, IDENTIFY_INVERSE_MAP, IDENTIFY_STEPS

    directory = Path(directory)
    fitted = set(fitted)
    lab = model.at_lab_scale()
    fits, curves, steps = [], [], []
    for test in tests:
        force, _ = simulate_force(lab, test.time_s, test.displacement_m, test.velocity_m_per_s, test.current_A)
        measured = np.asarray(test.force_N, dtype=float)
        series = series_label(test)
        own = (figures or {}).get(test.name)
        fits.append(
            TestFit(
                series=series,
                test=test.name,
                current_A=float(np.mean(test.current_A)) if test.kind == "sine" else float(np.max(test.current_A)),
                used_in_fit=test.name in fitted,
                fit_percent=fit_percent(measured, force) if own is None else float(own[0]),
                rmse_N=float(np.sqrt(np.mean((measured - force) ** 2))) if own is None else float(own[1]),
            )
        )
        if test.kind == "sine":
            metadata = getattr(test, "metadata", {}) or {}
            frequency = float(metadata["frequency_Hz"]) if "frequency_Hz" in metadata else None
            keep = _last_cycles(test, frequency)
            curves.append(
                pandas.DataFrame(
                    {
                        "series": series,
                        "test": test.name,
                        "current_A": float(np.mean(test.current_A)),
                        "time_s": np.asarray(test.time_s)[keep],
                        "displacement_m": np.asarray(test.displacement_m)[keep],
                        "velocity_m_per_s": np.asarray(test.velocity_m_per_s)[keep],
                        "force_measured_N": measured[keep],
                        "force_model_N": force[keep],
                    }
                )
            )
        else:
            steps.append(
                pandas.DataFrame(
                    {
                        "test": test.name,
                        "time_s": test.time_s,
                        "current_command_A": test.current_A,
                        "force_measured_N": measured,
                        "force_model_N": force,
                    }
                )
            )
    written = []
    fit_frame = pandas.DataFrame(
        [
            {
                "series": fit.series,
                "test": fit.test,
                "current_A": fit.current_A,
                "used_in_fit": int(fit.used_in_fit),
                "fit_percent": fit.fit_percent,
                "rmse_N": fit.rmse_N,
            }
            for fit in fits
        ]
    )
    for frame, relative in (
        (fit_frame, IDENTIFY_FIT),
        (pandas.concat(curves, ignore_index=True) if curves else None, IDENTIFY_CURVES),
        (pandas.concat(steps, ignore_index=True) if steps else None, IDENTIFY_STEPS),
    ):
        if frame is not None:
            path = directory / relative
            path.parent.mkdir(parents=True, exist_ok=True)
            write_csv_atomic(path, frame)
            written.append(path)
    table = lab.inverse_table
    velocities = np.linspace(0.0, max(table.velocity_m_per_s), INVERSE_MAP_VELOCITIES)
    forces = np.linspace(0.0, 1.1 * float(np.max(table.force_N)), INVERSE_MAP_FORCES)
    grid_velocity, grid_force = np.meshgrid(velocities, forces, indexing="ij")
    current = np.asarray(table.current_for(NUMPY, grid_velocity.ravel(), grid_force.ravel()), dtype=float)
    inverse = pandas.DataFrame(
        {"velocity_m_per_s": grid_velocity.ravel(), "force_N": grid_force.ravel(), "current_A": current}
    )
    path = directory / IDENTIFY_INVERSE_MAP
    write_csv_atomic(path, inverse)
    written.append(path)
    return written
