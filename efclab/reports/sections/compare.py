"""Report section: full-vehicle comparison of the strategies (paper §5.3, §6; Tables 2-4, Figs. 12, 13, 17-19).

Files (docs/results.md), one row per value, long format, speeds in km/h:

- ``compare/indices.csv`` (required): ``profile, speed_km_per_h, strategy, sperling, jerk_rms_m_per_s3,
  deflection_rms_mm, track_shift_force_max_kN`` -- the keys of ``efclab evaluate --json``;
- ``compare/moving_sperling.csv``: ``profile, speed_km_per_h, strategy, time_s, sperling`` (4 s window, Fig. 18b);
- ``compare/spectra.csv``: ``profile, speed_km_per_h, strategy, frequency_Hz, amplitude_m_per_s2`` (Fig. 19);
- ``compare/time_histories.csv``: ``profile, speed_km_per_h, strategy, time_s, acceleration_m_per_s2`` (Fig. 18a);
- ``compare/speed_ramp.csv``: ``strategy, speed_km_per_h, acceleration_rms_m_per_s2`` and optionally
  ``yaw_envelope_rad_per_s2, roll_envelope_rad_per_s2, pitch_envelope_rad_per_s2`` (Fig. 12);
- ``compare/delay.csv``: ``strategy, speed_range_km_per_h, delay_ms, acceleration_rms_m_per_s2`` (Fig. 13).
"""

from __future__ import annotations

from pathlib import Path

import numpy as np

from efclab.figures.compare import (
    INDICES,
    condition_title,
    index_value,
    ordered_conditions,
    plot_changes_against_soft,
    plot_delay,
    plot_moving_sperling,
    plot_spectra,
    plot_speed_ramp,
    plot_time_histories,
)
from efclab.metrics.indices import change_against_reference_percent
from efclab.reports.pages import PageCollector, Section, SectionData, register_section
from efclab.reports.results import (
    COMPARE_DELAY,
    COMPARE_INDICES,
    COMPARE_MOVING_SPERLING,
    COMPARE_SPECTRA,
    COMPARE_SPEED_RAMP,
    COMPARE_TIME_HISTORIES,
    check_choices,
    check_range,
    check_unique,
    present,
    read_csv,
)
from efclab.reports.sections.compare_statistics import check_strategy_column, load_statistics, render_statistics
from efclab.reports.style import (
    CONTENT_RECT,
    profile_label,
    sort_strategies,
    strategy_label,
)
from efclab.reports.tables import Table, draw_table

CONDITION = ("profile", "speed_km_per_h")
SHORT_LABELS = {
    "sperling": "Sperling / –",
    "deflection_rms_mm": "displacement / mm",
    "jerk_rms_m_per_s3": "jerk / m s⁻³",
}
TRACK_SHIFT = "track_shift_force_max_kN"
# The paper's HIL results (Tables 2-4), for comparison beside ours: {profile: {strategy: (W80, W100, D80, D100,
# J80, J100)}} and the maximum track shift force in kN at 80 and 100 km/h.
PAPER_TABLES = {
    "worn": {
        "soft": (2.33, 2.42, 5.78, 6.32, 3.41, 4.13),
        "hard": (2.61, 2.70, 4.47, 4.68, 5.41, 6.47),
        "sh": (2.24, 2.32, 4.31, 4.27, 4.65, 5.21),
        "add": (2.11, 2.20, 6.74, 6.97, 5.91, 6.50),
        "shadd": (2.12, 2.16, 4.61, 4.58, 5.52, 6.01),
        "efc": (2.06, 2.13, 4.57, 4.59, 4.44, 4.91),
    },
    "lm": {
        "soft": (2.29, 2.37, 7.92, 6.85, 3.16, 3.93),
        "hard": (2.07, 2.30, 5.22, 5.31, 4.27, 4.62),
        "sh": (1.89, 2.04, 4.19, 4.47, 4.62, 4.73),
        "add": (2.18, 2.27, 7.59, 8.01, 6.04, 6.55),
        "shadd": (1.88, 2.01, 4.58, 5.01, 4.91, 5.27),
        "efc": (1.84, 1.94, 4.48, 4.89, 4.32, 4.61),
    },
}
PAPER_TRACK_SHIFT_kN = {
    80.0: {"soft": 13.21, "hard": 13.08, "sh": 14.44, "add": 13.67, "shadd": 14.21, "efc": 14.38},
    100.0: {"soft": 18.36, "hard": 17.15, "sh": 19.03, "add": 19.71, "shadd": 19.38, "efc": 19.59},
}


def _condition_csv(path: Path, value_columns: tuple[str, ...], key: str | None):
    frame = read_csv(
        path,
        required=(*CONDITION, "strategy", *value_columns),
        numeric=("speed_km_per_h", *value_columns),
        text=("profile", "strategy"),
    )
    check_strategy_column(path, frame)  # the seven, or tuned EFC columns efc:<label>
    check_choices(path, frame, "profile", ("lm", "worn"))
    check_range(path, frame, "speed_km_per_h", lower=1e-6)
    check_unique(path, frame, (*CONDITION, "strategy") + ((key,) if key else ()))
    return frame


def load_compare(results_directory: Path) -> SectionData:
    path = results_directory / COMPARE_INDICES
    indices = _condition_csv(path, tuple(name for name, _ in INDICES) + (TRACK_SHIFT,), None)
    for name, _ in INDICES:
        check_range(path, indices, name, lower=0.0)
    check_range(path, indices, TRACK_SHIFT, lower=0.0)
    content = {"indices": indices}
    files, notes = (
        [path],
        [f"{len(indices.groupby(list(CONDITION)))} conditions, {indices['strategy'].nunique()} strategies"],
    )
    optional = {
        "moving_sperling": (COMPARE_MOVING_SPERLING, ("time_s", "sperling"), "time_s"),
        "spectra": (COMPARE_SPECTRA, ("frequency_Hz", "amplitude_m_per_s2"), "frequency_Hz"),
        "time_histories": (COMPARE_TIME_HISTORIES, ("time_s", "acceleration_m_per_s2"), "time_s"),
    }
    for name, (relative, columns, key) in optional.items():
        optional_path = results_directory / relative
        if present(optional_path):
            content[name] = _condition_csv(optional_path, columns, key)
            files.append(optional_path)
        else:
            content[name] = None
            notes.append(f"{Path(relative).name} absent")
    ramp_path = results_directory / COMPARE_SPEED_RAMP
    content["speed_ramp"] = None
    if present(ramp_path):
        envelopes = ("yaw_envelope_rad_per_s2", "roll_envelope_rad_per_s2", "pitch_envelope_rad_per_s2")
        ramp = read_csv(
            ramp_path,
            required=("strategy", "speed_km_per_h", "acceleration_rms_m_per_s2"),
            numeric=("speed_km_per_h", "acceleration_rms_m_per_s2"),
            optional_numeric=envelopes,
            text=("strategy",),
        )
        check_unique(ramp_path, ramp, ("strategy", "speed_km_per_h"))
        content["speed_ramp"] = ramp
        files.append(ramp_path)
    else:
        notes.append("speed_ramp.csv absent")
    delay_path = results_directory / COMPARE_DELAY
    content["delay"] = None
    if present(delay_path):
        delay = read_csv(
            delay_path,
            required=("strategy", "speed_range_km_per_h", "delay_ms", "acceleration_rms_m_per_s2"),
            numeric=("delay_ms", "acceleration_rms_m_per_s2"),
            text=("strategy", "speed_range_km_per_h"),
        )
        check_range(delay_path, delay, "delay_ms", lower=0.0)
        check_unique(delay_path, delay, ("strategy", "speed_range_km_per_h", "delay_ms"))
        content["delay"] = delay
        files.append(delay_path)
    else:
        notes.append("delay.csv absent")
    content["statistics"] = load_statistics(results_directory)
    if content["statistics"] is not None:
        files += content["statistics"]["files"]
    else:
        notes.append("paired_differences.csv absent (no --table-seeds)")
    return SectionData(content=content, files=tuple(files), notes=tuple(notes))


def render_compare(data: SectionData, pages: PageCollector) -> None:
    content = data.content
    indices = content["indices"]
    for profile in dict.fromkeys(profile for profile, _ in ordered_conditions(indices)):
        _index_table_page(indices, profile, pages)
    _track_shift_page(indices, pages)
    _comparison_bars_page(indices, pages)
    for key, draw, title, subtitle in (
        (
            "moving_sperling",
            plot_moving_sperling,
            "Full vehicle: moving-window lateral Sperling index (paper Fig. 18b)",
            "Front-floor lateral Sperling index over a 4 s moving window",
        ),
        (
            "spectra",
            plot_spectra,
            "Full vehicle: spectra of the carbody lateral acceleration (paper Fig. 19)",
            "Single-sided amplitude spectrum of the front-floor lateral acceleration",
        ),
        (
            "time_histories",
            plot_time_histories,
            "Full vehicle: time histories of the front-floor acceleration (paper Fig. 18a)",
            "Front-floor carbody lateral acceleration",
        ),
    ):
        if content[key] is not None:
            draw(pages.new_page(title, subtitle), content[key])
    if content["speed_ramp"] is not None:
        _speed_ramp_page(content["speed_ramp"], pages)
    if content["delay"] is not None:
        _delay_page(content["delay"], pages)
    if content.get("statistics") is not None:
        render_statistics(content["statistics"], pages)


def _change(value: float, soft: float) -> str:
    change = change_against_reference_percent(value, soft)
    return "" if not np.isfinite(change) else f" ({change:+.1f} %)".replace("-", "−")


def _index_table_page(indices, profile: str, pages: PageCollector) -> None:
    conditions = [condition for condition in ordered_conditions(indices) if condition[0] == profile]
    strategies = sort_strategies(indices["strategy"])
    columns = ["Strategy"]
    for name, _ in INDICES:
        for condition in conditions:
            columns.append(f"{SHORT_LABELS[name]}\n{condition[1]:g} km/h")
    rows = []
    best: dict[int, tuple[float, int]] = {}
    for row_index, strategy in enumerate(strategies):
        row = [strategy_label(strategy)]
        for name, _ in INDICES:
            for condition in conditions:
                value = index_value(indices, condition, strategy, name)
                soft = index_value(indices, condition, "soft", name)
                row.append(f"{value:.2f}{_change(value, soft) if strategy != 'soft' else ''}")
                column = len(row) - 1
                if np.isfinite(value) and (column not in best or value < best[column][0]):
                    best[column] = (value, row_index)
        rows.append(row)
    bold = {(row_index, column) for column, (_, row_index) in best.items()}
    figure = pages.new_page(
        f"Full vehicle: evaluation indices, {profile_label(profile)} (paper Table {2 if profile == 'worn' else 3})",
        "Sperling index, RMS secondary displacement, RMS carbody jerk; (change against soft, positive: better); "
        "bold: best",
        constrained=False,
    )
    left, bottom, width, height = CONTENT_RECT
    draw_table(
        figure.add_axes((left, bottom + 0.5 * height, width, 0.5 * height)),
        Table(
            columns=columns,
            rows=rows,
            bold=frozenset(bold),
            column_weights=[0.8] + [1.2] * (len(columns) - 1),
            caption="This model",
        ),
        font_size=8.5,
        row_height=0.1,
    )
    paper = PAPER_TABLES.get(profile)
    if paper and len(conditions) == 2 and [c[1] for c in conditions] == [80.0, 100.0]:
        paper_rows = []
        for strategy in sort_strategies(paper):
            values = paper[strategy]
            paper_rows.append([strategy_label(strategy), *(f"{value:.2f}" for value in values)])
        draw_table(
            figure.add_axes((left, bottom, width, 0.42 * height)),
            Table(
                columns=columns,
                rows=paper_rows,
                column_weights=[0.8] + [1.2] * (len(columns) - 1),
                caption="The paper's HIL results, for comparison (no PDD in the paper)",
            ),
            font_size=8.5,
            row_height=0.12,
        )


def _track_shift_page(indices, pages: PageCollector) -> None:
    conditions = ordered_conditions(indices)
    strategies = sort_strategies(indices["strategy"])
    columns = ["Condition", *(strategy_label(strategy) for strategy in strategies)]
    rows, bold = [], set()
    for row_index, condition in enumerate(conditions):
        values = [index_value(indices, condition, strategy, TRACK_SHIFT) for strategy in strategies]
        rows.append([condition_title(condition), *(f"{value:.2f}" for value in values)])
        finite = [value if np.isfinite(value) else np.inf for value in values]
        bold.add((row_index, 1 + int(np.argmin(finite))))
    figure = pages.new_page(
        "Full vehicle: maximum track shift force / kN (paper Table 4)",
        "Largest ΣY of any wheelset over the run; bold: lowest of each condition",
        constrained=False,
    )
    left, bottom, width, height = CONTENT_RECT
    draw_table(
        figure.add_axes((left, bottom + 0.45 * height, width, 0.55 * height)),
        Table(
            columns=columns,
            rows=rows,
            bold=frozenset(bold),
            column_weights=[2.2] + [1.0] * (len(columns) - 1),
            caption="This model, kN",
        ),
        row_height=0.1,
    )
    paper_strategies = [strategy for strategy in strategies if strategy in PAPER_TRACK_SHIFT_kN[80.0]]
    draw_table(
        figure.add_axes((left, bottom, width, 0.35 * height)),
        Table(
            columns=["Speed", *(strategy_label(strategy) for strategy in paper_strategies)],
            rows=[
                [f"{speed:g} km/h", *(f"{PAPER_TRACK_SHIFT_kN[speed][strategy]:.2f}" for strategy in paper_strategies)]
                for speed in PAPER_TRACK_SHIFT_kN
            ],
            caption="The paper's HIL results (profile not stated in its Table 4), kN",
        ),
        row_height=0.15,
    )


def _comparison_bars_page(indices, pages: PageCollector) -> None:
    figure = pages.new_page(
        "Full vehicle: improvement against soft (paper Fig. 17)",
        "Change of each index against the passive soft suspension per condition; above zero is better than soft",
    )
    plot_changes_against_soft(figure, indices)


def _speed_ramp_page(ramp, pages: PageCollector) -> None:
    figure = pages.new_page(
        "Full vehicle: speed ramp under the 10 m / 4 mm sinusoid (paper Fig. 12)",
        "RMS carbody lateral acceleration over a 10 s moving window while the speed ramps up",
    )
    plot_speed_ramp(figure, ramp)


def _delay_page(delay, pages: PageCollector) -> None:
    figure = pages.new_page(
        "Full vehicle: sensitivity to an extra control delay (paper Fig. 13)",
        "RMS carbody lateral acceleration against the added delay, per speed sweep range",
    )
    plot_delay(figure, delay)


SECTION = register_section(
    Section(
        name="compare",
        title="Full-vehicle comparison",
        description="Tables 2-4, Fig. 17-style comparison, moving-window Sperling, spectra, time histories",
        load=load_compare,
        render=render_compare,
        order=30,
    )
)
