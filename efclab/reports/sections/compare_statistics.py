"""Compare pages: which differences are real (paired 95 % t-intervals against soft over the table seeds).

Files (written by ``efclab compare --table-seeds N``, efclab.simulate.seed_statistics):

- ``compare/paired_differences.csv``: ``profile, speed_km_per_h, strategy, index, seeds, reference_mean, mean,
  difference_mean, difference_low, difference_high, change_percent_mean, change_percent_low,
  change_percent_high, p_value, significant``;
- ``compare/condition_rankings.csv``: ``group, profile, speed_km_per_h, index, rank, strategy, mean,
  difference_low, difference_high, resolved_against_next, lead_low, lead_high, lead_resolved``.

One page per index: the change against soft in % with its interval for every strategy and condition (bold where
the interval excludes 0), and below it the lowest strategy of each condition with whether the seeds resolve it.
"""

from __future__ import annotations

import math
from pathlib import Path

from efclab.errors import InputError
from efclab.figures.compare import SHORT_PROFILE_LABELS, ordered_conditions
from efclab.reports.pages import PageCollector
from efclab.reports.results import present, read_csv
from efclab.reports.style import CONTENT_RECT, STRATEGY_ORDER, profile_label, sort_strategies, strategy_label
from efclab.reports.tables import Table, draw_table

PAIRED_FILE = "compare/paired_differences.csv"
RANKINGS_FILE = "compare/condition_rankings.csv"
TUNED_PREFIX = "efc:"  # tuned EFC columns, efc:<label> (efclab.simulate.tuned_controllers)
INDEX_TITLES = {
    "sperling": "lateral Sperling index",
    "jerk_rms_m_per_s3": "RMS carbody jerk",
    "deflection_rms_mm": "RMS secondary displacement",
    "track_shift_force_max_kN": "maximum track shift force",
}
GROUP_TITLES = {"all": "all strategies", "paper's semi-active": "the paper's semi-active (with tuned EFC)"}


def check_strategy_column(path: Path, frame, column: str = "strategy") -> None:
    """Every strategy is one of the seven or a tuned EFC column ``efc:<label>``; the first other row is named."""
    for row, value in enumerate(frame[column], start=2):
        if value not in STRATEGY_ORDER and not (str(value).startswith(TUNED_PREFIX) and len(str(value)) > 4):
            raise InputError(
                f"{path}: row {row}, column '{column}': unknown strategy {value!r} "
                f"(expected {', '.join(STRATEGY_ORDER)} or efc:<label>)"
            )


def load_statistics(results_directory: Path) -> dict | None:
    """The paired differences and rankings, or None when the compare run had no seed table."""
    paired_path = results_directory / PAIRED_FILE
    rankings_path = results_directory / RANKINGS_FILE
    if not present(paired_path):
        return None
    number_columns = ("speed_km_per_h", "seeds", "mean", "difference_mean", "change_percent_mean")
    paired = read_csv(
        paired_path,
        required=(
            "profile",
            "strategy",
            "index",
            *number_columns,
            "change_percent_low",
            "change_percent_high",
            "significant",
        ),
        numeric=number_columns,
        optional_numeric=("change_percent_low", "change_percent_high", "difference_low", "difference_high"),
        text=("profile", "strategy", "index", "significant"),
    )
    check_strategy_column(paired_path, paired)
    rankings = None
    if present(rankings_path):
        rankings = read_csv(
            rankings_path,
            required=("group", "profile", "speed_km_per_h", "index", "rank", "strategy", "mean"),
            numeric=("speed_km_per_h", "rank", "mean"),
            optional_numeric=("lead_low", "lead_high"),
            text=("group", "profile", "index", "strategy"),
        )
        check_strategy_column(rankings_path, rankings)
    return {"paired": paired, "rankings": rankings, "files": [p for p in (paired_path, rankings_path) if present(p)]}


def _interval_text(mean: float, low: float, high: float) -> str:
    if not math.isfinite(low):
        return f"{mean:+.1f}"
    return f"{mean:+.1f} [{low:+.1f}, {high:+.1f}]".replace("-", "−")


def _winner_text(rankings, group: str, index: str, condition: tuple[str, float]) -> str:
    rows = rankings[
        (rankings["group"] == group)
        & (rankings["index"] == index)
        & (rankings["profile"] == condition[0])
        & (rankings["speed_km_per_h"] == condition[1])
    ].sort_values("rank")
    if rows.empty:
        return ""
    first = rows.iloc[0]
    if len(rows) == 1:
        return strategy_label(first["strategy"])
    second = rows.iloc[1]
    overlap = str(first.get("resolved_against_next", "")).strip() != "True"
    direct = str(first.get("lead_resolved", "")).strip() == "True"
    if not overlap:
        verdict = "resolved"
    elif direct:
        verdict = "intervals overlap; paired lead resolved"
    else:
        verdict = "unresolved"
    return f"{strategy_label(first['strategy'])} before {strategy_label(second['strategy'])} ({verdict})"


def render_statistics(statistics: dict, pages: PageCollector) -> None:
    """One page per index: % change against soft with 95 % intervals, and the resolved lowest per condition."""
    paired, rankings = statistics["paired"], statistics["rankings"]
    conditions = ordered_conditions(paired)
    for index, title in INDEX_TITLES.items():
        rows_of_index = paired[paired["index"] == index]
        if rows_of_index.empty:
            continue
        strategies = sort_strategies(rows_of_index["strategy"])
        columns = ["Strategy", *(f"{profile_label(p)}\n{s:g} km/h" for p, s in conditions)]
        body, bold = [], set()
        for row_index, strategy in enumerate(strategies):
            row = [strategy_label(strategy)]
            for condition in conditions:
                match = rows_of_index[
                    (rows_of_index["strategy"] == strategy)
                    & (rows_of_index["profile"] == condition[0])
                    & (rows_of_index["speed_km_per_h"] == condition[1])
                ]
                if match.empty:
                    row.append("")
                    continue
                entry = match.iloc[0]
                row.append(
                    _interval_text(
                        float(entry["change_percent_mean"]),
                        float(entry["change_percent_low"]),
                        float(entry["change_percent_high"]),
                    )
                )
                if str(entry["significant"]).strip() == "True":
                    bold.add((row_index, len(row) - 1))
            body.append(row)
        seeds = int(rows_of_index["seeds"].min())
        figure = pages.new_page(
            f"Full vehicle: which differences are real — {title}",
            f"Change against soft / % (positive: lower), mean of {seeds} seeds [paired 95 % t-interval]; "
            "bold: excludes 0",
            constrained=False,
        )
        left, bottom, width, height = CONTENT_RECT
        draw_table(
            figure.add_axes((left, bottom + 0.42 * height, width, 0.58 * height)),
            Table(columns=columns, rows=body, bold=frozenset(bold), column_weights=[0.9] + [1.3] * len(conditions)),
            font_size=8.5,
        )
        if rankings is not None:
            lines = []
            for group, group_title in GROUP_TITLES.items():
                for condition in conditions:
                    text = _winner_text(rankings, group, index, condition)
                    if text:
                        short = SHORT_PROFILE_LABELS.get(condition[0], condition[0])
                        lines.append([group_title, f"{short}, {condition[1]:g} km/h", text])
            if lines:
                draw_table(
                    figure.add_axes((left, bottom, width, 0.38 * height)),
                    Table(
                        columns=["Lowest among", "Condition", "Lowest mean, and whether the seeds resolve it"],
                        rows=lines,
                        column_weights=[1.2, 0.9, 2.6],
                        caption="Ranking: resolved when the 95 % intervals against soft do not overlap",
                    ),
                    font_size=8.0,
                )
