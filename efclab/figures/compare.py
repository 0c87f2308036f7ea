"""The full-vehicle comparison's figures (paper Figs. 12, 13, 17, 18, 19), from the compare/*.csv tables.

Each ``plot_*`` draws into a matplotlib Figure it is given (a report page, or the compare verb's PNG), so the PDF
and the PNGs show one figure drawn by one function.
"""

from __future__ import annotations

import numpy as np

from efclab.control.catalogue import sort_strategies, strategy_colour, strategy_label, strategy_line_style
from efclab.metrics.indices import change_against_reference_percent

# The indices of Tables 2-3 and their axis labels (the track shift force of Table 4 has its own page).
INDICES = (
    ("sperling", "Lateral Sperling index / –"),
    ("deflection_rms_mm", "RMS of displacement / mm"),
    ("jerk_rms_m_per_s3", "RMS of jerk / m s⁻³"),
)
PROFILE_LABELS = {"lm": "LM wheel (λ = 0.1)", "worn": "worn LM wheel (λ = 0.39)"}
SHORT_PROFILE_LABELS = {"lm": "LM", "worn": "worn LM"}
SPECTRUM_SHOWN_HZ = 10.0  # the paper's Fig. 19 range; the carbody response lies below it


def profile_label(name: str) -> str:
    return PROFILE_LABELS.get(name, name)


def ordered_conditions(frame) -> list[tuple[str, float]]:
    """Conditions in the paper's order: worn LM before LM (Tables 2, 3), speeds increasing."""
    order = {"worn": 0, "lm": 1}
    keys = {(profile, float(speed)) for profile, speed in zip(frame["profile"], frame["speed_km_per_h"], strict=True)}
    return sorted(keys, key=lambda key: (order.get(key[0], 2), key[0], key[1]))


def condition_title(condition: tuple[str, float]) -> str:
    return f"{profile_label(condition[0])}, {condition[1]:g} km/h"


def index_value(indices, condition, strategy, column) -> float:
    """One index of one strategy in one condition of an index table (NaN where absent)."""
    rows = indices[
        (indices["profile"] == condition[0])
        & (indices["speed_km_per_h"] == condition[1])
        & (indices["strategy"] == strategy)
    ]
    return float(rows[column].iloc[0]) if len(rows) else float("nan")


def plot_changes_against_soft(figure, indices) -> None:
    """Fig. 17: each index's change against soft per condition and strategy, one panel per index, % (above zero
    is better than soft)."""
    conditions = ordered_conditions(indices)
    strategies = [strategy for strategy in sort_strategies(indices["strategy"]) if strategy != "soft"]
    figure.subplots_adjust(top=0.80)  # room for the shared legend above the panels
    axes_row = figure.subplots(1, len(INDICES), sharey=False)
    width = 0.8 / max(len(strategies), 1)
    positions = np.arange(len(conditions))
    for axes, (name, label) in zip(axes_row, INDICES, strict=True):
        for offset, strategy in enumerate(strategies):
            changes = [
                change_against_reference_percent(
                    index_value(indices, condition, strategy, name), index_value(indices, condition, "soft", name)
                )
                for condition in conditions
            ]
            axes.bar(
                positions + (offset - (len(strategies) - 1) / 2) * width,
                changes,
                width,
                color=strategy_colour(strategy),
                label=strategy_label(strategy),
            )
        axes.axhline(0.0, color="black", linewidth=0.8)
        axes.set_xticks(positions, [f"{SHORT_PROFILE_LABELS.get(c[0], c[0])}\n{c[1]:g} km/h" for c in conditions])
        axes.set_ylabel("change against soft / %")
        axes.set_title(label.split(" / ")[0])
        axes.grid(axis="x", visible=False)
    # One legend for the three panels, outside them, so no bar hides behind it.
    figure.legend(
        *axes_row[0].get_legend_handles_labels(), loc="upper center", bbox_to_anchor=(0.5, 0.885), ncol=len(strategies)
    )


def plot_per_condition(
    figure, frame, x: str, y: str, x_label: str, y_label: str, thin: bool = False, x_max: float | None = None
) -> None:
    """One panel per condition, one curve per strategy (Figs. 18a, 18b, 19)."""
    conditions = ordered_conditions(frame)
    columns = 2 if len(conditions) > 1 else 1
    rows = int(np.ceil(len(conditions) / columns))
    axes_grid = np.atleast_1d(figure.subplots(rows, columns, squeeze=False)).ravel()
    for axes, condition in zip(axes_grid, conditions, strict=False):
        selected = frame[(frame["profile"] == condition[0]) & (frame["speed_km_per_h"] == condition[1])]
        for strategy in sort_strategies(selected["strategy"]):
            curve = selected[selected["strategy"] == strategy].sort_values(x)
            style = strategy_line_style(strategy)
            if thin:
                style["linewidth"] = 0.9 if strategy != "efc" else 1.3
            axes.plot(curve[x], curve[y], **style)
        axes.set_title(condition_title(condition))
        if x_max is not None:
            axes.set_xlim(0.0, min(x_max, float(selected[x].max())))
        axes.set_xlabel(x_label)
        axes.set_ylabel(y_label)
    for axes in axes_grid[len(conditions) :]:
        axes.set_axis_off()
    axes_grid[0].legend(loc="upper right", ncol=4, fontsize=8)


def plot_moving_sperling(figure, frame) -> None:
    """Fig. 18b: the front-floor lateral Sperling index over a 4 s moving window."""
    plot_per_condition(figure, frame, "time_s", "sperling", "time / s", "lateral Sperling index / –")


def plot_spectra(figure, frame) -> None:
    """Fig. 19: single-sided amplitude spectra of the front-floor lateral acceleration, up to 10 Hz."""
    plot_per_condition(
        figure,
        frame,
        "frequency_Hz",
        "amplitude_m_per_s2",
        "frequency / Hz",
        "acceleration amplitude / m s$^{-2}$",
        x_max=SPECTRUM_SHOWN_HZ,
    )


def plot_time_histories(figure, frame) -> None:
    """Fig. 18a: the front-floor carbody lateral acceleration."""
    plot_per_condition(
        figure, frame, "time_s", "acceleration_m_per_s2", "time / s", "lateral acceleration / m s$^{-2}$", thin=True
    )


def plot_speed_ramp(figure, ramp) -> None:
    """Fig. 12: RMS carbody lateral acceleration over a 10 s window while the speed ramps up, and the carbody's
    angular-acceleration envelopes (soft)."""
    envelopes = [
        c
        for c in ("yaw_envelope_rad_per_s2", "roll_envelope_rad_per_s2", "pitch_envelope_rad_per_s2")
        if c in ramp.columns and np.isfinite(ramp[c]).any()
    ]
    axes_list = figure.subplots(1, 2 if envelopes else 1, squeeze=False).ravel()
    for strategy in sort_strategies(ramp["strategy"]):
        curve = ramp[ramp["strategy"] == strategy].sort_values("speed_km_per_h")
        axes_list[0].plot(curve["speed_km_per_h"], curve["acceleration_rms_m_per_s2"], **strategy_line_style(strategy))
    axes_list[0].set_xlabel("speed / km h$^{-1}$")
    axes_list[0].set_ylabel("RMS lateral acceleration / m s$^{-2}$")
    axes_list[0].legend(loc="best")
    if envelopes:
        soft = ramp[ramp["strategy"] == ("soft" if "soft" in set(ramp["strategy"]) else ramp["strategy"].iloc[0])]
        soft = soft.sort_values("speed_km_per_h")
        for column, colour in zip(envelopes, ("#D55E00", "#0072B2", "#009E73"), strict=False):
            axes_list[1].plot(soft["speed_km_per_h"], soft[column], color=colour, label=column.split("_")[0])
        axes_list[1].set_xlabel("speed / km h$^{-1}$")
        axes_list[1].set_ylabel("angular acceleration envelope / rad s$^{-2}$")
        axes_list[1].set_title(f"carbody yaw, roll, pitch ({strategy_label(soft['strategy'].iloc[0])})")
        axes_list[1].legend(loc="best")


def plot_delay(figure, delay) -> None:
    """Fig. 13: RMS carbody lateral acceleration against the added control delay, one panel per speed range."""
    ranges = list(dict.fromkeys(delay["speed_range_km_per_h"]))
    axes_list = figure.subplots(1, len(ranges), squeeze=False).ravel()
    for axes, speed_range in zip(axes_list, ranges, strict=True):
        selected = delay[delay["speed_range_km_per_h"] == speed_range]
        for strategy in sort_strategies(selected["strategy"]):
            curve = selected[selected["strategy"] == strategy].sort_values("delay_ms")
            axes.plot(
                curve["delay_ms"],
                curve["acceleration_rms_m_per_s2"],
                marker="o",
                markersize=3,
                **strategy_line_style(strategy),
            )
        axes.set_title(f"{speed_range} km/h")
        axes.set_xlabel("extra control delay / ms")
        axes.set_ylabel("RMS lateral acceleration / m s$^{-2}$")
    axes_list[0].legend(loc="best")
