"""The half-vehicle sweep's figures (paper Figs. 5-7), from ``sweep/sweep.csv`` and ``sweep/beta_study.csv``.

sweep.csv: one row per (strategy, frequency), columns ``strategy, frequency_Hz, transmissibility, hc_max_J,
lambda_mean`` (lambda_mean empty except for efc); beta_study.csv: ``beta, frequency_Hz, transmissibility,
lambda_mean`` (EFC at several beta).
"""

from __future__ import annotations

import numpy as np

from efclab.control.catalogue import sort_strategies, strategy_line_style

TRANSMISSIBILITY_LABEL = "carbody acceleration transmissibility $\\hat{F}_c$ / (m s$^{-2}$)/m"
KINETIC_ENERGY_LABEL = "maximum carbody kinetic energy $H_{c,max}$ / J"
ALLOCATION_LABEL = "mean allocation factor $\\lambda_{mean}$ / –"
# The frequency bands the paper discusses (§3.3, §4.4), Hz; their lower edges are marked on the ratio plot.
BANDS_HZ = ((0.2, 0.7), (0.7, 2.0), (2.0, 5.0), (5.0, 10.0))


def strategy_curves(frame, value: str):
    """(strategy, frequencies, values) in the paper's strategy order, each sorted by frequency."""
    for strategy in sort_strategies(frame["strategy"]):
        rows = frame[frame["strategy"] == strategy].sort_values("frequency_Hz")
        yield strategy, rows["frequency_Hz"].to_numpy(), rows[value].to_numpy()


def _log_frequency_axis(axes) -> None:
    """Log frequency axis labelled at 1-2-5 steps (0.1, 0.2, 0.5, 1, 2, 5, 10 Hz), not only at decades."""
    from matplotlib.ticker import FuncFormatter, LogLocator, NullFormatter

    axes.set_xscale("log")
    axes.set_xlabel("excitation frequency / Hz")
    axes.xaxis.set_major_locator(LogLocator(base=10.0, subs=(1.0, 2.0, 5.0)))
    axes.xaxis.set_major_formatter(FuncFormatter(lambda value, _: f"{value:g}"))
    axes.xaxis.set_minor_formatter(NullFormatter())


def _allocation_axis(axes, values) -> None:
    """λ lies in [0, 1]; zoom in when it stays small so the curve can be read."""
    finite = np.asarray(values, dtype=float)
    finite = finite[np.isfinite(finite)]
    top = 1.02 if not finite.size else min(1.02, max(0.1, 1.15 * float(finite.max())))
    axes.set_ylim(-0.02 * top, top)


def _plain_log_y(axes) -> None:
    """Log y axis labelled 0.5, 1, 2 ... instead of 5 x 10^-1 (ratios near 1 span less than a decade)."""
    from matplotlib.ticker import FuncFormatter, LogLocator

    axes.set_yscale("log")
    axes.yaxis.set_major_locator(LogLocator(base=10.0, subs=(1.0, 2.0, 5.0)))
    axes.yaxis.set_major_formatter(FuncFormatter(lambda value, _: f"{value:g}"))
    axes.yaxis.set_minor_formatter(FuncFormatter(lambda value, _: ""))


def _plot_log_curves(axes, frame, column: str, label: str) -> None:
    """One log-log curve per strategy of ``column`` against frequency."""
    for strategy, x, y in strategy_curves(frame, column):
        axes.plot(x, y, **strategy_line_style(strategy))
    _log_frequency_axis(axes)
    axes.set_yscale("log")
    axes.set_ylabel(label)
    axes.legend(loc="best", ncol=2)


def plot_transmissibility(axes, frame) -> None:
    """Fig. 5a: carbody acceleration transmissibility (Eq. 22) of each strategy against frequency."""
    _plot_log_curves(axes, frame, "transmissibility", TRANSMISSIBILITY_LABEL)


def plot_kinetic_energy(axes, frame) -> None:
    """Fig. 5b: maximum carbody kinetic energy H_c,max (Eq. 23) against frequency."""
    _plot_log_curves(axes, frame, "hc_max_J", KINETIC_ENERGY_LABEL)


def plot_relative_to_soft(axes, frame) -> None:
    """Fig. 7: each strategy's transmissibility divided by soft's (below 1 is better than soft)."""
    soft = frame[frame["strategy"] == "soft"].set_index("frequency_Hz")["transmissibility"]
    for strategy, x, y in strategy_curves(frame, "transmissibility"):
        reference = soft.reindex(x).to_numpy()
        with np.errstate(divide="ignore", invalid="ignore"):
            ratio = np.where(reference > 0, y / reference, np.nan)
        axes.plot(x, ratio, **strategy_line_style(strategy))
    axes.axhline(1.0, color="#555555", linewidth=0.8)
    axes.set_ylabel("transmissibility relative to soft / –")
    _plain_log_y(axes)
    axes.legend(loc="best", ncol=4)
    for low, _ in BANDS_HZ:
        axes.axvline(low, color="#bbbbbb", linewidth=0.6, linestyle=":")
    _log_frequency_axis(axes)


def plot_allocation(axes, frame) -> None:
    """Eq. 33: EFC's mean allocation factor lambda_mean against frequency."""
    efc = frame[frame["strategy"] == "efc"].sort_values("frequency_Hz")
    if len(efc):
        axes.plot(efc["frequency_Hz"], efc["lambda_mean"], **strategy_line_style("efc"))
        axes.legend(loc="upper right")
    else:
        axes.text(0.5, 0.5, "no EFC rows in sweep.csv", transform=axes.transAxes, ha="center")
    _allocation_axis(axes, efc["lambda_mean"])
    axes.set_ylabel(ALLOCATION_LABEL)
    _log_frequency_axis(axes)


def plot_beta_study(axes_allocation, axes_transmissibility, beta) -> None:
    """Fig. 6: (a) EFC's lambda_mean and (b) its transmissibility at each weighting coefficient beta."""
    values = sorted(beta["beta"].unique())
    for colour, value in zip(_sequential_colours(len(values)), values, strict=True):
        rows = beta[beta["beta"] == value].sort_values("frequency_Hz")
        label = f"β = {value:g} s/m"
        axes_allocation.plot(rows["frequency_Hz"], rows["lambda_mean"], color=colour, label=label)
        axes_transmissibility.plot(rows["frequency_Hz"], rows["transmissibility"], color=colour, label=label)
    _allocation_axis(axes_allocation, beta["lambda_mean"])
    axes_allocation.set_ylabel(ALLOCATION_LABEL)
    axes_allocation.set_title("(a) allocation factor")
    axes_transmissibility.set_yscale("log")
    axes_transmissibility.set_ylabel(TRANSMISSIBILITY_LABEL)
    axes_transmissibility.set_title("(b) transmissibility")
    for axes in (axes_allocation, axes_transmissibility):
        _log_frequency_axis(axes)
        axes.legend(loc="best")


def _sequential_colours(count: int) -> list:
    from matplotlib import colormaps

    colormap = colormaps["viridis"]
    return [colormap(0.1 + 0.8 * index / max(count - 1, 1)) for index in range(count)]
