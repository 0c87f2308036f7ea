"""The report as a person reads it: pages, titles, text, fonts, non-empty figures, and refusals of bad folders."""

from __future__ import annotations

import numpy as np
import pandas as pd
import pytest
from reports_testkit import (
    coloured_pixel_fraction,
    font_report,
    ink_variance,
    page_images,
    page_texts,
    sweep_frame,
)

from efclab.cli import main
from efclab.errors import InputError
from efclab.reports import MissingResultsError, available_sections, build_report

SWEEP_TITLES = (
    "carbody acceleration transmissibility (paper Fig. 5a)",
    "carbody kinetic energy (paper Fig. 5b)",
    "strategies relative to soft (paper Fig. 7)",
    "transmissibility by frequency band",
)


@pytest.fixture(scope="module")
def blank_plot_page(tmp_path_factory):
    """A page laid out like a plot page, with labelled axes but no data: what an empty figure looks like."""
    import matplotlib

    from efclab.reports.document import _write_pdf
    from efclab.reports.pages import PageCollector
    from efclab.reports.style import REPORT_STYLE

    path = tmp_path_factory.mktemp("blank") / "blank.pdf"
    with matplotlib.rc_context(REPORT_STYLE):
        collector = PageCollector("Blank")
        axes = collector.new_page("An empty figure", "no data").subplots()
        axes.set_xscale("log")
        axes.set_xlim(0.1, 10.0)
        axes.set_yscale("log")
        axes.set_ylim(0.1, 100.0)
        axes.set_xlabel("excitation frequency / Hz")
        axes.set_ylabel("transmissibility / (m s$^{-2}$)/m")
        _write_pdf(collector.pages, path)
    return page_images(path)[0]


def test_sweep_report_pages_titles_and_front_matter(sweep_report):
    sweep_results, output, summary = sweep_report
    texts = page_texts(output)
    assert summary.page_count == len(texts) == 2 + len(SWEEP_TITLES)
    assert "efclab report" in texts[0] and "Contents" in texts[1]
    for text, title in zip(texts[2:], SWEEP_TITLES, strict=True):
        assert title in text
        assert "excitation frequency / Hz" in text or "Hz" in text
    # The title page carries the manifest: command, seed and the input file's hash.
    manifest = pd.read_json(sweep_results / "manifest.json", typ="series")
    assert "efclab run --quick" in texts[0]
    assert manifest["inputs"][0]["sha256"] in texts[0]
    assert manifest["versions"]["numpy"] in texts[0]
    # The contents page names the section, its first page and the hash of the file it was drawn from.
    from efclab.fileio import sha256_of_file

    assert "Half-vehicle sweep" in texts[1] and "3" in texts[1]
    assert sha256_of_file(sweep_results / "sweep" / "sweep.csv") in texts[1]
    for index, text in enumerate(texts, start=1):
        assert f"page {index} of {len(texts)}" in text


def test_every_font_is_embedded_truetype(sweep_report):
    output = sweep_report[1]
    fonts = font_report(output)
    assert fonts, "the PDF has no fonts at all"
    assert not [font for font in fonts if font["subtype"] == "/Type3"], "Type 3 (bitmap) fonts in the PDF"
    assert all(font["embedded"] for font in fonts), [font["name"] for font in fonts if not font["embedded"]]


def test_no_plot_page_is_empty(sweep_report, blank_plot_page):
    output = sweep_report[1]
    images = page_images(output)
    blank_colour, blank_variance = coloured_pixel_fraction(blank_plot_page), ink_variance(blank_plot_page)
    # The check itself can tell an empty figure: a blank axes page has (almost) no coloured pixels.
    assert blank_colour < 1e-3
    for number, image in enumerate(images[2:5], start=3):  # the three plot pages
        assert coloured_pixel_fraction(image) > 20 * max(blank_colour, 1e-4), f"page {number} looks empty"
        assert ink_variance(image) > 1.5 * blank_variance, f"page {number} looks empty"
    # Every page, the text-only ones too, has more on it than a blank sheet.
    for number, image in enumerate(images, start=1):
        assert ink_variance(image) > 50.0, f"page {number} is blank"


def test_band_table_shows_the_values_of_the_saved_results(tmp_path):
    # Constant transmissibility per strategy: every band mean must be that constant, its change against soft
    # the ratio of the constants.
    import matplotlib

    from efclab.reports.document import _write_pdf
    from efclab.reports.pages import PageCollector
    from efclab.reports.sections.sweep import _band_table_page
    from efclab.reports.style import REPORT_STYLE

    frequencies = np.round(np.arange(0.1, 10.01, 0.1), 2)
    rows = []
    for strategy, value in (("soft", 40.0), ("sh", 30.0), ("efc", 25.0)):
        for frequency in frequencies:
            rows.append([strategy, frequency, value, 1.0, 0.5 if strategy == "efc" else np.nan])
    frame = pd.DataFrame(rows, columns=["strategy", "frequency_Hz", "transmissibility", "hc_max_J", "lambda_mean"])
    output = tmp_path / "table.pdf"
    with matplotlib.rc_context(REPORT_STYLE):
        collector = PageCollector("Half-vehicle sweep")
        _band_table_page(frame, collector)
        _write_pdf(collector.pages, output)
    (table_text,) = page_texts(output)
    assert table_text.count("40.0") == 5  # peak and four bands of soft
    assert table_text.count("30.0 (−25 %)") == 4 and table_text.count("25.0 (−38 %)") == 4


def test_all_lists_absent_sections_on_the_contents_page(sweep_report):
    _, output, summary = sweep_report
    assert summary.included == ("sweep",)
    contents = page_texts(output)[1]
    for name in summary.absent:
        assert "absent" in contents
        assert name in summary.absent
    assert set(summary.absent) | set(summary.included) == set(available_sections())


def test_named_section_without_data_is_an_error_and_writes_nothing(tmp_path, capsys):
    empty = tmp_path / "empty"
    empty.mkdir()
    output = tmp_path / "report.pdf"
    with pytest.raises(MissingResultsError, match=r"sweep/sweep\.csv: missing"):
        build_report(empty, output, ["sweep"])
    assert main(["report", "sweep", "--from", str(empty), "--out", str(output)]) == 2
    message = capsys.readouterr().err.strip()
    assert message.count("\n") == 0 and "sweep/sweep.csv: missing" in message
    assert not output.exists()
    assert main(["report", "all", "--from", str(empty), "--out", str(output)]) == 2
    assert "no results to report" in capsys.readouterr().err
    assert not output.exists() and list(tmp_path.iterdir()) == [empty]


@pytest.mark.parametrize(
    ("corruption", "message"),
    [
        (lambda frame: frame.drop(columns="transmissibility"), "column 'transmissibility' missing"),
        (lambda frame: frame.assign(hc_max_J=frame["hc_max_J"].where(frame.index != 4, "abc")), "row 6, column"),
        (lambda frame: frame.assign(frequency_Hz=frame["frequency_Hz"].where(frame.index != 0, -1.0)), "row 2"),
        (lambda frame: frame.iloc[0:0], "no data rows"),
        (lambda frame: pd.concat([frame, frame.iloc[[3]]]), "duplicate row for strategy=soft"),
        (
            lambda frame: frame.assign(lambda_mean=np.where(frame["strategy"] == "efc", "", frame["lambda_mean"])),
            "column 'lambda_mean': empty for strategy efc",
        ),
    ],
)
def test_corrupt_sweep_is_named(sweep_results, corruption, message):
    from efclab.reports.sections.sweep import load_sweep

    corruption(sweep_frame()).to_csv(sweep_results / "sweep" / "sweep.csv", index=False)
    with pytest.raises(InputError, match=message) as caught:
        load_sweep(sweep_results)
    assert not isinstance(caught.value, MissingResultsError)
    assert str(sweep_results / "sweep" / "sweep.csv") in str(caught.value)


def test_corrupt_results_under_all_are_an_error_and_the_old_report_survives(sweep_report, tmp_path):
    directory, output, _ = sweep_report
    before = output.read_bytes()
    damaged = tmp_path / "damaged"
    (damaged / "sweep").mkdir(parents=True)
    sweep_frame().drop(columns="hc_max_J").to_csv(damaged / "sweep" / "sweep.csv", index=False)
    assert main(["report", "all", "--from", str(damaged), "--out", str(output)]) == 2
    assert output.read_bytes() == before


def test_a_failure_while_drawing_leaves_no_half_written_pdf(sweep_results, tmp_path, monkeypatch):
    import efclab.reports.sections.sweep as sweep_section

    def fail_midway(frame, pages):
        pages.new_page("a page that gets drawn").subplots().plot([1, 2], [3, 4])
        raise RuntimeError("disk full")

    monkeypatch.setattr(sweep_section, "_band_table_page", fail_midway)
    output = tmp_path / "out" / "report.pdf"
    with pytest.raises(RuntimeError, match="disk full"):
        build_report(sweep_results, output, ["sweep"])
    assert not output.exists()
    assert not output.parent.exists() or list(output.parent.iterdir()) == []


def test_cli_report_defaults_to_all_and_the_results_folder(sweep_results, capsys, monkeypatch):
    import efclab.reports.document as document

    written = []
    monkeypatch.setattr(document, "_write_pdf", lambda pages, output: written.append((len(pages), output)))
    assert main(["report", "--from", str(sweep_results)]) == 0
    assert written == [(6, sweep_results / "report.pdf")]
    assert "6 pages (sweep" in capsys.readouterr().out
