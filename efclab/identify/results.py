"""The one writer of the identification's results for the report (docs/results.md): the identified damper
simulated once on every rig test and scored with the one fit definition (:mod:`efclab.identify.scoring`), so
that the report prints the figures ``efclab validate`` prints for the same damper and test.

Files, under the results folder (names in :mod:`efclab.layout`):

- ``identify/fit.csv``: ``series, test, file, current_A, used_in_fit, fit_percent, rmse_N, warm_up_s`` (a step
  test has no current: empty);
- ``identify/bands.csv``: ``series, test, file, current_A, used_in_fit, velocity_low_m_per_s,
  velocity_high_m_per_s, samples, fit_percent, rmse_N`` per test and |v| band (an open band's high end and a
  band of fewer than 20 scored samples' figures empty);
- ``identify/curves.csv``: measured and model force of the last two cycles of each sine test;
- ``identify/steps.csv``: the current-step tests, whole;
- ``identify/inverse_map.csv``: the inverse model's current on a grid of velocity and force (Eqs. 36–38).
"""

from __future__ import annotations

import math
import os
from collections.abc import Iterable, Sequence
from pathlib import Path
from typing import Any

import numpy as np

from efclab.fileio import write_csv_atomic
from efclab.identify.measurements import DamperTest
from efclab.identify.scoring import model_measurement, score, series_of, sine_frequency_Hz
from efclab.layout import IDENTIFY_BANDS, IDENTIFY_CURVES, IDENTIFY_FIT, IDENTIFY_INVERSE_MAP, IDENTIFY_STEPS

# The loops show the last whole cycles of each sine test, at most this many.
LOOP_CYCLES = 2
# Velocities and forces (lab scale) at which the inverse model's current is tabulated for the map.
INVERSE_MAP_VELOCITIES = 31
INVERSE_MAP_FORCES = 41


def _write_csv(frame: Any, path: Path) -> Path:
    path.parent.mkdir(parents=True, exist_ok=True)
    write_csv_atomic(path, frame)
    return path


def save_identification_results(
    directory: str | os.PathLike[str],
    model: Any,
    tests: Sequence[DamperTest],
    fitted: Iterable[str] = (),
    warm_up_s: float | None = None,
) -> list[Path]:
    """Simulate ``model`` (an MRDamperModel, at lab scale) on every test and write the identify/ files.

    Parameters
    ----------
    directory : the results folder (files go to its ``identify/``)
    tests : sine and step tests
    fitted : names of the tests the model was fitted on
    warm_up_s : a fixed warm-up for every test; None: each test's own (:func:`efclab.identify.scoring.warm_up`)

    Returns
    -------
    The files written.
    """
    import pandas

    from efclab.backend import NUMPY

    directory = Path(directory)
    fitted = set(fitted)
    fit_rows, band_rows, curves, steps = [], [], [], []
    for test in tests:
        prepared, predicted = model_measurement(model, test, warm_up_s)
        figure = score(prepared, predicted, test.name in fitted)
        common = {
            "series": series_of(test),
            "test": test.name,
            "file": test.source or test.name,
            "current_A": None if math.isnan(figure.current_A) else figure.current_A,
            "used_in_fit": int(figure.used_in_fit),
        }
        fit_rows.append(
            {**common, "fit_percent": figure.fit_percent, "rmse_N": figure.rmse_N, "warm_up_s": figure.scored_from_s}
        )
        for band in figure.bands:
            band_rows.append(
                {
                    **common,
                    "velocity_low_m_per_s": band.lower_m_per_s,
                    "velocity_high_m_per_s": None if math.isinf(band.upper_m_per_s) else band.upper_m_per_s,
                    "samples": band.samples,
                    "fit_percent": band.fit_percent,
                    "rmse_N": band.rmse_N,
                }
            )
        if test.constant_current:
            keep = np.flatnonzero(test.time_s >= test.time_s[-1] - LOOP_CYCLES / sine_frequency_Hz(test))
            keep = keep[keep >= prepared.first_scored]
            curves.append(
                pandas.DataFrame(
                    {
                        "series": common["series"],
                        "test": test.name,
                        "current_A": test.mean_current_A,
                        "time_s": test.time_s[keep],
                        "displacement_m": test.displacement_m[keep],
                        "velocity_m_per_s": test.velocity_m_per_s[keep],
                        "force_measured_N": test.force_N[keep],
                        "force_model_N": predicted[keep],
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
                        "force_measured_N": test.force_N,
                        "force_model_N": predicted,
                    }
                )
            )
    written = [
        _write_csv(pandas.DataFrame(fit_rows), directory / IDENTIFY_FIT),
        _write_csv(pandas.DataFrame(band_rows), directory / IDENTIFY_BANDS),
    ]
    if curves:
        written.append(_write_csv(pandas.concat(curves, ignore_index=True), directory / IDENTIFY_CURVES))
    if steps:
        written.append(_write_csv(pandas.concat(steps, ignore_index=True), directory / IDENTIFY_STEPS))
    table = model.at_lab_scale().inverse_table
    if table is not None:
        velocities = np.linspace(0.0, max(table.velocity_m_per_s), INVERSE_MAP_VELOCITIES)
        forces = np.linspace(0.0, 1.1 * float(np.max(table.force_N)), INVERSE_MAP_FORCES)
        grid_velocity, grid_force = np.meshgrid(velocities, forces, indexing="ij")
        current = np.asarray(table.current_for(NUMPY, grid_velocity.ravel(), grid_force.ravel()), dtype=float)
        inverse = pandas.DataFrame(
            {"velocity_m_per_s": grid_velocity.ravel(), "force_N": grid_force.ravel(), "current_A": current}
        )
        written.append(_write_csv(inverse, directory / IDENTIFY_INVERSE_MAP))
    return written
