"""Report section: identification of the MR damper (paper §5.1-5.2, Eqs. 34-38, Figs. 9-10), from ``identify/``.

The identified model lives in ``identify/damper.json`` (efclab.identify's schema). Drawing its loops needs the
model force simulated on every test, which the report must not recompute; ``efclab run`` therefore saves it
beside the damper file, from the identify library's one writer (efclab.identify.results, docs/results.md), with
the figures of the one fit definition, so the report prints what ``efclab validate`` prints:

- ``identify/fit.csv`` (required): ``series, test, current_A, used_in_fit, fit_percent, rmse_N`` -- one row per
  test; ``series`` groups tests of one amplitude and frequency (e.g. "10 mm 1 Hz"), ``used_in_fit`` is 1 for
  the tests the parameters were fitted on and 0 for validation tests;
- ``identify/curves.csv`` (required): ``series, test, current_A, time_s, displacement_m, velocity_m_per_s,
  force_measured_N, force_model_N`` -- measured and simulated force of each sine test;
- ``identify/bands.csv``: ``series, test, current_A, used_in_fit, velocity_low_m_per_s, velocity_high_m_per_s,
  samples, fit_percent, rmse_N`` -- the same figures per |v| band (an open band's high end, and the figures of a
  band with too few samples, empty);
- ``identify/steps.csv``: ``test, time_s, current_command_A, force_measured_N, force_model_N`` -- current-step tests;
- ``identify/inverse_map.csv``: ``velocity_m_per_s, force_N, current_A`` -- the inverse model's table (Eqs. 36-38);
- ``identify/damper.json``: its ``parameters`` (name -> number, or -> {"value", "unit"}) are listed when present.
"""

from __future__ import annotations

from pathlib import Path

import numpy as np

from efclab.errors import InputError
from efclab.layout import IDENTIFY_BANDS
from efclab.reports.pages import PageCollector, Section, SectionData, register_section
from efclab.reports.results import (
    IDENTIFY_CURVES,
    IDENTIFY_DAMPER,
    IDENTIFY_FIT,
    IDENTIFY_INVERSE_MAP,
    IDENTIFY_STEPS,
    check_range,
    check_unique,
    present,
    read_csv,
    read_json,
)
from efclab.reports.style import CONTENT_RECT
from efclab.reports.tables import Table, chunk_rows, draw_table, format_number

FIT_COLUMNS = ("series", "test", "current_A", "used_in_fit", "fit_percent", "rmse_N")
CURVE_COLUMNS = (
    "series",
    "test",
    "current_A",
    "time_s",
    "displacement_m",
    "velocity_m_per_s",
    "force_measured_N",
    "force_model_N",
)
STEP_COLUMNS = ("test", "time_s", "current_command_A", "force_measured_N", "force_model_N")
INVERSE_COLUMNS = ("velocity_m_per_s", "force_N", "current_A")
BAND_COLUMNS = (
    "series",
    "test",
    "current_A",
    "used_in_fit",
    "velocity_low_m_per_s",
    "velocity_high_m_per_s",
    "samples",
    "fit_percent",
    "rmse_N",
)


def load_identify(results_directory: Path) -> SectionData:
    fit_path = results_directory / IDENTIFY_FIT
    fit = read_csv(
        fit_path,
        required=FIT_COLUMNS,
        numeric=("used_in_fit", "fit_percent", "rmse_N"),
        optional_numeric=("current_A",),  # empty for a current-step test
        text=("series", "test"),
    )
    check_range(fit_path, fit, "current_A", lower=0.0, upper=1.0)
    check_range(fit_path, fit, "used_in_fit", lower=0.0, upper=1.0)
    check_range(fit_path, fit, "fit_percent", upper=100.0)
    check_range(fit_path, fit, "rmse_N", lower=0.0)
    check_unique(fit_path, fit, ("test",))
    curves_path = results_directory / IDENTIFY_CURVES
    curves = read_csv(curves_path, required=CURVE_COLUMNS, numeric=CURVE_COLUMNS[2:], text=("series", "test"))
    check_range(curves_path, curves, "current_A", lower=0.0, upper=1.0)
    unknown = sorted(set(curves["test"]) - set(fit["test"]))
    if unknown:
        raise InputError(f"{curves_path}: test '{unknown[0]}' has no row in {fit_path.name}")
    files = [fit_path, curves_path]
    notes = [f"{len(fit)} tests, {int(fit['used_in_fit'].sum())} in the fit"]
    content = {"fit": fit, "curves": curves, "steps": None, "inverse": None, "parameters": None, "bands": None}
    bands_path = results_directory / IDENTIFY_BANDS
    if present(bands_path):
        bands = read_csv(
            bands_path,
            required=BAND_COLUMNS,
            numeric=("used_in_fit", "velocity_low_m_per_s", "samples"),
            optional_numeric=("current_A", "velocity_high_m_per_s", "fit_percent", "rmse_N"),
            text=("series", "test"),
        )
        check_range(bands_path, bands, "velocity_low_m_per_s", lower=0.0)
        check_range(bands_path, bands, "fit_percent", upper=100.0)
        check_range(bands_path, bands, "rmse_N", lower=0.0)
        unknown = sorted(set(bands["test"]) - set(fit["test"]))
        if unknown:
            raise InputError(f"{bands_path}: test '{unknown[0]}' has no row in {fit_path.name}")
        content["bands"] = bands
        files.append(bands_path)
    else:
        notes.append("bands.csv absent")
    steps_path = results_directory / IDENTIFY_STEPS
    if present(steps_path):
        steps = read_csv(steps_path, required=STEP_COLUMNS, numeric=STEP_COLUMNS[1:], text=("test",))
        check_range(steps_path, steps, "current_command_A", lower=0.0, upper=1.0)
        content["steps"] = steps
        files.append(steps_path)
    else:
        notes.append("steps.csv absent")
    inverse_path = results_directory / IDENTIFY_INVERSE_MAP
    if present(inverse_path):
        inverse = read_csv(inverse_path, required=INVERSE_COLUMNS, numeric=INVERSE_COLUMNS)
        check_range(inverse_path, inverse, "current_A", lower=0.0, upper=1.0)
        check_unique(inverse_path, inverse, ("velocity_m_per_s", "force_N"))
        content["inverse"] = inverse
        files.append(inverse_path)
    else:
        notes.append("inverse_map.csv absent")
    damper_path = results_directory / IDENTIFY_DAMPER
    if present(damper_path):
        damper = read_json(damper_path)
        if not isinstance(damper, dict):
            raise InputError(f"{damper_path}: expected a JSON object")
        content["parameters"] = _parameters(damper)
        files.insert(0, damper_path)
    else:
        notes.append("damper.json absent")
    return SectionData(content=content, files=tuple(files), notes=tuple(notes))


def _standard_error(entry: dict) -> str:
    """The s.e. cell of a parameter: its standard error, else why it has none (on a bound, no effect)."""
    error = entry.get("standard_error")
    if isinstance(error, int | float) and not isinstance(error, bool):
        return f"± {_format_value(error)}"
    note = str(entry.get("note", ""))
    if "bound" in note:
        return "on a bound"
    if "acts on no" in note:
        return "no effect"
    return "—"


def _parameters(damper: dict) -> list[tuple[str, str, str, str]]:
    """(name, value, standard error, unit) rows of ``damper["parameters"]``, whatever nesting of value/unit it
    uses."""
    parameters = damper.get("parameters")
    rows: list[tuple[str, str, str, str]] = []

    def visit(prefix: str, value) -> None:
        if isinstance(value, dict) and "value" in value:
            unit = str(value.get("unit", value.get("units", "")))
            rows.append((prefix, _format_value(value["value"]), _standard_error(value), unit))
        elif isinstance(value, dict):
            for key, item in value.items():
                visit(f"{prefix}.{key}" if prefix else str(key), item)
        else:
            rows.append((prefix, _format_value(value), "—", ""))

    if isinstance(parameters, dict):
        visit("", parameters)
        return rows
    # efclab.models.damper.mr_damper's file: model.hysteresis.current_law (polynomials in current), model.lag.
    model = damper.get("model")
    if not isinstance(model, dict):
        return rows
    law = (model.get("hysteresis") or {}).get("current_law") or {}
    for name, entry in law.items():
        if isinstance(entry, dict) and "coefficients" in entry:
            rows.append(
                (f"{name} (c0, c1 i, ...)", _format_value(entry["coefficients"]), "—", str(entry.get("unit", "")))
            )
    lag = model.get("lag") or {}
    for key, unit in (("pole_time_constants_s", "s"), ("zero_time_constant_s", "s"), ("delay_s", "s"), ("t90_s", "s")):
        if key in lag:
            rows.append((f"lag {key.removesuffix('_s')}", _format_value(lag[key]), "—", unit))
    if "force_scale" in model:
        rows.append(("force scale lab -> vehicle", _format_value(model["force_scale"]), "—", "–"))
    return rows


def _format_value(value) -> str:
    if isinstance(value, bool) or not isinstance(value, int | float | list):
        return str(value)
    if isinstance(value, list):
        if len(value) > 6 or not all(isinstance(item, int | float) for item in value):
            return f"[{len(value)} values]"
        return "[" + ", ".join(format_number(float(item), 4) for item in value) + "]"
    return format_number(float(value), 4)


def _current_colors(currents) -> dict[float, tuple]:
    from matplotlib import colormaps

    colormap = colormaps["plasma"]
    values = sorted(set(float(current) for current in currents))
    return {current: colormap(0.05 + 0.7 * index / max(len(values) - 1, 1)) for index, current in enumerate(values)}


def render_identify(data: SectionData, pages: PageCollector) -> None:
    content = data.content
    _fit_table_pages(content["fit"], content["parameters"], pages)
    if content.get("bands") is not None:
        _band_table_page(content["bands"], pages)
    curves = content["curves"]
    series_names = list(dict.fromkeys(curves["series"]))
    colors = _current_colors(curves["current_A"])
    for x, x_label, title, figure_name in (
        ("displacement_m", "displacement / mm", "force–displacement loops", "Fig. 9"),
        ("velocity_m_per_s", "velocity / m s$^{-1}$", "force–velocity loops", "Fig. 9a-b"),
    ):
        figure = pages.new_page(
            f"Damper identification: {title} ({figure_name}-style)",
            "Measured (solid) against the identified model (dashed), one colour per current",
        )
        axes_list = np.atleast_1d(figure.subplots(1, len(series_names), squeeze=False)).ravel()
        for axes, series in zip(axes_list, series_names, strict=True):
            selected = curves[curves["series"] == series]
            for test in dict.fromkeys(selected["test"]):
                rows = selected[selected["test"] == test].sort_values("time_s")
                current = float(rows["current_A"].iloc[0])
                scale = 1e3 if x == "displacement_m" else 1.0
                axes.plot(
                    rows[x] * scale,
                    rows["force_measured_N"] / 1e3,
                    color=colors[current],
                    linewidth=1.4,
                    label=f"{current:g} A",
                )
                axes.plot(
                    rows[x] * scale, rows["force_model_N"] / 1e3, color=colors[current], linewidth=1.2, linestyle="--"
                )
            axes.set_title(series)
            axes.set_xlabel(x_label)
            axes.set_ylabel("damper force / kN")
            axes.legend(loc="upper left", fontsize=8, title="measured / model")
    _residual_page(curves, colors, pages)
    if content["steps"] is not None:
        _step_page(content["steps"], pages)
    if content["inverse"] is not None:
        _inverse_page(content["inverse"], pages)


def _fit_table_pages(fit, parameters, pages: PageCollector) -> None:
    rows, bold = [], set()
    ordered = fit.sort_values(["used_in_fit", "series", "current_A"], ascending=[False, True, True])
    for index, (_, row) in enumerate(ordered.iterrows()):
        rows.append(
            [
                str(row["test"]),
                str(row["series"]),
                "step" if row["current_A"] != row["current_A"] else f"{row['current_A']:g}",
                "fit" if row["used_in_fit"] >= 0.5 else "validation",
                f"{row['fit_percent']:.1f}",
                f"{row['rmse_N']:.0f}",
            ]
        )
        if row["fit_percent"] == fit["fit_percent"].min():
            bold.add((index, 4))
    in_sample = fit[fit["used_in_fit"] >= 0.5]["fit_percent"]
    validation = fit[fit["used_in_fit"] < 0.5]["fit_percent"]
    summary = f"fit % (100·(1 − ‖y − ŷ‖/‖y − ȳ‖)): in-sample min {in_sample.min():.1f}" if len(in_sample) else ""
    if len(validation):
        summary += f", validation min {validation.min():.1f}"
    figure = pages.new_page(
        "Damper identification: fit per test", summary + "; bold: the worst test", constrained=False
    )
    left, bottom, width, height = CONTENT_RECT
    table_width = width if not parameters else 0.58 * width
    draw_table(
        figure.add_axes((left, bottom, table_width, height)),
        Table(
            columns=["Test", "Series", "Current / A", "Used", "Fit / %", "RMSE / N"],
            rows=rows[:24],
            bold=frozenset(bold),
            column_weights=[1.6, 1.1, 0.8, 0.8, 0.6, 0.7],
        ),
        font_size=8.5,
        row_height=min(0.06, 0.95 / (len(rows[:24]) + 1)),
    )
    if parameters:
        shown = list(chunk_rows([list(row) for row in parameters], 30)[0])
        draw_table(
            figure.add_axes((left + 0.62 * width, bottom, 0.38 * width, height)),
            Table(
                columns=["Parameter", "Value", "s.e.", "Unit"],
                rows=shown,
                column_weights=[1.2, 0.8, 0.7, 0.6],
                caption="Identified model (damper.json; s.e.: the standard error)",
            ),
            font_size=8,
            row_height=min(0.05, 0.9 / (len(shown) + 1)),
        )


def _band_label(low: float, high: float) -> str:
    return f"|v| ≥ {low:g}" if high != high else f"{low:g} ≤ |v| < {high:g}"


def _band_table_page(bands, pages: PageCollector) -> None:
    """Fit % and RMSE per test and |v| band (m/s), as ``efclab validate --json`` gives them."""
    lows = sorted(set(float(v) for v in bands["velocity_low_m_per_s"]))
    # the band's high end as recorded (NaN: open band)
    keys = [(low, float(bands[bands["velocity_low_m_per_s"] == low]["velocity_high_m_per_s"].iloc[0])) for low in lows]
    rows = []
    ordered = bands.sort_values(["used_in_fit", "series", "current_A"], ascending=[False, True, True], kind="stable")
    for test in dict.fromkeys(ordered["test"]):
        selected = ordered[ordered["test"] == test]
        first = selected.iloc[0]
        current = "" if first["current_A"] != first["current_A"] else f"{first['current_A']:g}"
        row = [str(test), str(first["series"]), current]
        for low, _ in keys:
            match = selected[(selected["velocity_low_m_per_s"] == low)]
            value = match.iloc[0] if len(match) else None
            if value is None or value["fit_percent"] != value["fit_percent"]:
                row.append("–")
            else:
                row.append(f"{value['fit_percent']:.1f} / {value['rmse_N']:.0f}")
        rows.append(row)
    figure = pages.new_page(
        "Damper identification: fit per velocity band",
        "fit % / RMSE in N of the scored samples in each |v| band (m/s; –: fewer than 20 samples); "
        "the low band is where the vehicle's damper spends most of its time",
        constrained=False,
    )
    left, bottom, width, height = CONTENT_RECT
    shown = rows[:24]
    draw_table(
        figure.add_axes((left, bottom, width, height)),
        Table(
            columns=["Test", "Series", "Current / A", *(_band_label(low, high) for low, high in keys)],
            rows=shown,
            column_weights=[1.6, 1.1, 0.8, *([1.1] * len(keys))],
        ),
        font_size=8.5,
        row_height=min(0.06, 0.95 / (len(shown) + 1)),
    )


def _residual_page(curves, colors, pages: PageCollector) -> None:
    figure = pages.new_page(
        "Damper identification: residuals",
        "Measured minus model force against velocity (left) and per test as RMS (right)",
    )
    axes_scatter, axes_bars = figure.subplots(1, 2, gridspec_kw={"wspace": 0.45})  # room for the test names
    labels, values, bar_colors = [], [], []
    for test in dict.fromkeys(curves["test"]):
        rows = curves[curves["test"] == test]
        residual = (rows["force_measured_N"] - rows["force_model_N"]).to_numpy()
        current = float(rows["current_A"].iloc[0])
        step = max(1, len(rows) // 400)  # a few hundred points per test keep the page light
        axes_scatter.scatter(
            rows["velocity_m_per_s"].to_numpy()[::step], residual[::step] / 1e3, s=3, color=colors[current], alpha=0.6
        )
        labels.append(f"{test}")
        values.append(float(np.sqrt(np.mean(residual**2))))
        bar_colors.append(colors[current])
    axes_scatter.axhline(0.0, color="black", linewidth=0.8)
    axes_scatter.set_xlabel("velocity / m s$^{-1}$")
    axes_scatter.set_ylabel("residual force / kN")
    positions = np.arange(len(labels))
    axes_bars.barh(positions, values, color=bar_colors)
    axes_bars.set_yticks(positions, labels, fontsize=7 if len(labels) > 12 else 9)
    axes_bars.invert_yaxis()
    axes_bars.set_xlabel("RMS residual / N")
    axes_bars.grid(axis="y", visible=False)


def _step_page(steps, pages: PageCollector) -> None:
    tests = list(dict.fromkeys(steps["test"]))
    figure = pages.new_page(
        "Damper identification: current-step response (Fig. 9c-d-style)",
        "Commanded current and the damper force, measured (solid) against the model with its current lag (dashed)",
    )
    axes_grid = figure.subplots(2, len(tests), squeeze=False, sharex="col", height_ratios=[1.0, 2.0])
    for column, test in enumerate(tests):
        rows = steps[steps["test"] == test].sort_values("time_s")
        axes_current, axes_force = axes_grid[0, column], axes_grid[1, column]
        axes_current.plot(rows["time_s"], rows["current_command_A"], color="#0072B2")
        axes_current.set_ylabel("current / A")
        axes_current.set_title(test)
        axes_force.plot(rows["time_s"], rows["force_measured_N"] / 1e3, color="#333333", label="measured")
        axes_force.plot(rows["time_s"], rows["force_model_N"] / 1e3, color="#D55E00", linestyle="--", label="model")
        axes_force.set_xlabel("time / s")
        axes_force.set_ylabel("damper force / kN")
        axes_force.legend(loc="best")


def _inverse_page(inverse, pages: PageCollector) -> None:
    """The table as the controllers use it: force against velocity per current (Fig. 10a), and its inverse."""
    from matplotlib import colormaps

    figure = pages.new_page(
        "Damper identification: inverse model (Eqs. 36-38, Fig. 10a-style)",
        "The force-velocity-current table (lab damper scale) and the current it gives for a desired force",
    )
    axes_map, axes_lines = figure.subplots(1, 2)
    table = inverse.pivot_table(index="force_N", columns="velocity_m_per_s", values="current_A")
    colormap = colormaps["viridis"]
    if not table.isna().to_numpy().any():
        # A full grid of (velocity, force): the current as a map.
        velocity, force = table.columns.to_numpy(float), table.index.to_numpy(float)
        mesh = axes_map.pcolormesh(
            velocity, force / 1e3, table.to_numpy(float), shading="nearest", cmap="viridis", vmin=0.0, vmax=1.0
        )
        figure.colorbar(mesh, ax=axes_map, label="current / A")
        axes_map.grid(False)
    else:
        # The table's own nodes: one force-velocity curve per current level.
        currents = sorted(inverse["current_A"].unique())
        for current in currents:
            rows = inverse[inverse["current_A"] == current].sort_values("velocity_m_per_s")
            axes_map.plot(
                rows["velocity_m_per_s"],
                rows["force_N"] / 1e3,
                marker="o",
                markersize=3,
                color=colormap(float(current)),
                label=f"{current:g} A",
            )
        axes_map.legend(loc="upper left", fontsize=8, ncol=2)
    axes_map.set_xlabel("velocity / m s$^{-1}$")
    axes_map.set_ylabel("damper force / kN")
    velocities = sorted(inverse["velocity_m_per_s"].unique())
    chosen = [velocities[int(k)] for k in np.linspace(0, len(velocities) - 1, min(6, len(velocities)))]
    for index, value in enumerate(dict.fromkeys(chosen)):
        rows = inverse[inverse["velocity_m_per_s"] == value].sort_values("force_N")
        axes_lines.plot(
            rows["force_N"] / 1e3,
            rows["current_A"],
            color=colormap(index / max(len(chosen) - 1, 1)),
            label=f"v = {value:.3g} m/s",
        )
    axes_lines.set_xlabel("desired force / kN")
    axes_lines.set_ylabel("current / A")
    axes_lines.legend(loc="best", fontsize=8)


SECTION = register_section(
    Section(
        name="identify",
        title="Damper identification",
        description="MR damper: loops per current measured against model, residuals, fit table, steps, inverse",
        load=load_identify,
        render=render_identify,
        order=10,
    )
)
