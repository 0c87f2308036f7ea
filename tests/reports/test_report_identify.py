"""The identification section: pages, the fit table's values, refusals of broken saved results."""

from __future__ import annotations

import pandas as pd
import pytest
from reports_testkit import coloured_pixel_fraction, write_identify_results

from efclab.errors import InputError
from efclab.reports import MissingResultsError
from efclab.reports.sections.identify import load_identify

IDENTIFY_TITLES = (
    "Damper identification: fit per test",
    "force–displacement loops",
    "force–velocity loops",
    "Damper identification: residuals",
    "current-step response",
    "inverse model (Eqs. 36-38",
)


@pytest.fixture(scope="module")
def identify_report(full_report):
    """The identification pages of the session's full report."""
    directory, _, summary, texts, images = full_report
    first = next(index for index, text in enumerate(texts) if "Damper identification: fit per test" in text)
    return directory, summary, texts[first : first + len(IDENTIFY_TITLES)], images[first : first + len(IDENTIFY_TITLES)]


def test_identify_pages_are_there_and_not_empty(identify_report):
    _, summary, texts, images = identify_report
    assert "identify" in summary.included
    for text, title in zip(texts, IDENTIFY_TITLES, strict=True):
        assert title in text
    for index in range(1, len(images)):  # every page after the fit table is a figure
        assert coloured_pixel_fraction(images[index]) > 0.004, f"identification page {index + 1} looks empty"
    assert "10 mm 1 Hz" in texts[1] and "5 mm 3 Hz" in texts[1]  # one panel per series


def test_fit_table_shows_the_saved_figures_and_the_parameters(identify_report):
    directory, _, texts, _ = identify_report
    fit = pd.read_csv(directory / "identify" / "fit.csv")
    table = texts[0]
    for _, row in fit.iterrows():
        assert row["test"] in table
        assert f"{row['fit_percent']:.1f}" in table and f"{row['rmse_N']:.0f}" in table
    in_sample = fit[fit["used_in_fit"] == 1]["fit_percent"].min()
    validation = fit[fit["used_in_fit"] == 0]["fit_percent"].min()
    assert f"in-sample min {in_sample:.1f}, validation min {validation:.1f}" in table
    assert table.count("validation") >= 1 + (fit["used_in_fit"] == 0).sum()
    assert "c0_Ns_per_m" in table and "[2000, 4000]" in table and "N s/m" in table


def test_optional_identify_files_may_be_absent(tmp_path):
    write_identify_results(tmp_path, steps=False, inverse=False)
    data = load_identify(tmp_path)
    assert data.content["steps"] is None and data.content["inverse"] is None
    assert "steps.csv absent" in data.notes and "inverse_map.csv absent" in data.notes
    (tmp_path / "identify" / "curves.csv").unlink()
    with pytest.raises(MissingResultsError, match=r"identify/curves\.csv: missing"):
        load_identify(tmp_path)


@pytest.mark.parametrize(
    ("file", "change", "message"),
    [
        ("fit.csv", lambda frame: frame.assign(current_A=frame["current_A"].where(frame.index != 2, 1.5)), "row 4"),
        ("fit.csv", lambda frame: frame.drop(columns="rmse_N"), "column 'rmse_N' missing"),
        ("fit.csv", lambda frame: frame.iloc[1:], "test '10mm1Hz0A' has no row in fit.csv"),
        ("curves.csv", lambda frame: frame.assign(force_model_N="x"), "row 2, column 'force_model_N': 'x'"),
        ("inverse_map.csv", lambda frame: pd.concat([frame, frame.iloc[[0]]]), "duplicate row for velocity"),
    ],
)
def test_broken_identify_results_are_named(tmp_path, file, change, message):
    write_identify_results(tmp_path)
    path = tmp_path / "identify" / file
    change(pd.read_csv(path)).to_csv(path, index=False)
    with pytest.raises(InputError, match=message):
        load_identify(tmp_path)


def test_the_parameter_table_gives_each_standard_error_or_why_there_is_none():
    from efclab.reports.sections.identify import _parameters

    damper = {
        "parameters": {
            "exponent_n": {"value": 1.0, "unit": "1", "standard_error": None, "note": "at a bound of the fit: no s.e."},
            "k1_N_per_m": {"value": 244.47, "unit": "N/m", "standard_error": 35.87, "note": ""},
            "kf_per_m": {"value": 6.87, "unit": "1/m", "standard_error": None, "note": "acts on no simulated force"},
        }
    }
    rows = {row[0]: row[1:] for row in _parameters(damper)}
    assert rows["exponent_n"][1:] == ("on a bound", "1")
    assert rows["k1_N_per_m"] == ("244.5", "± 35.87", "N/m")
    assert rows["kf_per_m"][1] == "no effect"
