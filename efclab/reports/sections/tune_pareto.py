"""Tune page: the Pareto front of (W_tos, J_tos, D_tos) (``efclab tune --pareto``), with the paper's grid on it.

Files (efclab.tune.pareto, ``ParetoResult.save``):

- ``tune/pareto.json``: ``front`` (list of points with ``c_sky_Ns_per_m, alpha, beta, W_tos, J_tos, D_tos,
  L_tos``), ``evaluations``, ``L_tos_optimum``, ``on_bound``, ``front_file``, ``log_file``;
- ``tune/pareto_front.csv``: the front, one row per point.

The page plots W_tos against J_tos coloured by D_tos: every successful evaluation faintly, the front strongly, the
paper's grid points (``tune/grid.csv``, beta = 20) as grey crosses, the L_tos optimum as a star; and lists the
front's extremes and the optimum.
"""

from __future__ import annotations

from pathlib import Path

from efclab.errors import InputError
from efclab.reports.pages import PageCollector
from efclab.reports.results import finite_number, present, read_csv, read_json, require_keys
from efclab.reports.tables import Table, draw_table

PARETO_FILE = "tune/pareto.json"
OBJECTIVES = ("W_tos", "J_tos", "D_tos")
FRONT_COLUMNS = ("c_sky_Ns_per_m", "alpha", "beta", *OBJECTIVES, "L_tos")


def load_pareto(results_directory: Path) -> dict | None:
    """The front search's result and front, or None when there is none."""
    path = results_directory / PARETO_FILE
    if not present(path):
        return None
    payload = read_json(path)
    require_keys(path, payload, ("front", "evaluations", "L_tos_optimum", "front_file"))
    front_path = path.parent / str(payload["front_file"])
    front = read_csv(front_path, required=FRONT_COLUMNS, numeric=FRONT_COLUMNS)
    if len(front) != len(payload["front"]):
        raise InputError(f"{front_path}: {len(front)} rows, but {path} lists {len(payload['front'])} front points")
    optimum = payload["L_tos_optimum"]
    if optimum is not None:
        for key in FRONT_COLUMNS:
            finite_number(path, optimum.get(key), f"L_tos_optimum.{key}")
    log = None
    log_path = path.parent / str(payload.get("log_file", ""))
    if payload.get("log_file") and present(log_path):
        log = read_csv(log_path, required=(*OBJECTIVES, "status"), text=("status",))
        log = log[log["status"] == "ok"].astype({name: float for name in OBJECTIVES})
    return {"result": payload, "front": front, "log": log, "files": [path, front_path]}


def render_pareto(pareto: dict, pages: PageCollector, grid_log=None) -> None:
    """W_tos against J_tos coloured by D_tos; the front, the paper's grid and the L_tos optimum."""
    result, front, log = pareto["result"], pareto["front"], pareto["log"]
    optimum = result["L_tos_optimum"]
    bound = result.get("on_bound") or []
    subtitle = (
        f"NSGA-II, {result['evaluations']} evaluations, seed {result.get('seed', '?')}: {len(front)} non-dominated "
        "points; every index is a sum over 80 and 100 km/h of EFC's ratio to soft (soft = 2)"
    )
    if bound:
        subtitle += f"; the L_tos optimum lies on the bound of {', '.join(bound)}"
    figure = pages.new_page("Tuning: the trade-off (Pareto front of W_tos, J_tos, D_tos)", subtitle)
    axes, table_axes = figure.subplots(1, 2, width_ratios=[1.15, 1.25])
    colour_range = {"vmin": float(front["D_tos"].min()), "vmax": float(front["D_tos"].max())}
    if log is not None and len(log):
        axes.scatter(log["W_tos"], log["J_tos"], c=log["D_tos"], s=8, alpha=0.25, cmap="viridis", **colour_range)
    if grid_log is not None:
        ok = grid_log[grid_log["status"] == "ok"]
        axes.scatter(ok["W_tos"], ok["J_tos"], marker="x", s=14, color="0.55", label="paper's grid (β = 20 s/m)")
    points = axes.scatter(
        front["W_tos"],
        front["J_tos"],
        c=front["D_tos"],
        s=30,
        edgecolors="black",
        linewidths=0.4,
        cmap="viridis",
        label="Pareto front",
        **colour_range,
    )
    if optimum is not None:
        axes.scatter(
            [optimum["W_tos"]],
            [optimum["J_tos"]],
            marker="*",
            s=220,
            color="#D55E00",
            edgecolors="black",
            label=f"L_tos optimum ({optimum['L_tos']:.4f})",
            zorder=5,
        )
    # Limits from the front and the grid (the search's far-off explorations would squash them into a corner).
    shown = [front[["W_tos", "J_tos"]]]
    if grid_log is not None:
        shown.append(grid_log.loc[grid_log["status"] == "ok", ["W_tos", "J_tos"]])
    for column, set_limits in (("W_tos", axes.set_xlim), ("J_tos", axes.set_ylim)):
        low = min(float(part[column].min()) for part in shown if len(part))
        high = max(float(part[column].max()) for part in shown if len(part))
        margin = 0.08 * (high - low) if high > low else 0.05 * abs(high) + 1e-3
        set_limits(low - margin, high + margin)
    figure.colorbar(points, ax=axes, label="$D_{tos}$ (deflection ratio sum) / –")
    axes.set_xlabel("$W_{tos}$ (Sperling ratio sum) / –")
    axes.set_ylabel("$J_{tos}$ (jerk ratio sum) / –")
    axes.legend(loc="upper right", fontsize=8)
    axes.grid(alpha=0.3)
    rows = []
    picks = {
        "lowest W_tos": front.loc[front["W_tos"].idxmin()],
        "lowest J_tos": front.loc[front["J_tos"].idxmin()],
        "lowest D_tos": front.loc[front["D_tos"].idxmin()],
    }
    if optimum is not None:
        picks["L_tos optimum"] = optimum
    for name, row in picks.items():
        rows.append(
            [
                name,
                f"{row['c_sky_Ns_per_m'] / 1e3:.1f}",
                f"{row['alpha']:.2f}",
                f"{row['beta']:.0f}" if row["beta"] >= 10 else f"{row['beta']:.2f}",
                *(f"{row[key]:.3f}" for key in (*OBJECTIVES, "L_tos")),
            ]
        )
    draw_table(
        table_axes,
        Table(
            columns=["point", "c_sky\nkN s m⁻¹", "α\n–", "β\ns m⁻¹", "W_tos", "J_tos", "D_tos", "L_tos"],
            rows=rows,
            column_weights=[1.7, 0.9, 0.7, 0.7, 0.8, 0.8, 0.8, 0.8],
            caption="Choices on the front",
        ),
        font_size=7.5,
        row_height=0.08,
    )
