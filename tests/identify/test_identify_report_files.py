"""IdentificationResult.write_report_files: the identify/ files ``efclab report identify`` reads (docs/results.md),
written from an identification result and read back by the report's own loader."""

from __future__ import annotations

import dataclasses
import math

import numpy as np
import pytest

from efclab.identify.hysteresis_fit import HysteresisFitResult, HysteresisFitSettings
from efclab.identify.pipeline import IdentificationResult, IdentificationSettings
from efclab.identify.synthetic import StepTestDesign, sine_tests, step_tests
from efclab.identify.validate import model_measurement, validate_test
from efclab.models.damper.mr_damper import default_damper_file, load_damper_file
from efclab.reports.sections.identify import load_identify


def _with_series(test, amplitude_m: float, frequency_Hz: float):
    """The test with the metadata a converted rig file carries (the report groups tests by them)."""
    metadata = {**test.metadata, "amplitude_m": f"{amplitude_m:g}", "frequency_Hz": f"{frequency_Hz:g}"}
    return dataclasses.replace(test, metadata=metadata)


@pytest.fixture(scope="module")
def written(tmp_path_factory):
    damper = load_damper_file(default_damper_file())
    rng = np.random.default_rng(3)
    fit_tests = [
        _with_series(t, 0.01, 1.0) for t, _ in sine_tests(damper.law, 0.01, 1.0, (0.0, 1.0), 1.5, 1000.0, 0.01, rng)
    ]
    validation_tests = [
        _with_series(t, 0.005, 3.0) for t, _ in sine_tests(damper.law, 0.005, 3.0, (0.5,), 4.0, 1000.0, 0.01, rng)
    ]
    steps = [t for t, _ in step_tests(damper.law, damper.lag, StepTestDesign(), rng)]
    all_tests = [*fit_tests, *validation_tests, *steps]
    figures = tuple(validate_test(damper, t, used_in_fit=t in fit_tests) for t in all_tests)
    # write_report_files reads only the model, the tests and the validation figures: a bare fit record will do
    hysteresis = HysteresisFitResult(
        law=damper.law,
        settings=HysteresisFitSettings(),
        theta=np.zeros(0),
        parameter_names=(),
        starts=(),
        tests=(),
        physical_parameters=(),
        seconds=0.0,
    )
    result = IdentificationResult(
        model=damper,
        hysteresis=hysteresis,
        lag=None,
        validation=figures,
        physics={},
        settings=IdentificationSettings(),
        fit_tests=tuple(fit_tests),
        validation_tests=tuple(validation_tests),
        step_tests=tuple(steps),
        input_files=(),
    )
    results_directory = tmp_path_factory.mktemp("results")
    paths = result.write_report_files(results_directory / "identify")
    return result, paths, load_identify(results_directory)


def test_it_writes_the_four_files_the_report_reads(written):
    _, paths, section = written
    assert sorted(p.name for p in paths) == ["curves.csv", "fit.csv", "inverse_map.csv", "steps.csv"]
    assert sorted(p.name for p in section.files) == sorted(p.name for p in paths)


def test_fit_csv_holds_the_sine_tests_with_the_identification_figures(written):
    result, _, section = written
    fit = section.content["fit"].set_index("test")
    sine_figures = [f for f in result.validation if not math.isnan(f.current_A)]
    assert sorted(fit.index) == sorted(f.name for f in sine_figures)  # step tests are not sine fits
    for figure in sine_figures:
        row = fit.loc[figure.name]
        assert row["fit_percent"] == pytest.approx(figure.fit_percent, abs=1e-9)
        assert row["rmse_N"] == pytest.approx(figure.rmse_N, rel=1e-9)
        assert row["used_in_fit"] == int(figure.used_in_fit)
        assert row["current_A"] == pytest.approx(figure.current_A)
    assert fit["used_in_fit"].sum() == len(result.fit_tests)
    assert set(fit["series"]) == {"10 mm 1 Hz", "5 mm 3 Hz"}


def test_curves_and_steps_hold_the_measured_and_the_model_force(written):
    result, _, section = written
    curves, steps = section.content["curves"], section.content["steps"]
    for test in [*result.fit_tests, *result.validation_tests]:
        rows = curves[curves["test"] == test.name]
        np.testing.assert_allclose(rows["force_measured_N"], test.force_N, rtol=1e-8, atol=1e-6)
        _, predicted = model_measurement(result.model, test)
        np.testing.assert_allclose(rows["force_model_N"], predicted, rtol=1e-6, atol=1e-3)
        # the model is good on data simulated from itself (1 % noise): the columns are not swapped or shifted
        spread = np.std(test.force_N)
        assert np.sqrt(np.mean((rows["force_model_N"] - rows["force_measured_N"]) ** 2)) < 0.05 * spread
    assert sorted(set(steps["test"])) == sorted(t.name for t in result.step_tests)
    step = result.step_tests[0]
    rows = steps[steps["test"] == step.name]
    np.testing.assert_allclose(rows["current_command_A"], step.current_A)
    np.testing.assert_allclose(rows["force_measured_N"], step.force_N, rtol=1e-8, atol=1e-6)


def test_inverse_map_holds_the_tables_nodes(written):
    result, _, section = written
    inverse = section.content["inverse"]
    table = result.model.inverse_table
    assert len(inverse) == len(table.current_A) * len(table.velocity_m_per_s)
    for j, current in enumerate(table.current_A):
        rows = inverse[np.isclose(inverse["current_A"], current)].sort_values("velocity_m_per_s")
        np.testing.assert_allclose(rows["velocity_m_per_s"], table.velocity_m_per_s)
        np.testing.assert_allclose(rows["force_N"], table.force_N[j], rtol=1e-8)
