"""Report section: the half-vehicle frequency sweep (paper Figs. 5-7), from ``sweep/sweep.csv``.

sweep.csv (written by ``efclab sweep``): one row per (strategy, frequency) with the columns
``strategy, frequency_Hz, transmissibility, hc_max_J, lambda_mean`` (lambda_mean empty except for efc).
The optional ``sweep/beta_study.csv`` (``beta, frequency_Hz, transmissibility, lambda_mean``, EFC at
several beta) adds the Fig. 6 pages.
"""

from __future__ import annotations

from pathlib import Path

import numpy as np

from efclab.errors import InputError
from efclab.figures.sweep import (
    BANDS_HZ,
    plot_allocation,
    plot_beta_study,
    plot_kinetic_energy,
    plot_relative_to_soft,
    plot_transmissibility,
)
from efclab.reports.pages import PageCollector, Section, SectionData, register_section
from efclab.reports.results import (
    SWEEP_BETA_STUDY,
    SWEEP_TABLE,
    check_choices,
    check_range,
    check_unique,
    present,
    read_csv,
)
from efclab.reports.style import CONTENT_RECT, STRATEGY_ORDER, sort_strategies, strategy_label
from efclab.reports.tables import Table, draw_table, format_number

SWEEP_COLUMNS = ("strategy", "frequency_Hz", "transmissibility", "hc_max_J", "lambda_mean")
BETA_COLUMNS = ("beta", "frequency_Hz", "transmissibility", "lambda_mean")
# The carbody resonance peak is looked for below this frequency (the carbody modes are below 1.5 Hz), Hz.
PEAK_BELOW_HZ = 2.0


def load_sweep(results_directory: Path) -> SectionData:
    path = results_directory / SWEEP_TABLE
    frame = read_csv(
        path,
        required=SWEEP_COLUMNS,
        numeric=("frequency_Hz", "transmissibility", "hc_max_J"),
        optional_numeric=("lambda_mean",),
        text=("strategy",),
    )
    check_choices(path, frame, "strategy", STRATEGY_ORDER)
    check_range(path, frame, "frequency_Hz", lower=1e-6)
    check_range(path, frame, "transmissibility", lower=0.0)
    check_range(path, frame, "hc_max_J", lower=0.0)
    check_range(path, frame, "lambda_mean", lower=0.0, upper=1.0)
    check_unique(path, frame, ("strategy", "frequency_Hz"))
    efc = frame[frame["strategy"] == "efc"]
    if len(efc) and efc["lambda_mean"].isna().any():
        row = int(np.flatnonzero((frame["strategy"] == "efc") & frame["lambda_mean"].isna())[0]) + 2
        raise InputError(f"{path}: row {row}, column 'lambda_mean': empty for strategy efc")
    files = [path]
    notes = [f"{frame['strategy'].nunique()} strategies, {frame['frequency_Hz'].nunique()} frequencies"]
    beta_path = results_directory / SWEEP_BETA_STUDY
    beta_frame = None
    if present(beta_path):
        beta_frame = read_csv(beta_path, required=BETA_COLUMNS, numeric=BETA_COLUMNS)
        check_range(beta_path, beta_frame, "beta", lower=0.0)
        check_range(beta_path, beta_frame, "frequency_Hz", lower=1e-6)
        check_range(beta_path, beta_frame, "transmissibility", lower=0.0)
        check_range(beta_path, beta_frame, "lambda_mean", lower=0.0, upper=1.0)
        check_unique(beta_path, beta_frame, ("beta", "frequency_Hz"))
        files.append(beta_path)
    else:
        notes.append("beta study absent")
    return SectionData(content={"sweep": frame, "beta": beta_frame}, files=tuple(files), notes=tuple(notes))


def render_sweep(data: SectionData, pages: PageCollector) -> None:
    frame = data.content["sweep"]
    frequencies = np.sort(frame["frequency_Hz"].unique())
    span = f"{frequencies.min():g}–{frequencies.max():g} Hz, {len(frequencies)} frequencies"

    figure = pages.new_page(
        "Half-vehicle sweep: carbody acceleration transmissibility (paper Fig. 5a)",
        f"4 mm sinusoidal track input, {span}; Eq. 22, evaluated over whole cycles at steady state",
    )
    plot_transmissibility(figure.subplots(), frame)

    figure = pages.new_page(
        "Half-vehicle sweep: carbody kinetic energy (paper Fig. 5b)",
        f"Maximum carbody kinetic energy H_c,max (Eq. 23) per excitation frequency, {span}",
    )
    plot_kinetic_energy(figure.subplots(), frame)

    figure = pages.new_page(
        "Half-vehicle sweep: strategies relative to soft (paper Fig. 7)",
        "Transmissibility of each strategy divided by the passive soft suspension's; below 1 is better than soft",
    )
    if "soft" in set(frame["strategy"]):
        axes_ratio, axes_lambda = figure.subplots(2, 1, sharex=True, height_ratios=[2.0, 1.0])
        plot_relative_to_soft(axes_ratio, frame)
        axes_ratio.set_xlabel("")
    else:
        axes_lambda = figure.subplots()
    plot_allocation(axes_lambda, frame)

    beta = data.content["beta"]
    if beta is not None:
        figure = pages.new_page(
            "Half-vehicle sweep: effect of β on EFC (paper Fig. 6)",
            "(a) mean allocation factor λ_mean (Eq. 33) and (b) transmissibility, EFC at each weighting coefficient β",
        )
        plot_beta_study(*figure.subplots(1, 2), beta)

    _band_table_page(frame, pages)


def _band_table_page(frame, pages: PageCollector) -> None:
    strategies = sort_strategies(frame["strategy"])
    soft = frame[frame["strategy"] == "soft"]
    columns = ["Strategy", f"Peak F̂c < {PEAK_BELOW_HZ:g} Hz\n/ (m s⁻²)/m", "at\n/ Hz"]
    for low, high in BANDS_HZ:
        columns.append(f"mean {low:g}–{high:g} Hz\n/ (m s⁻²)/m")
    rows, means = [], {}
    for strategy in strategies:
        rows_of = frame[frame["strategy"] == strategy]
        low_rows = rows_of[rows_of["frequency_Hz"] < PEAK_BELOW_HZ]
        if len(low_rows):
            peak_index = low_rows["transmissibility"].to_numpy().argmax()
            peak = format_number(low_rows["transmissibility"].iloc[peak_index])
            peak_frequency = f"{low_rows['frequency_Hz'].iloc[peak_index]:g}"
        else:
            peak, peak_frequency = "–", "–"
        row = [strategy_label(strategy), peak, peak_frequency]
        for band_index, (low, high) in enumerate(BANDS_HZ):
            mean = _band_mean(rows_of, low, high)
            means[(strategy, band_index)] = mean
            cell = format_number(mean)
            soft_mean = _band_mean(soft, low, high) if len(soft) else np.nan
            if strategy != "soft" and np.isfinite(mean) and np.isfinite(soft_mean) and soft_mean > 0:
                cell += f" ({100.0 * (mean / soft_mean - 1.0):+.0f} %)".replace("-", "−")
            row.append(cell)
        rows.append(row)
    bold = set()
    for band_index in range(len(BANDS_HZ)):
        candidates = {s: means[(s, band_index)] for s in strategies if np.isfinite(means[(s, band_index)])}
        if candidates:
            best = min(candidates, key=candidates.get)
            bold.add((strategies.index(best), 3 + band_index))
    figure = pages.new_page(
        "Half-vehicle sweep: transmissibility by frequency band",
        "Mean transmissibility over the sweep points of each band (change against soft); bold: lowest in the band",
        constrained=False,
    )
    draw_table(
        figure.add_axes(CONTENT_RECT),
        Table(
            columns=columns,
            rows=rows,
            bold=frozenset(bold),
            column_weights=[0.9, 1.1, 0.6, 1.3, 1.3, 1.3, 1.3],
            note="Bands as discussed in the paper (§3.3, §4.4): carbody modes below 0.7 Hz, "
            "forced vibration through the suspension above about 2 Hz.",
        ),
        font_size=10,
        row_height=0.075,
    )


def _band_mean(rows, low: float, high: float) -> float:
    inside = rows[(rows["frequency_Hz"] >= low - 1e-9) & (rows["frequency_Hz"] <= high + 1e-9)]
    return float(inside["transmissibility"].mean()) if len(inside) else float("nan")


SECTION = register_section(
    Section(
        name="sweep",
        title="Half-vehicle sweep",
        description="transmissibility, carbody kinetic energy and EFC's allocation factor versus frequency",
        load=load_sweep,
        render=render_sweep,
        order=20,
    )
)
