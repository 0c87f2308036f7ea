"""The verbs' PNGs: the sweep (paper Figs. 5-6), the linear characteristics (Fig. 3), the compare bundle.

Plain :class:`matplotlib.figure.Figure` objects on the Agg canvas (no display, no pyplot state), written
atomically.
"""

from __future__ import annotations

import math
from collections.abc import Mapping
from pathlib import Path
from typing import Any

import numpy as np

from efclab.control.catalogue import strategy_colour, strategy_label, strategy_line_style
from efclab.fileio import atomic_path


def _save(figure, path: str | Path) -> None:
    path = Path(path)
    file_format = path.suffix.lstrip(".") or "png"
    with atomic_path(path) as temporary:
        figure.savefig(temporary, format=file_format, dpi=150)


def _figure(rows: int, columns: int, size_in: tuple[float, float]):
    import matplotlib

    matplotlib.use("Agg")
    from matplotlib.figure import Figure

    figure = Figure(figsize=size_in, layout="constrained")
    return figure, figure.subplots(rows, columns, squeeze=False)


def plot_sweep(frame, path: str | Path) -> None:
    """Transmissibility (Fig. 5a), H_c,max (Fig. 5b) and, with EFC, lambda_mean versus frequency: the report's
    figures (:mod:`efclab.figures.sweep`) side by side in one picture.

    ``frame`` has the sweep columns (``strategy, frequency_Hz, transmissibility, hc_max_J, lambda_mean``).
    """
    from efclab.figures.sweep import plot_allocation, plot_kinetic_energy, plot_transmissibility

    has_efc = bool((frame["strategy"] == "efc").any())
    figure, axes = _figure(1, 3 if has_efc else 2, (15.0 if has_efc else 11.0, 4.5))
    axes = axes[0]
    plot_transmissibility(axes[0], frame)
    axes[0].set_title("(a) transmissibility, Eq. 22")
    plot_kinetic_energy(axes[1], frame)
    axes[1].set_title("(b) carbody kinetic energy, Eq. 23")
    if has_efc:
        plot_allocation(axes[2], frame)
        axes[2].set_title("(c) EFC allocation, Eq. 33")
    _save(figure, path)


def plot_linear_characteristics(frequency_Hz: np.ndarray, curves: dict[str, tuple], path: str | Path) -> None:
    """Paper Fig. 3: (a) phase of dy_c relative to dy_cf, deg; (b) |dy_c / y_r|, (m/s)/m.

    ``curves`` maps a label (e.g. "c = 45 kN s/m") to (phase_deg, magnitude_per_s) arrays.
    """
    figure, axes = _figure(1, 2, (11.0, 4.5))
    phase_axis, magnitude_axis = axes[0]
    for label, (phase_deg, magnitude) in curves.items():
        phase_axis.plot(frequency_Hz, phase_deg, label=label)
        magnitude_axis.plot(frequency_Hz, magnitude, label=label)
    phase_axis.set_ylabel("phase of $\\dot y_c$ relative to $\\dot y_{cf}$ / deg")
    phase_axis.set_title("(a) phase between carbody velocity and deflection rate")
    magnitude_axis.set_ylabel("$|\\dot y_c / y_r|$ / (m/s)/m")
    magnitude_axis.set_yscale("log")
    magnitude_axis.set_title("(b) track displacement to carbody velocity")
    for axis in (phase_axis, magnitude_axis):
        axis.set_xscale("log")
        axis.set_xlabel("frequency / Hz")
        axis.grid(True, which="both", alpha=0.3)
        axis.legend(fontsize=8)
    _save(figure, path)


def plot_compare(frames: Mapping[str, Any], folder) -> list:
    """Quick-look PNGs of the compare results (the PDF report draws its own pages from the CSVs)."""
    from pathlib import Path

    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    from efclab.fileio import atomic_path

    folder = Path(folder)
    written = []

    def save(figure, name: str) -> None:
        path = folder / name
        with atomic_path(path) as temporary:
            figure.savefig(temporary, format="png", dpi=120)
        plt.close(figure)
        written.append(path)

    indices = frames.get("indices")
    if indices is not None and len(indices):
        labels = [
            ("sperling", "lateral Sperling index / –"),
            ("jerk_rms_m_per_s3", "RMS jerk / m s$^{-3}$"),
            ("deflection_rms_mm", "RMS deflection / mm"),
            ("track_shift_force_max_kN", "max. ΣY / kN"),
        ]
        conditions = list(dict.fromkeys(zip(indices["profile"], indices["speed_km_per_h"], strict=True)))
        strategies = list(dict.fromkeys(indices["strategy"]))
        figure, axes_row = plt.subplots(1, 4, figsize=(16, 4.2))
        width = 0.8 / max(len(strategies), 1)
        for axes, (column, label) in zip(axes_row, labels, strict=True):
            for offset, strategy in enumerate(strategies):
                values = []
                for profile, speed in conditions:
                    row = indices[
                        (indices["profile"] == profile)
                        & (indices["speed_km_per_h"] == speed)
                        & (indices["strategy"] == strategy)
                    ]
                    values.append(float(row[column].iloc[0]) if len(row) else np.nan)
                positions = np.arange(len(conditions)) + (offset - (len(strategies) - 1) / 2) * width
                axes.bar(positions, values, width, color=strategy_colour(strategy), label=strategy_label(strategy))
            axes.set_xticks(np.arange(len(conditions)), [f"{p}\n{s:g} km/h" for p, s in conditions])
            axes.set_ylabel(label)
        axes_row[0].legend(fontsize=7, ncol=2)
        figure.suptitle("Full vehicle: indices per condition and strategy (Tables 2-4)")
        figure.tight_layout()
        save(figure, "indices.png")

    for key, x, y, x_label, y_label, title in (
        ("moving_sperling", "time_s", "sperling", "time / s", "lateral Sperling index / –", "4 s moving window"),
        (
            "spectra",
            "frequency_Hz",
            "amplitude_m_per_s2",
            "frequency / Hz",
            "amplitude / m s$^{-2}$",
            "front-floor lateral acceleration spectrum",
        ),
    ):
        frame = frames.get(key)
        if frame is None or not len(frame):
            continue
        conditions = list(dict.fromkeys(zip(frame["profile"], frame["speed_km_per_h"], strict=True)))
        columns = 2 if len(conditions) > 1 else 1
        rows = int(math.ceil(len(conditions) / columns))
        figure, axes_grid = plt.subplots(rows, columns, figsize=(12, 3.6 * rows), squeeze=False)
        for axes, (profile, speed) in zip(axes_grid.ravel(), conditions, strict=False):
            selected = frame[(frame["profile"] == profile) & (frame["speed_km_per_h"] == speed)]
            for strategy in dict.fromkeys(selected["strategy"]):
                curve = selected[selected["strategy"] == strategy]
                axes.plot(curve[x], curve[y], **strategy_line_style(strategy))
            axes.set_title(f"{profile}, {speed:g} km/h")
            axes.set_xlabel(x_label)
            axes.set_ylabel(y_label)
        axes_grid.ravel()[0].legend(fontsize=7, ncol=4)
        figure.suptitle(f"Full vehicle: {title}")
        figure.tight_layout()
        save(figure, f"{key}.png")

    ramp = frames.get("speed_ramp")
    if ramp is not None and len(ramp):
        figure, (left, right) = plt.subplots(1, 2, figsize=(13, 4.2))
        for strategy in dict.fromkeys(ramp["strategy"]):
            curve = ramp[ramp["strategy"] == strategy]
            left.plot(curve["speed_km_per_h"], curve["acceleration_rms_m_per_s2"], **strategy_line_style(strategy))
        left.set_xlabel("speed / km h$^{-1}$")
        left.set_ylabel("RMS lateral acceleration (10 s window) / m s$^{-2}$")
        left.legend(fontsize=7)
        reference = "soft" if "soft" in set(ramp["strategy"]) else ramp["strategy"].iloc[0]
        curve = ramp[ramp["strategy"] == reference]
        right.plot(curve["speed_km_per_h"], curve["yaw_envelope_rad_per_s2"], label="yaw")
        right.plot(curve["speed_km_per_h"], curve["roll_envelope_rad_per_s2"], label="roll")
        right.set_xlabel("speed / km h$^{-1}$")
        right.set_ylabel("angular acceleration envelope / rad s$^{-2}$")
        right.set_title(f"carbody yaw and roll ({reference}; the model has no pitch)")
        right.legend(fontsize=7)
        figure.suptitle("Full vehicle: speed ramp on the 10 m / 4 mm sinusoid (Fig. 12)")
        figure.tight_layout()
        save(figure, "speed_ramp.png")

    delay = frames.get("delay")
    if delay is not None and len(delay):
        ranges = list(dict.fromkeys(delay["speed_range_km_per_h"]))
        figure, axes_row = plt.subplots(1, len(ranges), figsize=(6.5 * len(ranges), 4.2), squeeze=False)
        for axes, speed_range in zip(axes_row.ravel(), ranges, strict=True):
            selected = delay[delay["speed_range_km_per_h"] == speed_range]
            for strategy in dict.fromkeys(selected["strategy"]):
                curve = selected[selected["strategy"] == strategy]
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
        axes_row.ravel()[0].legend(fontsize=7)
        figure.suptitle("Full vehicle: extra control delay (Fig. 13)")
        figure.tight_layout()
        save(figure, "delay.png")
    return written
