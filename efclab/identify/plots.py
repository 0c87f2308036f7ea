"""Figures of an identification (``efclab identify --plots DIR``): loops, step responses, lag candidates, table."""

from __future__ import annotations

import os
from pathlib import Path

import numpy as np

from efclab.fileio import atomic_path
from efclab.identify.pipeline import IdentificationResult
from efclab.identify.scoring import model_measurement, series_of


def _save(figure, path: Path) -> Path:
    with atomic_path(path) as temporary:
        figure.savefig(temporary, format="png", dpi=110)
    return path


def write_plots(result: IdentificationResult, folder: str | os.PathLike[str]) -> list[Path]:
    """Write loops.png (force–velocity and force–displacement per sine series), steps.png, inverse.png."""
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    folder = Path(folder)
    written = []
    sine_tests = [*result.fit_tests, *result.validation_tests]
    series = sorted({series_of(t) for t in sine_tests})
    figure, axes = plt.subplots(len(series), 2, figsize=(11, 4 * len(series)), squeeze=False)
    colors = plt.get_cmap("viridis")
    for row, name in enumerate(series):
        for test in (t for t in sine_tests if series_of(t) == name):
            prepared, predicted = model_measurement(result.model, test)
            last = slice(max(prepared.first_scored, test.sample_count - int(2.0 / test.sample_time_s)), None)
            color = colors(test.mean_current_A)
            for column, abscissa, label in (
                (0, test.velocity_m_per_s, "velocity, m/s"),
                (1, test.displacement_m * 1e3, "displacement, mm"),
            ):
                axes[row, column].plot(abscissa[last], test.force_N[last], color=color, lw=1.0)
                axes[row, column].plot(abscissa[last], predicted[last], color=color, lw=1.0, ls="--")
                axes[row, column].set_xlabel(label)
                axes[row, column].set_ylabel("force, N")
        used = any(series_of(t) == name for t in result.fit_tests)
        axes[row, 0].set_title(f"{name} ({'fitted' if used else 'held out'}); solid measured, dashed model")
        axes[row, 1].set_title("colour: current 0 (dark) to 1 A (light)")
    figure.tight_layout()
    written.append(_save(figure, folder / "loops.png"))
    plt.close(figure)

    if result.step_tests:
        figure, axes = plt.subplots(len(result.step_tests), 1, figsize=(9, 3.5 * len(result.step_tests)), squeeze=False)
        for row, test in enumerate(result.step_tests):
            _, predicted = model_measurement(result.model, test)
            axis = axes[row, 0]
            axis.plot(test.time_s * 1e3, test.force_N, lw=0.8, label="measured")
            axis.plot(test.time_s * 1e3, predicted, lw=1.2, label=f"model ({result.lag.chosen.order} order lag)")
            axis.set_xlabel("time, ms")
            axis.set_ylabel("force, N")
            twin = axis.twinx()
            twin.step(test.time_s * 1e3, test.current_A, color="grey", lw=0.8, where="post")
            twin.set_ylabel("commanded current, A")
            axis.set_title(test.name + (" (synthetic)" if test.synthetic else ""))
            axis.legend(loc="center right")
        figure.tight_layout()
        written.append(_save(figure, folder / "steps.png"))
        plt.close(figure)

        figure, axis = plt.subplots(figsize=(7, 4))
        time_s = np.linspace(0.0, 0.08, 801)
        for candidate in result.lag.candidates:
            axis.plot(
                time_s * 1e3,
                candidate.lag.step_response(time_s),
                label=f"{candidate.order}: worst fit {candidate.worst_fit_percent:.2f} %",
            )
        axis.axhline(0.9, color="grey", lw=0.6, ls=":")
        axis.set_xlabel("time after the commanded step, ms")
        axis.set_ylabel("lag step response, 1")
        axis.legend()
        figure.tight_layout()
        written.append(_save(figure, folder / "lag.png"))
        plt.close(figure)

    table = result.model.inverse_table
    figure, axis = plt.subplots(figsize=(7, 4.5))
    for j, current in enumerate(table.current_A):
        axis.plot(
            table.velocity_m_per_s,
            np.asarray(table.force_N[j]),
            marker=".",
            color=colors(current),
            label=f"{current:g} A",
        )
    axis.set_xlabel("|velocity|, m/s")
    axis.set_ylabel("|force| (lab scale), N")
    axis.set_title("inverse model table (Eqs. 36-38)")
    axis.legend(ncol=2, fontsize=7)
    figure.tight_layout()
    written.append(_save(figure, folder / "inverse.png"))
    plt.close(figure)
    return written
