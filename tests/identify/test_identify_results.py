"""One writer of the identify results: the files the report reads (efclab.identify.results) hold the figures
``efclab validate --json`` prints for the same damper and test files, per test and per velocity band."""

from __future__ import annotations

import json
import math

import numpy as np
import pytest

from efclab.cli import main
from efclab.identify.measurements import read_test_csv, write_test_csv
from efclab.identify.results import save_identification_results
from efclab.identify.scoring import model_measurement
from efclab.identify.synthetic_tests import StepTestDesign, sine_tests, step_tests
from efclab.models.damper.mr_damper import default_damper_file, load_damper_file
from efclab.reports.sections.identify import load_identify


@pytest.fixture(scope="module")
def written(tmp_path_factory):
    folder = tmp_path_factory.mktemp("tests")
    damper = load_damper_file(default_damper_file())
    rng = np.random.default_rng(3)
    paths = []
    for amplitude, frequency, currents, cycles in ((0.01, 1.0, (0.0, 1.0), 2.0), (0.005, 3.0, (0.5,), 4.0)):
        for test, _ in sine_tests(damper.law, amplitude, frequency, currents, cycles, 1000.0, 0.01, rng):
            metadata = {"amplitude_m": f"{amplitude:g}", "frequency_Hz": f"{frequency:g}"}
            paths.append(write_test_csv(test, folder / f"{test.name}.csv", metadata))
    for test, _ in step_tests(damper.law, damper.lag, StepTestDesign(), rng):
        paths.append(write_test_csv(test, folder / f"{test.name}.csv"))
    tests = [read_test_csv(path) for path in paths]
    results = tmp_path_factory.mktemp("results")
    files = save_identification_results(results, damper, tests, fitted=[tests[0].name, tests[1].name])
    return damper, tests, paths, files, load_identify(results)


def test_it_writes_the_files_the_report_reads(written):
    _, _, _, files, section = written
    names = sorted(p.name for p in files)
    assert names == ["bands.csv", "curves.csv", "fit.csv", "inverse_map.csv", "steps.csv"]
    assert sorted(p.name for p in section.files) == names


def test_the_report_holds_the_figures_validate_prints(written, capsys):
    damper, tests, paths, _, section = written
    assert main(["validate", str(default_damper_file()), *map(str, paths), "--json"]) == 0
    printed = json.loads(capsys.readouterr().out)["tests"]
    fit = section.content["fit"].set_index("test")
    bands = section.content["bands"]
    assert len(printed) == len(tests) == len(fit)
    for row, test in zip(printed, tests, strict=True):
        saved = fit.loc[test.name]
        assert row["file"] == str(paths[tests.index(test)])
        assert saved["fit_percent"] == pytest.approx(row["fit_percent"], abs=1e-7)
        assert saved["rmse_N"] == pytest.approx(row["rmse_N"], rel=1e-8)
        assert (row["current_A"] is None) == (not test.constant_current)
        saved_bands = bands[bands["test"] == test.name].sort_values("velocity_low_m_per_s")
        assert [b["velocity_m_per_s"][0] for b in row["bands"]] == list(saved_bands["velocity_low_m_per_s"])
        for band, (_, saved_band) in zip(row["bands"], saved_bands.iterrows(), strict=True):
            assert band["samples"] == saved_band["samples"]
            if band["fit_percent"] is None:
                assert math.isnan(saved_band["fit_percent"])
            else:
                assert saved_band["fit_percent"] == pytest.approx(band["fit_percent"], abs=1e-7)
    assert fit["used_in_fit"].sum() == 2 and set(fit["series"]) == {"10 mm 1 Hz", "5 mm 3 Hz", "step tests"}


def test_the_bands_partition_the_scored_samples(written, capsys):
    """Band sample counts add up to the scored samples; the whole-test figure lies within the bands' RMSE range."""
    damper, tests, paths, _, _ = written
    assert main(["validate", str(default_damper_file()), str(paths[0]), "--json"]) == 0
    row = json.loads(capsys.readouterr().out)["tests"][0]
    test = tests[0]
    scored = test.sample_count - int(round(row["warm_up_s"] / test.sample_time_s))
    assert sum(b["samples"] for b in row["bands"]) == scored
    assert [b["velocity_m_per_s"] for b in row["bands"]] == [[0.0, 0.02], [0.02, 0.1], [0.1, None]]
    assert row["warm_up_s"] == pytest.approx(1.0, abs=2e-3)  # one period of the 1 Hz sine
    errors = [b["rmse_N"] for b in row["bands"] if b["rmse_N"] is not None]
    assert min(errors) <= row["rmse_N"] <= max(errors)


def test_curves_hold_the_measured_and_the_model_force(written):
    damper, tests, _, _, section = written
    curves = section.content["curves"]
    for test in (t for t in tests if t.constant_current):
        rows = curves[curves["test"] == test.name]
        _, predicted = model_measurement(damper, test)
        keep = np.isin(test.time_s, rows["time_s"].to_numpy())
        assert keep.sum() == len(rows) > 0
        np.testing.assert_allclose(rows["force_measured_N"], test.force_N[keep], rtol=1e-8, atol=1e-6)
        np.testing.assert_allclose(rows["force_model_N"], predicted[keep], rtol=1e-6, atol=1e-3)
