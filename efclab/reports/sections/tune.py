"""Report section: tuning of EFC on L_tos (paper §5.3.3, Eq. 39, Figs. 14-15), from ``tune/``.

Files (written by :mod:`efclab.tune`; see docs/results.md):

- ``tune/tune.json``: the multi-start search (``TuningResult.save``): ``best``, ``evaluations``, ``starts``,
  ``stop_reason``, ``method``, ``seed``, ``best_so_far`` and ``log_file``, the evaluation log CSV beside it
  (``evaluation, batch, start, c_sky_Ns_per_m, alpha, beta, status, L_tos, W_tos, J_tos, D_tos``, per-profile
  ``L_tos_<profile>`` ..., ``wall_time_s, message``; failed rows have L_tos = inf);
- ``tune/grid.csv`` (+ ``tune/grid.json``): the paper's grid study, one log row per (c_sky, alpha) point;
- ``tune/efc.toml``: the exported controller config.

The section is present when tune.json or grid.csv exists; each adds its own pages.
"""

from __future__ import annotations

import math
import tomllib
from pathlib import Path

import numpy as np

from efclab.errors import InputError
from efclab.fileio import parse_number
from efclab.reports.pages import PageCollector, Section, SectionData, register_section
from efclab.reports.results import (
    TUNE_CONFIG,
    TUNE_GRID,
    TUNE_RESULT,
    MissingResultsError,
    finite_number,
    present,
    read_csv,
    read_json,
    require_file,
    require_keys,
)
from efclab.reports.sections.tune_pareto import load_pareto, render_pareto
from efclab.reports.style import CONTENT_RECT, profile_label
from efclab.reports.tables import Table, draw_table, format_number

PARAMETER_COLUMNS = ("c_sky_Ns_per_m", "alpha", "beta")
INDEX_COLUMNS = ("L_tos", "W_tos", "J_tos", "D_tos")
LOG_COLUMNS = ("evaluation", "start", *PARAMETER_COLUMNS, "status", *INDEX_COLUMNS)
INDEX_LABELS = {
    "L_tos": "$L_{tos}$ (Eq. 39) / –",
    "W_tos": "$W_{tos}$ (Sperling ratio sum) / –",
    "J_tos": "$J_{tos}$ (jerk ratio sum) / –",
    "D_tos": "$D_{tos}$ (deflection ratio sum) / –",
}


def read_evaluation_log(path: Path):
    """An efclab evaluation log: parameters finite everywhere; indices finite on rows whose status is ``ok``."""
    frame = read_csv(path, required=LOG_COLUMNS, numeric=("evaluation", "start", *PARAMETER_COLUMNS), text=("status",))
    # Per-profile columns are "<index>_<profile>", e.g. L_tos_worn.
    profile_columns = [
        column
        for column in frame.columns
        if any(column.startswith(name + "_") for name in INDEX_COLUMNS) and column not in INDEX_COLUMNS
    ]
    index_columns = [*INDEX_COLUMNS, *profile_columns]
    for column in index_columns:
        values = []
        for row, (raw, status) in enumerate(zip(frame[column], frame["status"], strict=True), start=2):
            # An ok row holds a finite number; a failed evaluation's values (inf or empty) are not drawn.
            values.append(parse_number(raw, path, row, f"'{column}'") if status == "ok" else math.nan)
        frame[column] = values
    frame["evaluation"] = frame["evaluation"].astype(int)
    frame["start"] = frame["start"].astype(int)
    profiles = sorted({column[len("L_tos_") :] for column in frame.columns if column.startswith("L_tos_")})
    return frame, profiles


def load_tune(results_directory: Path) -> SectionData:
    result_path = results_directory / TUNE_RESULT
    grid_path = results_directory / TUNE_GRID
    config_path = results_directory / TUNE_CONFIG
    pareto = load_pareto(results_directory)
    if not present(result_path) and not present(grid_path) and pareto is None:
        raise MissingResultsError(f"{result_path}: missing (and {grid_path}: missing)")
    content: dict = {"search": None, "grid": None, "config": None}
    files: list[Path] = []
    notes: list[str] = []
    if present(result_path):
        payload = read_json(result_path)
        require_keys(result_path, payload, ("best", "evaluations", "starts", "log_file"))
        if not isinstance(payload["starts"], list):
            raise InputError(f"{result_path}: 'starts' must be a list")
        for index, start in enumerate(payload["starts"]):
            require_keys(
                result_path,
                start,
                ("index", "start_point", "best", "evaluations", "stop_reason"),
                where=f"starts[{index}]",
            )
        if payload["best"] is not None:
            require_keys(result_path, payload["best"], PARAMETER_COLUMNS + INDEX_COLUMNS, where="best")
            for key in PARAMETER_COLUMNS + INDEX_COLUMNS:
                finite_number(result_path, payload["best"][key], f"best.{key}")
        log_path = require_file(result_path.parent / str(payload["log_file"]))
        log, profiles = read_evaluation_log(log_path)
        if len(log) != payload["evaluations"]:
            raise InputError(
                f"{log_path}: {len(log)} rows, but {result_path} says {payload['evaluations']} evaluations"
            )
        content["search"] = {"result": payload, "log": log, "profiles": profiles}
        files += [result_path, log_path]
        notes.append(f"{payload['evaluations']} evaluations, {len(payload['starts'])} starts")
    else:
        notes.append("search absent")
    if present(grid_path):
        grid, profiles = read_evaluation_log(grid_path)
        if grid.duplicated(subset=["c_sky_Ns_per_m", "alpha"]).any():
            raise InputError(f"{grid_path}: more than one row for a (c_sky_Ns_per_m, alpha) point")
        summary = None
        summary_path = grid_path.with_suffix(".json")
        if present(summary_path):
            summary = read_json(summary_path)
            files.append(summary_path)
        content["grid"] = {"log": grid, "profiles": profiles, "summary": summary}
        files.insert(0, grid_path)
        notes.append(f"grid of {len(grid)} points")
    else:
        notes.append("grid absent")
    if present(config_path):
        try:
            with open(config_path, "rb") as stream:
                content["config"] = tomllib.load(stream)
        except tomllib.TOMLDecodeError as error:
            raise InputError(f"{config_path}: not valid TOML ({error})") from None
        files.append(config_path)
    else:
        notes.append("efc.toml absent")
    content["pareto"] = pareto
    if pareto is not None:
        files += pareto["files"]
        notes.append(f"Pareto front of {len(pareto['front'])} points")
    return SectionData(content=content, files=tuple(files), notes=tuple(notes))


def render_tune(data: SectionData, pages: PageCollector) -> None:
    content = data.content
    grid_best = None
    if content["grid"] is not None:
        grid_best = _grid_pages(content["grid"], pages)
    if content["search"] is not None:
        _search_pages(content["search"], pages, grid_best)
    if content.get("pareto") is not None:
        render_pareto(content["pareto"], pages, content["grid"]["log"] if content["grid"] is not None else None)
    if content["config"] is not None:
        _config_page(content["config"], pages)


def _search_pages(search: dict, pages: PageCollector, grid_best: float | None) -> None:
    result, log = search["result"], search["log"]
    best = result["best"]
    method = result.get("method", "?")
    subtitle = (
        f"method {method}, seed {result.get('seed', '?')}, {result['evaluations']} evaluations "
        f"({result.get('failed_evaluations', 0)} failed), stop reason: {result.get('stop_reason', '?')}"
    )
    on_bound = result.get("on_bound_side") or {}
    if on_bound:
        subtitle += "; best point ON THE BOUND: " + ", ".join(f"{k} ({v})" for k, v in sorted(on_bound.items()))
    figure = pages.new_page("Tuning: best point and per-start results", subtitle, constrained=False)
    left, bottom, width, height = CONTENT_RECT
    best_rows = []
    if best is not None:
        best_rows.append(
            [
                "best of the search",
                f"{best['c_sky_Ns_per_m'] / 1e3:.2f}",
                f"{best['alpha']:.3f}",
                f"{best['beta']:.2f}",
                *(f"{best[name]:.4f}" for name in INDEX_COLUMNS),
            ]
        )
    if grid_best is not None:
        best_rows.append(["best of the grid study", "", "", "", f"{grid_best:.4f}", "", "", ""])
    draw_table(
        figure.add_axes((left, bottom + 0.62 * height, width, 0.38 * height)),
        Table(
            columns=["", "c_sky / kN s m⁻¹", "α / –", "β / s m⁻¹", "L_tos / –", "W_tos / –", "J_tos / –", "D_tos / –"],
            rows=best_rows or [["no successful evaluation", "", "", "", "", "", "", ""]],
            column_weights=[1.6, 1, 0.7, 0.7, 0.8, 0.8, 0.8, 0.8],
            caption="Best point (lower L_tos is better; soft suspension = 2 per profile at two speeds)",
        ),
        row_height=0.13,
    )
    # Robustness of the winners: each start's best point re-evaluated on fresh irregularity seeds, if done.
    recheck = result.get("recheck") or {}
    fresh = {entry.get("index"): entry.get("L_tos_fresh_mean") for entry in recheck.get("starts", [])}
    start_rows = []
    for start in result["starts"][:12]:
        begin = start["start_point"]
        start_best = start["best"]
        fresh_mean = fresh.get(start["index"])
        start_rows.append(
            [
                str(start["index"]),
                f"{begin.get('c_sky_Ns_per_m', math.nan) / 1e3:.1f}, {begin.get('alpha', math.nan):.2f}, "
                f"{begin.get('beta', math.nan):.1f}",
                "–"
                if start_best is None
                else f"{start_best['c_sky_Ns_per_m'] / 1e3:.2f}, {start_best['alpha']:.3f}, {start_best['beta']:.2f}",
                "–" if start_best is None else f"{start_best['L_tos']:.4f}",
                "–" if fresh_mean is None else f"{fresh_mean:.4f}",
                str(start["evaluations"]),
                str(start["stop_reason"]),
            ]
        )
    seeds = recheck.get("seeds")
    caption = "Per-start results (c_sky in kN s/m, α, β in s/m)"
    if seeds:
        caption += f"; re-checked on fresh seeds {', '.join(str(seed) for seed in seeds)}"
    draw_table(
        figure.add_axes((left, bottom, width, 0.58 * height)),
        Table(
            columns=[
                "Start",
                "from (c_sky, α, β)",
                "best (c_sky, α, β)",
                "best L_tos / –",
                "fresh seeds\nL_tos / –",
                "evaluations",
                "stop",
            ],
            rows=start_rows,
            column_weights=[0.5, 1.6, 1.8, 0.9, 0.9, 0.8, 1.2],
            caption=caption,
        ),
        row_height=0.07,
    )

    figure = pages.new_page(
        "Tuning: convergence",
        "Every evaluation (dots, one colour per start) and the best-so-far L_tos of the whole search (line)",
    )
    axes_all, axes_starts = figure.subplots(1, 2)
    ok = log[log["status"] == "ok"]
    starts = sorted(log["start"].unique())
    colors = _start_colors(len(starts))
    for color, start in zip(colors, starts, strict=True):
        rows = ok[ok["start"] == start]
        axes_all.scatter(rows["evaluation"] + 1, rows["L_tos"], s=14, color=color, label=f"start {start}", zorder=2)
        running = np.minimum.accumulate(rows["L_tos"].to_numpy()) if len(rows) else np.array([])
        axes_starts.plot(np.arange(1, len(running) + 1), running, color=color, label=f"start {start}")
    values = np.where(log["status"] == "ok", log["L_tos"], np.inf)
    best_so_far = np.minimum.accumulate(values)
    finite = np.isfinite(best_so_far)
    axes_all.plot((np.arange(len(values)) + 1)[finite], best_so_far[finite], color="black", label="best so far")
    failed = log[log["status"] != "ok"]
    if len(failed):
        top = float(np.nanmax(ok["L_tos"])) if len(ok) else 1.0
        axes_all.scatter(
            failed["evaluation"] + 1, np.full(len(failed), top), marker="x", color="red", label="failed (shown at top)"
        )
    for axes in (axes_all, axes_starts):
        if grid_best is not None:
            axes.axhline(grid_best, color="#555555", linestyle=":", label="best of the grid")
        axes.set_ylabel(INDEX_LABELS["L_tos"])
        axes.legend(loc="upper right", fontsize=8)
    axes_all.set_xlabel("evaluation number / –")
    axes_all.set_title("all evaluations")
    axes_starts.set_xlabel("evaluations of the start / –")
    axes_starts.set_title("best so far, per start")

    figure = pages.new_page("Tuning: where the search looked", "Evaluated points coloured by L_tos; star: best point")
    axes_plane, axes_beta = figure.subplots(1, 2)
    if len(ok):
        scatter = axes_plane.scatter(ok["c_sky_Ns_per_m"] / 1e3, ok["alpha"], c=ok["L_tos"], cmap="viridis_r", s=22)
        figure.colorbar(scatter, ax=axes_plane, label=INDEX_LABELS["L_tos"])
        axes_beta.scatter(ok["beta"], ok["L_tos"], c=ok["L_tos"], cmap="viridis_r", s=22)
    if best is not None:
        axes_plane.scatter(
            [best["c_sky_Ns_per_m"] / 1e3],
            [best["alpha"]],
            marker="*",
            s=260,
            color="#D55E00",
            edgecolor="black",
            zorder=4,
            label="best",
        )
        axes_beta.scatter(
            [best["beta"]],
            [best["L_tos"]],
            marker="*",
            s=260,
            color="#D55E00",
            edgecolor="black",
            zorder=4,
            label="best",
        )
        axes_plane.legend(loc="upper right")
    axes_plane.set_xlabel("skyhook gain $c_{sky}$ / kN s m$^{-1}$")
    axes_plane.set_ylabel("fractional order α / –")
    axes_beta.set_xlabel("weighting coefficient β / s m$^{-1}$")
    axes_beta.set_ylabel(INDEX_LABELS["L_tos"])


def _start_colors(count: int) -> list:
    from matplotlib import colormaps

    colormap = colormaps["tab10"]
    return [colormap(index % 10) for index in range(count)]


def _grid_surface(grid, column: str):
    table = grid.pivot(index="alpha", columns="c_sky_Ns_per_m", values=column).sort_index()
    return table.columns.to_numpy(float), table.index.to_numpy(float), table.to_numpy(float)


def _grid_pages(grid_data: dict, pages: PageCollector) -> float | None:
    grid, profiles = grid_data["log"], grid_data["profiles"]
    beta_values = sorted(grid["beta"].unique())
    beta_text = ", ".join(f"{value:g}" for value in beta_values)
    views = [(profile, f"_{profile}") for profile in profiles] or [(None, "")]
    if len(profiles) > 1:
        views.append((None, ""))
    for profile, suffix in views:
        where = profile_label(profile) if profile else ("both profiles" if len(profiles) > 1 else "")
        figure = pages.new_page(
            f"Tuning: grid study surfaces{' — ' + where if where else ''} (paper Figs. 14-15)",
            f"{grid['c_sky_Ns_per_m'].nunique()} × {grid['alpha'].nunique()} grid at β = {beta_text} s/m; "
            "white: failed evaluations; star: minimum of each index",
        )
        for axes, index in zip(figure.subplots(2, 2).ravel(), INDEX_COLUMNS, strict=True):
            column = index + suffix
            if column not in grid.columns:
                axes.set_axis_off()
                continue
            c_sky, alpha, values = _grid_surface(grid, column)
            mesh = axes.pcolormesh(c_sky / 1e3, alpha, values, shading="nearest", cmap="viridis_r")
            figure.colorbar(mesh, ax=axes, label=INDEX_LABELS[index])
            if np.isfinite(values).any():
                row, col = np.unravel_index(np.nanargmin(values), values.shape)
                axes.scatter([c_sky[col] / 1e3], [alpha[row]], marker="*", s=200, color="#D55E00", edgecolor="white")
            axes.set_xlabel("$c_{sky}$ / kN s m$^{-1}$")
            axes.set_ylabel("α / –")
            axes.set_title(INDEX_LABELS[index].split(" ")[0])
            axes.grid(False)
    ok = grid[grid["status"] == "ok"]
    grid_best = float(ok["L_tos"].min()) if len(ok) else None
    _grid_table_page(grid_data, pages)
    return grid_best


def _grid_table_page(grid_data: dict, pages: PageCollector) -> None:
    grid, profiles = grid_data["log"], grid_data["profiles"]
    summary = grid_data["summary"] or {}
    rows = []
    for profile in [*profiles, None] if len(profiles) != 1 else profiles:
        suffix = f"_{profile}" if profile else ""
        for index in INDEX_COLUMNS:
            column = index + suffix
            if column not in grid.columns or not np.isfinite(grid[column]).any():
                continue
            best = grid.loc[grid[column].idxmin()]
            rows.append(
                [
                    profile_label(profile) if profile else "combined",
                    index,
                    f"{best['c_sky_Ns_per_m'] / 1e3:.0f}",
                    f"{best['alpha']:.2f}",
                    format_number(best[column], 4),
                ]
            )
    figure = pages.new_page("Tuning: grid study best points and robustness", "", constrained=False)
    left, bottom, width, height = CONTENT_RECT
    draw_table(
        figure.add_axes((left, bottom + 0.45 * height, width, 0.55 * height)),
        Table(
            columns=["Profile", "Index", "best c_sky / kN s m⁻¹", "best α / –", "minimum / –"],
            rows=rows[:16],
            column_weights=[1.4, 0.8, 1.0, 0.8, 0.8],
            caption="Grid point minimising each index",
        ),
        row_height=0.06,
    )
    robust_rows = []
    for profile, entry in (summary.get("profiles") or {}).items():
        robustness = entry.get("robustness") or {}
        if "relative_variation" in robustness:
            robust_rows.append(
                [
                    profile_label(profile),
                    f"±{robustness.get('c_sky_half_width_Ns_per_m', math.nan) / 1e3:.0f} kN s/m, "
                    f"±{robustness.get('alpha_half_width', math.nan):g}",
                    f"{100 * robustness['relative_variation']:.2f} %",
                ]
            )
    for used, others in (summary.get("cross_profile_degradation") or {}).items():
        for other, value in others.items():
            robust_rows.append([f"{profile_label(used)} optimum on {profile_label(other)}", "", f"{100 * value:.2f} %"])
    draw_table(
        figure.add_axes((left, bottom, width, 0.4 * height)),
        Table(
            columns=["Robustness (paper: below 3 %)", "window", "L_tos increase"],
            rows=robust_rows or [["(grid.json absent: no robustness summary)", "", ""]],
            column_weights=[2.0, 1.2, 0.8],
            caption="Variation of L_tos around the optimum, and one profile's optimum used on the other",
        ),
        row_height=0.1,
    )


def _flatten(mapping: dict, prefix: str = "") -> list[tuple[str, str]]:
    entries = []
    for key, value in mapping.items():
        name = f"{prefix}{key}"
        if isinstance(value, dict):
            entries.extend(_flatten(value, name + "."))
        elif isinstance(value, list) and len(value) > 6:
            entries.append((name, f"[{len(value)} values]"))
        else:
            text = str(value)
            entries.append((name, text if len(text) <= 80 else text[:77] + "..."))
    return entries


# The keys of efc.toml a reader checks first; the rest (sensor offsets, full provenance) stays in the file.
_CONFIG_SKIPPED_PREFIXES = (
    "meta.description",
    "sensor_scaling.",
    "provenance.objective.evaluation_settings.",
    "provenance.objective.soft_reference",
    "provenance.optimiser.",
    "provenance.versions.",
)
_CONFIG_ROWS = 28


def _config_page(config: dict, pages: PageCollector) -> None:
    entries = [
        (key, _format_config_value(value))
        for key, value in _flatten(config)
        if not any(key.startswith(prefix) for prefix in _CONFIG_SKIPPED_PREFIXES)
    ]
    # What was tuned and how well first, then how it runs, then the rest.
    first = ("strategy.", "provenance.objective_value.", "provenance.damper", "provenance.evaluations")
    entries.sort(key=lambda entry: next((i for i, p in enumerate(first) if entry[0].startswith(p)), len(first)))
    shown = entries[:_CONFIG_ROWS]
    note = "Sensor scaling, evaluation settings, optimiser settings and versions: see tune/efc.toml"
    if len(entries) > _CONFIG_ROWS:
        note += f"; {len(entries) - _CONFIG_ROWS} more keys there"
    figure = pages.new_page(
        "Tuning: exported controller config (efc.toml)",
        "What the real-time controller loads; long arrays (filter sections, inverse table) are counted, not listed",
        constrained=False,
    )
    draw_table(
        figure.add_axes(CONTENT_RECT),
        Table(columns=["Key", "Value"], rows=[list(entry) for entry in shown], column_weights=[1.0, 1.6], note=note),
        font_size=8.5,
        row_height=0.031,
    )


def _format_config_value(text: str) -> str:
    """Numbers to 6 significant digits (299999.99999999 -> 300000), everything else as written."""
    try:
        value = float(text)
    except ValueError:
        return text
    if text.strip().lower() in ("true", "false", "nan", "inf"):
        return text
    return f"{value:.6g}"


SECTION = register_section(
    Section(
        name="tune",
        title="Tuning",
        description="EFC tuning on L_tos: search convergence, per-start table, grid surfaces, robustness",
        load=load_tune,
        render=render_tune,
        order=40,
    )
)
