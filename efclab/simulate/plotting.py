"""The verbs' PNGs: the sweep (paper Figs. 5-6), the linear characteristics (Fig. 3), the compare bundle.

Plain :class:`matplotlib.figure.Figure` objects on the Agg canvas (no display, no pyplot state), written
atomically.
"""

from __future__ import annotations

from collections.abc import Mapping
from pathlib import Path
from typing import Any

import numpy as np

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


def _blank_figure(size_in: tuple[float, float]):
    import matplotlib

    matplotlib.use("Agg")
    from matplotlib.figure import Figure

    return Figure(figsize=size_in)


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
    """PNGs of the compare results beside their CSVs, each the report's figure (:mod:`efclab.figures.compare`)
    drawn on its own: changes against soft (Fig. 17), moving Sperling (18b), spectra (19), time histories (18a),
    speed ramp (12), delay study (13). Returns the written paths."""
    from efclab.figures import compare

    folder = Path(folder)
    drawings = (
        ("indices", "indices.png", compare.plot_changes_against_soft, "improvement against soft (Fig. 17)"),
        ("moving_sperling", "moving_sperling.png", compare.plot_moving_sperling, "moving-window Sperling (Fig. 18b)"),
        ("spectra", "spectra.png", compare.plot_spectra, "front-floor acceleration spectra (Fig. 19)"),
        ("time_histories", "time_histories.png", compare.plot_time_histories, "front-floor acceleration (Fig. 18a)"),
        ("speed_ramp", "speed_ramp.png", compare.plot_speed_ramp, "speed ramp on the 10 m / 4 mm sinusoid (Fig. 12)"),
        ("delay", "delay.png", compare.plot_delay, "extra control delay (Fig. 13)"),
    )
    written = []
    for key, name, draw, title in drawings:
        frame = frames.get(key)
        if frame is None or not len(frame):
            continue
        figure = _blank_figure((14.0, 7.0))
        # fixed margins as on the report's pages (the Fig. 17 drawing places its legend above the panels itself)
        figure.subplots_adjust(left=0.07, right=0.98, bottom=0.1, top=0.86, wspace=0.3, hspace=0.45)
        draw(figure, frame)
        figure.suptitle(f"Full vehicle: {title}")
        _save(figure, folder / name)
        written.append(folder / name)
    return written
