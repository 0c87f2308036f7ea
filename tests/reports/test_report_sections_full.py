"""The compare and tune sections on a complete synthetic results folder, read as a person would."""

from __future__ import annotations

import json

import numpy as np
import pandas as pd
import pytest
from reports_testkit import (
    coloured_pixel_fraction,
    font_report,
    ink_variance,
    write_compare_results,
    write_tune_results,
)

from efclab.errors import InputError
from efclab.reports import MissingResultsError

COMPARE_PLOT_TITLES = (
    "improvement against soft (paper Fig. 17)",
    "moving-window lateral Sperling index (paper Fig. 18b)",
    "spectra of the carbody lateral acceleration (paper Fig. 19)",
    "time histories of the front-floor acceleration (paper Fig. 18a)",
    "speed ramp under the 10 m / 4 mm sinusoid (paper Fig. 12)",
    "sensitivity to an extra control delay (paper Fig. 13)",
)
TUNE_PLOT_TITLES = ("Tuning: grid study surfaces", "Tuning: convergence", "Tuning: where the search looked")


def test_every_section_and_page_is_there(full_report):
    _, _, summary, texts, _ = full_report
    assert summary.included == ("identify", "sweep", "compare", "tune")
    # 2 front pages, 6 identify, 5 sweep (with the beta study),
    # 9 compare (2 index tables, track shift, bars, 5 figure pages),
    # tune: 3 grid surfaces (lm, worn, combined), grid table, best/per-start table, convergence, search map, config.
    assert summary.page_count == len(texts) == 2 + 6 + 5 + 9 + 8
    joined = "\n".join(texts)
    for title in COMPARE_PLOT_TITLES + TUNE_PLOT_TITLES:
        assert title in joined
    assert sum("Tuning: grid study surfaces" in text for text in texts) == 3
    contents = texts[1]
    for title, first_page in (
        ("Damper identification", 3),
        ("Half-vehicle sweep", 9),
        ("Full-vehicle comparison", 14),
        ("Tuning", 23),
    ):
        assert title in contents
        # The page the contents names is the section's first: its footer is the section's, the page before's not.
        assert f"efclab report · {title}" in texts[first_page - 1]
        assert f"efclab report · {title}" not in texts[first_page - 2]
        assert str(first_page) in contents


def test_beta_study_page(full_report):
    texts = full_report[3]
    beta_pages = [text for text in texts if "effect of β on EFC (paper Fig. 6)" in text]
    assert len(beta_pages) == 1
    for beta in (0, 10, 20, 40):
        assert f"β = {beta} s/m" in beta_pages[0]


def test_change_against_soft_reproduces_the_papers_published_percentages(full_report):
    # The synthetic indices are the paper's Table 2 and 3 values; the report computes the change against soft
    # itself, and must print the percentages the paper published next to them.
    texts = full_report[3]
    worn = next(text for text in texts if "(paper Table 2)" in text)
    lm = next(text for text in texts if "(paper Table 3)" in text)
    for cell in (
        "2.61 (−12.0 %)",
        "2.70 (−11.6 %)",
        "4.47 (+22.7 %)",
        "4.68 (+25.9 %)",
        "5.41 (−58.7 %)",
        "6.47 (−56.7 %)",
        "2.06 (+11.6 %)",
        "2.13 (+12.0 %)",
        "4.57 (+20.9 %)",
        "4.44 (−30.2 %)",
    ):
        assert cell in worn, cell
    for cell in (
        "1.84 (+19.7 %)",
        "1.94 (+18.1 %)",
        "4.48 (+43.4 %)",
        "4.89 (+28.6 %)",
        "4.32 (−36.7 %)",
        "4.61 (−17.3 %)",
        "2.18 (+4.8 %)",
        "8.01 (−16.9 %)",
    ):
        assert cell in lm, cell
    assert "The paper's HIL results" in worn and "PDD" in worn


def test_tuning_pages_show_the_saved_best_point_and_starts(full_report):
    directory, _, _, texts, _ = full_report
    result = json.loads((directory / "tune" / "tune.json").read_text())
    best = result["best"]
    page = next(text for text in texts if "Tuning: best point and per-start results" in text)
    assert f"{best['c_sky_Ns_per_m'] / 1e3:.2f}" in page and f"{best['L_tos']:.4f}" in page
    for start in result["starts"]:
        assert f"{start['best']['L_tos']:.4f}" in page
        assert f"{start['best']['L_tos'] + 0.0123:.4f}" in page  # its fresh-seed re-check
    assert "re-checked on fresh seeds 8, 9" in page
    grid = pd.read_csv(directory / "tune" / "grid.csv")
    grid_page = next(text for text in texts if "grid study best points and robustness" in text)
    assert f"{grid['L_tos'].min():.4f}" in page  # the grid's best beside the search's
    assert "2.10 %" in grid_page and "0.90 %" in grid_page
    config_page = next(text for text in texts if "exported controller config" in text)
    assert "parameters.c_sky_Ns_per_m" in config_page and "[8 values]" in config_page


def test_no_figure_page_is_empty_and_fonts_are_embedded(full_report):
    _, output, _, texts, images = full_report
    titles = COMPARE_PLOT_TITLES + TUNE_PLOT_TITLES + ("Fig. 5a", "Fig. 5b", "Fig. 7", "Fig. 6")
    plot_pages = [index for index, text in enumerate(texts) if any(title in text for title in titles)]
    assert len(plot_pages) == 6 + 5 + 4
    for index in plot_pages:
        assert coloured_pixel_fraction(images[index]) > 0.004, f"page {index + 1} ({texts[index][:60]}) looks empty"
    for index, image in enumerate(images):
        assert ink_variance(image) > 50.0, f"page {index + 1} is blank"
    fonts = font_report(output)
    assert fonts and all(font["embedded"] and font["subtype"] != "/Type3" for font in fonts)


def test_compare_with_only_the_indices_gives_the_tables_and_says_what_is_absent(tmp_path):
    from efclab.reports.sections.compare import load_compare

    write_compare_results(tmp_path, optional=False)
    data = load_compare(tmp_path)
    assert [data.content[name] for name in ("moving_sperling", "spectra", "time_histories", "speed_ramp", "delay")] == [
        None
    ] * 5
    assert any("spectra.csv absent" in note for note in data.notes)
    with pytest.raises(MissingResultsError, match=r"compare/indices\.csv: missing"):
        load_compare(tmp_path / "nowhere")


@pytest.mark.parametrize(
    ("column", "value", "message"),
    [
        ("speed_km_per_h", "-80", "row 2, column 'speed_km_per_h'"),
        ("sperling", "nan", "row 2, column 'sperling': empty or NaN"),
        ("strategy", "", "row 2, column 'strategy': empty"),
    ],
)
def test_corrupt_compare_indices_are_named(tmp_path, column, value, message):
    from efclab.reports.sections.compare import load_compare

    write_compare_results(tmp_path, optional=False)
    path = tmp_path / "compare" / "indices.csv"
    frame = pd.read_csv(path, dtype=str, keep_default_na=False)
    frame.loc[0, column] = value
    frame.to_csv(path, index=False)
    with pytest.raises(InputError, match=message):
        load_compare(tmp_path)


def test_corrupt_tuning_results_are_named(tmp_path):
    from efclab.reports.sections.tune import load_tune

    write_tune_results(tmp_path)
    log_path = tmp_path / "tune" / "tune.evaluations.csv"
    log = pd.read_csv(log_path, dtype=str, keep_default_na=False)
    log.loc[2, "L_tos"] = "inf"  # a successful evaluation cannot have an infinite objective
    log.to_csv(log_path, index=False)
    with pytest.raises(InputError, match=r"tune\.evaluations\.csv: row 4, column 'L_tos': inf is not a finite number"):
        load_tune(tmp_path)
    log.iloc[:-1].assign(L_tos=lambda frame: frame["L_tos"].replace("inf", "2.5")).to_csv(log_path, index=False)
    with pytest.raises(InputError, match="35 rows, but .* says 36 evaluations"):
        load_tune(tmp_path)
    (tmp_path / "tune" / "tune.json").write_text("{not json")
    with pytest.raises(InputError, match=r"tune\.json: not valid JSON \(line 1"):
        load_tune(tmp_path)


def test_tune_section_reads_what_the_tune_library_saves(tmp_path):
    # Contract with efclab.tune: its saved search and grid load here, and the numbers are the library's.
    from efclab.reports.sections.tune import load_tune
    from efclab.tune.grid import GridSettings, run_grid
    from efclab.tune.optimise import OptimiserSettings, optimise
    from efclab.tune.synthetic import SyntheticObjective

    objective = SyntheticObjective(profiles=("lm", "worn"), fail_above_c_sky_Ns_per_m=2.8e5)
    result = optimise(objective, OptimiserSettings(method="cma", budget=24, starts=2, seed=5))
    result.save(tmp_path / "tune" / "tune.json")
    grid = run_grid(objective, GridSettings(c_sky_values_Ns_per_m=(4e4, 1e5, 2e5, 2.9e5), alpha_values=(0.0, 0.2)))
    grid.save(tmp_path / "tune" / "grid.csv")
    data = load_tune(tmp_path)
    search = data.content["search"]
    assert search["profiles"] == ["lm", "worn"]
    assert len(search["log"]) == result.evaluations
    assert search["result"]["best"]["L_tos"] == pytest.approx(result.best_summary()["L_tos"], rel=1e-12)
    ok = search["log"][search["log"]["status"] == "ok"]
    assert ok["L_tos"].min() == pytest.approx(result.best_summary()["L_tos"], rel=1e-12)
    grid_log = data.content["grid"]["log"]
    assert len(grid_log) == 8 and (grid_log["status"] != "ok").sum() == 2  # c_sky 2.9e5 fails at both alphas
    assert np.isnan(grid_log.loc[grid_log["status"] != "ok", "L_tos"]).all()
    assert data.content["grid"]["summary"]["best"]["L_tos"] == pytest.approx(float(np.nanmin(grid_log["L_tos"])))
